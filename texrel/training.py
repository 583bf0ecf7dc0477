"""Training and evaluating the recogniser on a BOP dataset (paper §IV-B).

Features are extracted per sample (one object per scene); training fits the
forest on them; evaluation reports the accuracy as the trace mean of the
row-normalised confusion matrix (the mean per-object recall), the confusion
matrix, per-object accuracy and the top-k accuracy at the 0.25 threshold
(§IV-F).
"""

from __future__ import annotations

import time

import numpy as np

from texrel.camera import invert_pose, transform_points
from texrel.classifier import TexletForest
from texrel.clouds import References
from texrel.dataset import BopDataset
from texrel.defaults import CANDIDATE_THRESHOLD
from texrel.errors import TexrelError
from texrel.front_end import Settings, signature, table_objects
from texrel.recognize import Model
from texrel.texlets import Texlets
from texrel.workers import process_pool

__all__ = ["NO_OBJECT", "evaluate", "extract_features", "sample_features", "select", "train"]

NO_OBJECT = 0  # the confusion matrix's label for "no object found" (BOP ids start at 1)


def _integer(value) -> bool:
    """A Python or numpy integer, not a bool."""
    return isinstance(value, int | np.integer) and not isinstance(value, bool)


def select(
    dataset: BopDataset,
    lighting=None,
    per_object: int | None = None,
    seed: int = 0,
    objects=None,
):
    """(scene_id, im_id) of the images kept: under ``lighting`` (any when
    None), of the ``objects`` ids only (any when None), at most
    ``per_object`` per scene, drawn with ``seed``."""
    if per_object is not None and (not _integer(per_object) or per_object < 1):
        raise TexrelError(f"images per object must be an integer >= 1, got {per_object!r}")
    if not _integer(seed) or seed < 0:
        raise TexrelError(f"seed must be an integer >= 0, got {seed!r}")
    if objects is not None and not len(objects):
        raise TexrelError("objects: an empty subset")
    rng = np.random.default_rng(seed)
    chosen = []
    for scene_id in dataset.scene_ids():
        images = dataset.image_ids(scene_id)
        if objects is not None:
            images = [i for i in images if set(dataset.obj_ids(scene_id, i)) <= set(objects)]
        if lighting is not None:
            images = [i for i in images if dataset.read_lighting(scene_id, i) in lighting]
        if per_object is not None and len(images) > per_object:
            images = sorted(rng.choice(images, per_object, replace=False).tolist())
        chosen += [(scene_id, int(i)) for i in images]
    return chosen


def sample_features(dataset: BopDataset, settings: Settings, scene_id, im_id, clouds=False):
    """One single-object sample's (obj_id, signature or None, object-frame
    cloud or None, ground-truth world_from_object)."""
    sample = dataset.read(scene_id, im_id, settings.kinds, False, settings.view_names())
    if len(sample.truth.objects) != 1:
        raise TexrelError(f"scene {scene_id} image {im_id}: not a single-object sample")
    truth = sample.truth.objects[0]
    found = table_objects(sample.capture, settings, limit=1, clouds=clouds)
    x = signature(found[0].texlets, settings) if found else None
    cloud = _object_frame(found[0].cloud, truth.world_from_object) if clouds and found else None
    return truth.obj_id, x, cloud, truth.world_from_object


def _work(job):
    root, split, settings, scene_id, im_id, clouds = job
    return sample_features(BopDataset(root, split), settings, scene_id, im_id, clouds)


def extract_features(
    dataset: BopDataset,
    settings: Settings,
    lighting=None,
    per_object: int | None = None,
    seed: int = 0,
    log=None,
    keep_clouds: bool = False,
    jobs: int = 1,
    objects=None,
) -> dict:
    """Signatures of the dataset's single-object samples.

    Parameters
    ----------
    dataset : BopDataset
    settings : Settings
    lighting : collection of str, optional
        Keep only images taken under these presets.
    per_object : int, optional
        Keep this many images per object, drawn with ``seed``.
    log : callable, optional
        Gets a line per 50 samples.
    keep_clouds : bool
        Also return each sample's point cloud in its object's frame (the
        pose references, see :mod:`texrel.clouds`).
    jobs : int
        Worker processes (the result does not depend on it).
    objects : collection of int, optional
        Keep only samples of these object ids.

    Returns
    -------
    dict with ``X`` (n, f), ``y`` (n,) obj ids, ``ids`` (n, 2) (scene, image)
    and ``seconds`` per sample (and, when asked, ``clouds``, a list of
    object-frame clouds, and their ground-truth ``poses`` (n, 4, 4)); a
    sample where nothing was found keeps its row, NaN in ``X`` (None in
    ``clouds``), and is counted in ``missed``: training skips it, evaluation
    counts it as a wrong answer.
    """
    if not _integer(jobs) or jobs < 1:
        raise TexrelError(f"jobs must be an integer >= 1, got {jobs!r}")
    chosen = select(dataset, lighting, per_object, seed, objects)
    t0 = time.perf_counter()
    jobs_ = [(dataset.root, dataset.split, settings, s, i, keep_clouds) for s, i in chosen]
    if jobs > 1:
        with process_pool(jobs) as pool:
            results = pool.map(_work, jobs_, chunksize=4)
            results = list(_logged(results, log))
    else:
        results = list(_logged(map(_work, jobs_), log))
    if not chosen:
        raise TexrelError(f"{dataset.folder}: no samples (check --lighting and --object-ids)")
    none = np.full(settings.spec.size, np.nan)
    out = {
        "X": np.array([none if r[1] is None else r[1] for r in results]),
        "y": np.array([r[0] for r in results]),
        "ids": np.array(chosen),
        "missed": sum(r[1] is None for r in results),
        "seconds": (time.perf_counter() - t0) / len(chosen),
    }
    if keep_clouds:
        out["clouds"] = [r[2] for r in results]
        out["poses"] = np.array([r[3] for r in results]).reshape(-1, 4, 4)
    return out


def _logged(results, log):
    for done, r in enumerate(results, 1):
        if log and done % 50 == 0:
            log(f"features: {done} samples")
        yield r


def _object_frame(cloud: Texlets, world_from_object: np.ndarray) -> Texlets:
    """A cloud moved from the world into the object's frame."""
    T = invert_pose(world_from_object)
    return Texlets(transform_points(T, cloud.pts), cloud.normals @ T[:3, :3].T, cloud.rgb)


def train(X, y, settings: Settings, seed: int = 0, clouds=None, poses=None) -> Model:
    """Fit the forest and wrap it as a :class:`Model`; with the samples'
    object-frame ``clouds`` and ground-truth ``poses`` (n, 4, 4) the model
    also keeps them as pose references. Rows of NaN (no object found) are
    left out."""
    found = np.flatnonzero(~np.isnan(np.asarray(X, np.float64)).any(axis=1))
    if not len(found):
        raise TexrelError("no training sample with an object: nothing to train on")
    X, y = np.asarray(X)[found], np.asarray(y)[found]
    references = None
    if clouds is not None:
        kept = [clouds[k] for k in found]
        references = References.build(X, y, np.asarray(poses)[found], kept)
    return Model.from_forest(settings, TexletForest(random_state=seed).fit(X, y), references)


def evaluate(model: Model, X, y, threshold: float = CANDIDATE_THRESHOLD) -> dict:
    """Accuracy figures of a model on labelled signatures.

    A row of NaN (no object found) is a wrong answer, predicted as
    ``NO_OBJECT`` (0, never a BOP obj_id) in the confusion matrix; ``no_object``
    counts them.
    """
    X = np.atleast_2d(np.asarray(X, np.float64))
    found = ~np.isnan(X).any(axis=1)
    votes = np.zeros((len(X), len(model.classes)), np.int64)
    votes[found] = model.votes(X[found]) if found.any() else 0
    share = votes / len(model.trees)
    pred = np.where(found, model.classes[np.argmax(votes, axis=1)], NO_OBJECT)
    labels = np.union1d(np.union1d(model.classes, np.unique(y)), pred)
    index = {v: k for k, v in enumerate(labels)}
    confusion = np.zeros((len(labels), len(labels)), np.int64)
    for t, p in zip(y, pred, strict=True):
        confusion[index[t], index[p]] += 1
    present = confusion.sum(axis=1) > 0
    recall = np.diag(confusion)[present] / confusion.sum(axis=1)[present]
    col = {c: k for k, c in enumerate(model.classes)}
    topk = np.mean([t in col and share[i, col[t]] >= threshold for i, t in enumerate(y)])
    return {
        "accuracy": float(recall.mean()),
        "top_k_accuracy": float(topk),
        "per_object": {
            int(labels[k]): float(r) for k, r in zip(np.flatnonzero(present), recall, strict=True)
        },
        "labels": labels.tolist(),
        "confusion": confusion.tolist(),
        "samples": len(y),
        "no_object": int((~found).sum()),
    }

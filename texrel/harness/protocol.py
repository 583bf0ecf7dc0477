"""The paper's §IV-B protocol: its splits, its forests and the configurations it compares.

- §IV-B protocol: train on two lighting presets (20 samples per object),
  test on the third (10), each preset held out in turn, several seeded
  forests each; accuracy is the trace mean of the row-normalised confusion
  (:func:`_protocol`, over the splits of :func:`protocol_splits`).
- The configurations of its rows (:data:`CONFIGURATIONS`): the first is the
  paper's configuration (its signature, a forest of depth 10, eqs. 1, 2);
  the stereo row is §IV-E, Kinect vs stereo in the paper's configuration
  (when the dataset has stereo pairs, :func:`has_stereo`; else it is not
  measured, :func:`not_measured`).
- §IV-D's splits: nested training sets drawn across all presets
  (:func:`learning_split`).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from texrel.classifier import TexletForest
from texrel.dataset import BopDataset
from texrel.defaults import FOREST_MAX_DEPTH, FOREST_MIN_SPLIT, FOREST_PAPER_DEPTH
from texrel.errors import TexrelError
from texrel.features import PRESETS
from texrel.front_end import Settings
from texrel.harness.results import PAPER, NotMeasured, Plan, ProtocolResult, ProtocolRun
from texrel.recognize import Model
from texrel.training import evaluate

__all__ = [
    "CONFIGURATIONS",
    "PAPER_SETTINGS",
    "PROTOCOL",
    "has_stereo",
    "learning_split",
    "not_measured",
    "protocol_splits",
]


def _index(dataset: BopDataset, objects: int | None) -> list[tuple[int, int, int, str]]:
    """(scene_id, im_id, obj_id, lighting) of every single-object image."""
    rows = []
    for scene_id in dataset.scene_ids()[:objects]:
        for im_id in dataset.image_ids(scene_id):
            obj_ids = dataset.obj_ids(scene_id, im_id)
            if len(obj_ids) != 1:
                raise TexrelError(f"scene {scene_id} image {im_id}: not a single-object sample")
            rows.append((scene_id, im_id, obj_ids[0], dataset.read_lighting(scene_id, im_id)))
    if not rows:
        raise TexrelError(f"{dataset.folder}: no samples")
    presets = sorted({r[3] for r in rows})
    if len(presets) < 2:
        raise TexrelError(
            f"{dataset.folder}: the protocol needs two lighting presets, got {presets}"
        )
    return rows


def protocol_splits(index, train_per_object: int, test_per_object: int, seed: int = 0):
    """§IV-B: for each preset, (held-out preset, train rows, test rows).

    Train rows: up to ``train_per_object`` images per object under the other
    presets; test rows: up to ``test_per_object`` under the held-out one.
    Rows are positions in ``index``.
    """
    presets = sorted({r[3] for r in index})
    rng = np.random.default_rng(seed)
    out = []
    for held in presets:
        train, test = [], []
        for obj in sorted({r[2] for r in index}):
            mine = [k for k, r in enumerate(index) if r[2] == obj]
            other = [k for k in mine if index[k][3] != held]
            same = [k for k in mine if index[k][3] == held]
            train += sorted(rng.permutation(other)[:train_per_object].tolist())
            test += sorted(rng.permutation(same)[:test_per_object].tolist())
        out.append((held, train, test))
    return out


def learning_split(index, sizes, test_per_object: int, seed: int = 0):
    """§IV-D: per object, ``test_per_object`` test images and nested training
    sets of each size in ``sizes``, drawn across all presets.

    Returns
    -------
    (test rows, {size: train rows})
    """
    rng = np.random.default_rng(seed)
    test, train = [], {n: [] for n in sizes}
    for obj in sorted({r[2] for r in index}):
        mine = rng.permutation([k for k, r in enumerate(index) if r[2] == obj]).tolist()
        test += mine[:test_per_object]
        rest = mine[test_per_object:]
        for n in sizes:
            train[n] += rest[:n]
    return sorted(test), {n: sorted(v) for n, v in train.items()}


_THREADS = 2  # tree-growing threads per forest


def _fit_score(
    X, y, train, test, seed: int, settings: Settings, depth: int = FOREST_MAX_DEPTH
) -> dict:
    """Train on the ``train`` rows where an object was found, score every
    ``test`` row (one without an object is a wrong answer); the scores of
    :func:`texrel.training.evaluate` plus ``train_no_object``."""
    ok_train = [k for k in train if not np.isnan(X[k]).any()]
    if not ok_train:
        raise TexrelError(f"{settings.sensor}: no training sample with an object")
    forest = TexletForest(
        random_state=seed, max_depth=depth, min_samples_split=FOREST_MIN_SPLIT, n_jobs=_THREADS
    )
    forest.fit(X[ok_train], y[ok_train])
    scores = evaluate(Model.from_forest(settings, forest), X[test], y[test])
    return {**scores, "train_no_object": len(train) - len(ok_train)}


def _pooled(scores) -> tuple[list[int], list[list[int]]]:
    """The confusion summed over runs by label (``NO_OBJECT`` included):
    (labels, confusion), rows true labels."""
    pooled: dict = {}
    for s in scores:
        for i, t in enumerate(s["labels"]):
            for j, p in enumerate(s["labels"]):
                pooled[t, p] = pooled.get((t, p), 0) + s["confusion"][i][j]
    labels = sorted({t for t, _ in pooled} | {p for _, p in pooled})
    return labels, [[pooled.get((t, p), 0) for p in labels] for t in labels]


def _protocol(
    cache,
    index,
    settings: Settings,
    plan: Plan,
    seeds: int,
    bases=None,
    depth: int = FOREST_MAX_DEPTH,
) -> ProtocolResult:
    """Mean ± std accuracy over held-out presets × seeds (forests of ``depth``),
    the confusion pooled over every run (by label, ``NO_OBJECT`` included),
    and the distinct samples without an object."""
    ids = [(r[0], r[1]) for r in index]
    y = np.array([r[2] for r in index])
    X = cache.signatures(ids, settings, bases)
    runs, topk, scores, used = [], [], [], {"train": set(), "test": set()}
    for held, train, test in protocol_splits(index, plan.train_per_object, plan.test_per_object):
        used["train"] |= set(train)
        used["test"] |= set(test)
        for seed in range(seeds):
            s = _fit_score(X, y, train, test, seed, settings, depth)
            runs.append(
                ProtocolRun(
                    held, seed, s["accuracy"], len(test), s["train_no_object"], s["no_object"]
                )
            )
            topk.append(s["top_k_accuracy"])
            scores.append(s)
    labels, confusion = _pooled(scores)
    missing = np.isnan(X).any(axis=1)
    acc = np.array([r.accuracy for r in runs])
    return ProtocolResult(
        settings=settings.to_dict(),
        forest_depth=depth,
        min_samples_split=FOREST_MIN_SPLIT,
        mean=float(acc.mean()),
        std=float(acc.std()),
        runs=runs,
        top_k=float(np.mean(topk)),
        labels=labels,
        confusion=confusion,
        test_samples=len(used["test"]),
        train_no_object=int(missing[sorted(used["train"])].sum()),
        test_no_object=int(missing[sorted(used["test"])].sum()),
    )


# what the paper ran (§III-H, §IV-B, C): its signature, eqs. (1, 2), all Kinect views
PAPER_SETTINGS = Settings(spec=PRESETS["paper"], calibration="paper")
# the configurations of §IV-B's rows, by key: name, settings, forest depth, paper's figure
CONFIGURATIONS = {
    "paper": ("paper configuration", PAPER_SETTINGS, FOREST_PAPER_DEPTH, PAPER["combined"]),
    "combined": ("combined (default)", Settings(), FOREST_MAX_DEPTH, PAPER["combined"]),
    "paper_signature": (
        "combined, the paper's signature",
        Settings(spec=PRESETS["paper"]),
        FOREST_MAX_DEPTH,
        PAPER["combined"],
    ),
    "combined_paper": (
        "combined, the paper's signature and forest",
        Settings(spec=PRESETS["paper"]),
        FOREST_PAPER_DEPTH,
        PAPER["combined"],
    ),
    "shape": ("shape only", Settings(spec=PRESETS["shape"]), FOREST_MAX_DEPTH, PAPER["shape"]),
    "colour": ("colour only", Settings(spec=PRESETS["colour"]), FOREST_MAX_DEPTH, PAPER["colour"]),
    "colour_paper_calibration": (
        "colour only, the paper's calibration",
        Settings(spec=PRESETS["colour"], calibration="paper"),
        FOREST_MAX_DEPTH,
        PAPER["colour"],
    ),
    "colour_uncalibrated": (
        "colour only, uncalibrated",
        Settings(spec=PRESETS["colour"], calibrate=False),
        FOREST_MAX_DEPTH,
        PAPER["colour"],
    ),
    "stereo": (
        "stereo, the paper's configuration",
        replace(PAPER_SETTINGS, sensor="stereo"),
        FOREST_PAPER_DEPTH,
        PAPER["combined"] - PAPER["kinect_vs_stereo"],
    ),
}
PROTOCOL = "§IV-B: train on the other presets, test on the held-out one, each in turn"


def _configuration(cache, index, plan: Plan, bases, key: str) -> ProtocolResult:
    """The §IV-B protocol of configuration ``key`` of :data:`CONFIGURATIONS`."""
    _, settings, depth, _ = CONFIGURATIONS[key]
    return _protocol(cache, index, settings, plan, plan.seeds, bases, depth)


def has_stereo(dataset: BopDataset) -> bool:
    """Whether the dataset's first scene has stereo pairs (§IV-E needs them)."""
    kinds = dataset.view_kinds(dataset.scene_ids()[0]).values()
    return "stereo-left" in kinds


def not_measured(dataset: BopDataset, keys=None) -> list[NotMeasured]:
    """The configurations of ``keys`` (default every one of
    :data:`CONFIGURATIONS`) that the dataset cannot measure, with why: the
    stereo row (§IV-E) on a dataset without stereo pairs (one generated with
    only its Kinects, or a plain RGBD dataset)."""
    keys = list(CONFIGURATIONS) if keys is None else list(keys)
    if "stereo" not in keys or has_stereo(dataset):
        return []
    name, _, _, paper = CONFIGURATIONS["stereo"]
    return [NotMeasured("stereo", name, "the dataset has no stereo images", paper)]

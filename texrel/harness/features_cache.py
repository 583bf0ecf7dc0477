"""Features of a dataset's samples, computed once and kept on disk (paper §IV).

A pure store of the recognition front end's output
(:func:`texrel.front_end.table_objects`), at two levels, each keyed by a
hash of everything it depends on:

- texlets: per (sample, sensor, views), the largest object's raw texlets
  per view and each view's colour calibration by every method of
  :data:`texrel.colour.CALIBRATIONS`, one ``.npz`` per sample. A stored
  object is read back as the front end's :class:`~texrel.front_end.TableObject`
  with the calibration asked for, so one extraction serves the raw and
  every calibrated experiment; several choices of views are made in one
  read of the sample (:meth:`FeatureCache.texlets_of_choices`).
- counts: per (sensor, views, calibration, histogram group), the pair counts
  of every sample, one ``.npz`` per key; shape groups do not depend on
  calibration and share one key. Signatures are made from counts by
  :meth:`texrel.features.FeatureSpec.from_counts`, so σ and bin sweeps cost
  no features.

Keys hold the dataset (:meth:`~texrel.dataset.BopDataset.identity`), the sensor and views, every
default of :mod:`texrel.defaults` that a signature depends on, and
:func:`code_version`, a hash of the feature code's source: a changed
default or algorithm never serves stale features. ``computed`` counts the
samples whose texlets or counts were made in this process.
"""

from __future__ import annotations

import hashlib
import importlib
import json
from functools import lru_cache
from pathlib import Path

import numpy as np

import texrel
from texrel import defaults
from texrel.colour import (
    CALIBRATIONS,
    calibration_from_params,
    patches_in_frame,
    uncalibrated,
)
from texrel.dataset import BopDataset
from texrel.errors import TexrelError
from texrel.features import FeatureSpec
from texrel.front_end import (
    Settings,
    TableObject,
    ViewTexlets,
    table_objects,
    view_calibration,
)
from texrel.relations import COLOUR_RELATIONS, relation_histograms
from texrel.texlets import Texlets
from texrel.workers import process_pool

__all__ = [
    "FEATURE_MODULES",
    "FeatureCache",
    "code_version",
    "feature_defaults",
]

# the modules a signature's value depends on, from image decoding to histograms
FEATURE_MODULES = (
    "texrel.bop",
    "texrel.camera",
    "texrel.capture",
    "texrel.colour",
    "texrel.dataset",
    "texrel.features",
    "texrel.front_end",
    "texrel.harness.features_cache",
    "texrel.histograms",
    "texrel.jit",
    "texrel.relations",
    "texrel.segmentation",
    "texrel.stereo",
    "texrel.texlets",
)
# defaults read only after the signature is made (forest, pose, metrics) or only by
# the workspace check, the default calibration method (texlet files hold every
# method's calibration) and the default signature preset (counts are stored per
# histogram, whichever preset asks for them)
_NOT_FEATURES = (
    "FOREST_",
    "POSE_",
    "CANDIDATE_",
    "RECALL_",
    "ROTATION_",
    "SYMMETRY_",
    "BOP_",
    "DISC_",
    "GRID_",
)
_NOT_FEATURES_EXACT = ("CALIBRATION", "SIGNATURE")


@lru_cache(maxsize=1)
def code_version() -> str:
    """A hash of the package version, the OpenCV and Open3D versions (SGBM,
    plane and cluster fits) and the source of :data:`FEATURE_MODULES`."""
    import cv2
    import open3d

    versions = f"{texrel.__version__} {cv2.__version__} {open3d.__version__}"
    digest = hashlib.sha256(versions.encode())
    for name in FEATURE_MODULES:
        digest.update(Path(importlib.import_module(name).__file__).read_bytes())
    return digest.hexdigest()[:16]


def feature_defaults() -> dict:
    """The defaults of :mod:`texrel.defaults` (every upper-case name) that a
    signature may depend on."""
    return {
        k: v
        for k, v in vars(defaults).items()
        if k.isupper() and not k.startswith(_NOT_FEATURES) and k not in _NOT_FEATURES_EXACT
    }


def _digest(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()[:16]


@lru_cache(maxsize=2)
def _dataset(root: str, split: str, key: str) -> BopDataset:
    """One dataset object per process and dataset version (``key``, its
    identity), so its scene tables are parsed once, not per sample."""
    return BopDataset(root, split)


def _texlet_job(job) -> None:
    """Store the front end's largest object of one sample for each of the
    sensor's view choices, raw, with every view's calibrations (absent where
    the checker is not in frame); the sample is read, and each view lifted
    and calibrated, once for all the choices."""
    root, split, key, sensor, choices, scene_id, im_id, paths = job
    chosen = [Settings(sensor=sensor, views=views, calibrate=False) for views in choices]
    names = [s.view_names() for s in chosen]
    read = None if None in names else set().union(*names)
    sample = _dataset(root, split, key).read(scene_id, im_id, chosen[0].kinds, False, read)
    capture = sample.capture.undistorted()  # once: the front end's undistortion is then a no-op
    points, calibrations, framed = {}, {}, {}
    for settings, path in zip(chosen, paths, strict=True):
        found = table_objects(capture, settings, limit=1, points=points)
        parts = found[0].views if found else ()
        out = {"views": np.array([v.name for v in parts], dtype=str)}
        for k, part in enumerate(parts):
            out[f"pts{k}"], out[f"normals{k}"], out[f"rgb{k}"] = (
                part.raw.pts,
                part.raw.normals,
                part.raw.rgb,
            )
            if part.name not in calibrations:
                view, checker = capture.view(part.name), capture.checker  # as live: undistorted
                calibrations[part.name] = {
                    m: view_calibration(view, checker, m) for m in CALIBRATIONS
                }
                framed[part.name] = checker is not None and patches_in_frame(view, checker).all()
            for method, cal in calibrations[part.name].items():
                if cal is not None:
                    out[f"cal_{method}{k}"] = cal.params
                elif framed[part.name]:  # objects hide the chart: raw colours, as live
                    out[f"hidden_{method}{k}"] = np.array(True)
        tmp = path.with_suffix(".tmp.npz")
        np.savez(tmp, **out)
        tmp.replace(path)


def _stored_object(data, calibration: str | None) -> TableObject | None:
    """The object of a texlet file (its arrays ``data``) with the views'
    ``calibration`` method (None: raw colours); None when nothing was found.

    A view whose checker objects hid (too few patches seen) keeps its raw
    colours. Raises TexrelError when a view's checker was out of its frame.
    """
    parts = []
    for k, name in enumerate(data["views"].tolist()):
        cal = None
        if calibration is not None:
            key = f"cal_{calibration}{k}"
            if key in data:
                cal = calibration_from_params(calibration, data[key])
            elif f"hidden_{calibration}{k}" not in data:
                raise TexrelError(uncalibrated(name))
        raw = Texlets(data[f"pts{k}"], data[f"normals{k}"], data[f"rgb{k}"])
        parts.append(ViewTexlets(name, raw, cal))
    return TableObject(None, tuple(parts)) if parts else None


def _count_job(job):
    path, calibration, groups = job
    with np.load(path) as data:
        found = _stored_object(data, calibration)
    if found is None or len(found.texlets) < 2:
        return None
    t = found.texlets
    return relation_histograms(t.pts, t.normals, t.rgb, groups)


class FeatureCache:
    """Features of one dataset under ``folder``.

    Parameters
    ----------
    folder : Path
        Cache folder (created).
    dataset : BopDataset
    jobs : int
        Worker processes for missing features.
    log : callable, optional

    Use it in a ``with`` block (or call :meth:`close`) to stop the workers.
    """

    def __init__(self, folder, dataset: BopDataset, jobs: int = 1, log=None):
        if jobs < 1:
            raise TexrelError(f"jobs must be at least 1, got {jobs}")
        self.folder, self.dataset, self.jobs, self.log = Path(folder), dataset, jobs, log
        self.folder.mkdir(parents=True, exist_ok=True)
        self.dataset_key = dataset.identity()
        self.computed = 0
        self._pool = None

    def _map(self, fn, jobs: list) -> list:
        if self.jobs > 1 and len(jobs) > 1:
            if self._pool is None:  # one pool for every pass: workers import once
                self._pool = process_pool(self.jobs)
            return list(self._pool.map(fn, jobs, chunksize=4))
        return [fn(j) for j in jobs]

    def close(self) -> None:
        """Stop the worker processes (the cache stays usable)."""
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def __enter__(self) -> FeatureCache:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _texlet_folder(self, sensor: str, views) -> Path:
        key = _digest(
            {
                "dataset": self.dataset_key,
                "sensor": sensor,
                "views": sorted(views),
                "defaults": feature_defaults(),
                "code": code_version(),
            }
        )
        return self.folder / f"texlets-{sensor}-{key}"

    def texlets(self, ids, sensor: str, views=()) -> list[Path]:
        """The texlet files of samples ``ids`` ((scene, image) pairs) for the
        sensor's ``views`` (empty: all), made if missing."""
        return self.texlets_of_choices(ids, sensor, [tuple(views)])[tuple(views)]

    def texlets_of_choices(self, ids, sensor: str, choices) -> dict:
        """The texlet files of samples ``ids`` for each choice of the sensor's
        views (a list of view tuples, empty: all), made if missing, each
        sample read once for every choice it misses.

        Returns
        -------
        dict views -> list of Path, in the order of ``ids``.
        """
        choices = list(dict.fromkeys(tuple(v) for v in choices))
        out = {}
        for views in choices:
            folder = self._texlet_folder(sensor, views)
            folder.mkdir(exist_ok=True)
            out[views] = [folder / f"{s:06d}_{i:06d}.npz" for s, i in ids]
        root, split, key = str(self.dataset.root), self.dataset.split, self.dataset_key
        missing = []
        for k, (s, i) in enumerate(ids):
            todo = [v for v in choices if not out[v][k].exists()]
            if todo:
                paths = [out[v][k] for v in todo]
                missing.append((root, split, key, sensor, tuple(todo), s, i, paths))
        if missing:
            if self.log:
                what = ", ".join(f"views {list(v) or 'all'}" for v in choices)
                self.log(f"texlets ({sensor}, {what}): {len(missing)} samples")
            self._map(_texlet_job, missing)
            self.computed += sum(len(m[4]) for m in missing)
        return out

    def _count_path(self, sensor, views, calibration, group) -> Path:
        relations, bins = group
        colour = bool(COLOUR_RELATIONS & set(relations))
        key = _digest(
            {
                "texlets": self._texlet_folder(sensor, views).name,
                "calibration": calibration if colour else None,
                "group": [list(relations), bins],
            }
        )
        return self.folder / f"counts-{'-'.join(relations)}-{bins}-{key}.npz"

    def counts(self, ids, sensor: str, views, calibration: str | None, groups) -> dict:
        """Pair counts per group for samples ``ids``, colours corrected by the
        ``calibration`` method (None: raw).

        Returns
        -------
        dict (relations, bins) -> (n, bins**d) float64, rows NaN where the
        sample had no object.
        """
        ids = [tuple(map(int, i)) for i in ids]
        groups = list(dict.fromkeys((tuple(r), int(b)) for r, b in groups))
        stored, wanted = {}, {}
        for g in groups:
            path = self._count_path(sensor, views, calibration, g)
            table = {}
            if path.exists():
                with np.load(path) as data:
                    table = {
                        tuple(k): row
                        for k, row in zip(data["ids"].tolist(), data["counts"], strict=True)
                    }
            stored[g] = (path, table)
            wanted[g] = [i for i in ids if i not in table]
        todo = sorted({i for g in groups for i in wanted[g]})
        if todo:
            if self.log:
                what = f"{sensor}, views {list(views) or 'all'}, calibration {calibration}"
                self.log(f"relations ({what}): {len(todo)} samples, {len(groups)} histograms")
            paths = dict(zip(todo, self.texlets(todo, sensor, views), strict=True))
            need = {g: set(wanted[g]) for g in groups}
            jobs = [(paths[i], calibration, [g for g in groups if i in need[g]]) for i in todo]
            results = self._map(_count_job, jobs)
            self.computed += len(todo)
            for i, job, result in zip(todo, jobs, results, strict=True):
                for k, g in enumerate(job[2]):
                    size = g[1] ** len(g[0])
                    stored[g][1][i] = np.full(size, np.nan) if result is None else result[k].ravel()
            for g in groups:
                path, table = stored[g]
                if wanted[g]:
                    keys = sorted(table)
                    tmp = path.with_suffix(".tmp.npz")
                    np.savez(
                        tmp,
                        ids=np.array(keys).reshape(-1, 2),
                        counts=np.array([table[k] for k in keys]),
                    )
                    tmp.replace(path)
        return {g: np.array([stored[g][1][i] for i in ids]) for g in groups}

    def signatures(self, ids, settings: Settings, bases: dict | None = None) -> np.ndarray:
        """(n, spec.size) signatures of samples ``ids``; NaN rows where no object was found.

        ``bases`` maps a relation tuple to a finer bin count that its
        histograms' counts are summed down from (bin edges nest when the
        base is a multiple), so one pass serves a whole bin sweep.
        """
        spec: FeatureSpec = settings.spec
        calibration = settings.calibration if settings.calibrate else None
        groups = spec.groups(bases)
        counts = self.counts(ids, settings.sensor, settings.views, calibration, groups)
        return spec.from_counts(counts, bases)

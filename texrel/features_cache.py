"""Features of a dataset's samples, computed once and kept on disk (paper §IV).

Two levels, each keyed by a hash of what decides it:

- texlets: per (sample, sensor), every view's raw texlets (segmentation on
  all the sensor's views) and its colour calibrations (every method of
  :data:`texrel.colour.CALIBRATIONS`), one ``.npz`` per sample. Calibration
  is applied to texlet colours, as recognition does, so one extraction
  serves the raw and every calibrated experiment.
- counts: per (sensor, views, calibration, histogram group), the pair counts
  of every sample, one ``.npz`` per key. Shape groups do not depend on
  calibration and share one key. The σ of a spec is applied to the counts
  when a signature is asked for, so σ sweeps cost nothing.

The dataset is identified by its manifest's hash; the texlet and relation
tolerances by :mod:`texrel.defaults`. ``computed`` counts the samples whose
texlets or counts were made in this process (a warm run makes none).
"""

from __future__ import annotations

import hashlib
import json
from functools import lru_cache
from pathlib import Path

import numpy as np

from texrel import defaults
from texrel.capture import Capture
from texrel.colour import CALIBRATIONS, calibration_from_params, read_patches
from texrel.dataset import BopDataset
from texrel.errors import TexrelError
from texrel.features import FeatureSpec
from texrel.histograms import smooth
from texrel.recognize import Settings, sensor_views
from texrel.relations import relation_histograms
from texrel.segmentation import segment
from texrel.texlets import extract
from texrel.workers import process_pool

__all__ = ["COLOUR_RELATIONS", "FeatureCache", "rebin"]

COLOUR_RELATIONS = frozenset("LabHSV")
_TEXLET_FORMAT = 2  # the arrays a texlet file holds (2: one calibration per method)
_TEXLET_KEYS = (  # the defaults a texlet file depends on
    "TEXLET_STRIDE",
    "TEXLET_RADIUS",
    "TEXLET_MIN_POINTS",
    "TEXLET_FLATNESS",
    "SEGMENT_STRIDE",
    "PLANE_DISTANCE",
    "PLANE_ITERATIONS",
    "PLANE_SCORE_POINTS",
    "TABLE_CLEARANCE",
    "CLUSTER_EPS",
    "CLUSTER_MIN_POINTS",
    "CLUSTER_STRIDE",
    "CLUSTER_CORE_POINTS",
    "CALIBRATION_MARGIN",
    "CALIBRATION_WINDOW",
    "SGBM_MIN_DISPARITY",
    "SGBM_NUM_DISPARITIES",
    "SGBM_BLOCK_SIZE",
    "SGBM_UNIQUENESS",
    "SGBM_SPECKLE_WINDOW",
    "SGBM_SPECKLE_RANGE",
    "SGBM_DISP12_MAX_DIFF",
)


def _digest(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()[:16]


@lru_cache(maxsize=2)
def _dataset(root: str, split: str, key: str) -> BopDataset:
    """One dataset object per process and dataset version (``key``, the
    manifest's hash), so its scene tables are parsed once, not per sample."""
    return BopDataset(root, split)


def _texlets_of(root: str, split: str, key: str, sensor: str, scene_id: int, im_id: int) -> dict:
    """Per view: raw texlets (absent when nothing is on the table) and calibration."""
    settings = Settings(sensor=sensor)
    sample = _dataset(root, split, key).read(scene_id, im_id, settings.kinds, masks=False)
    views = sensor_views(sample.capture, settings)
    points = {v.name: v.points() for v in views}
    clusters = segment(
        Capture(tuple(views), sample.capture.lighting, sample.capture.checker), points=points
    )
    out = {"views": np.array([v.name for v in views])}
    for k, view in enumerate(views):
        if clusters:
            tex = extract(view, clusters[0].masks[view.name], points=points[view.name])
            out[f"pts{k}"], out[f"normals{k}"], out[f"rgb{k}"] = tex.pts, tex.normals, tex.rgb
        try:  # kept for the calibrated experiments; absent when the checker cannot be read
            patches = read_patches(view, sample.capture.checker)
            for method, fit in CALIBRATIONS.items():
                out[f"cal_{method}{k}"] = fit(patches).params
        except (TexrelError, AttributeError):
            pass
    return out


def _texlet_job(job):
    root, split, key, sensor, scene_id, im_id, path = job
    data = _texlets_of(root, split, key, sensor, scene_id, im_id)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, **data)
    tmp.replace(path)


def _fused(data, views, calibration: str | None):
    """Fused texlets of the chosen views from a texlet file's arrays, colours
    corrected by the ``calibration`` method (None: raw); None if none."""
    names = list(data["views"])
    parts = []
    for name in views or names:
        if name not in names:
            raise TexrelError(f"no view {name!r} in the cached texlets (views: {names})")
        k = names.index(name)
        if f"pts{k}" not in data:
            return None
        rgb = data[f"rgb{k}"]
        if calibration is not None and len(rgb):
            if f"cal_{calibration}{k}" not in data:
                raise TexrelError(f"{name}: the colour checker could not be read for calibration")
            cal = calibration_from_params(calibration, data[f"cal_{calibration}{k}"])
            rgb = np.clip(cal.correct(rgb * 255.0) / 255.0, 0, 1)
        parts.append((data[f"pts{k}"], data[f"normals{k}"], rgb))
    pts = np.vstack([p for p, _, _ in parts])
    if len(pts) < 2:
        return None
    return pts, np.vstack([n for _, n, _ in parts]), np.vstack([c for _, _, c in parts])


def _count_job(job):
    path, views, calibration, groups = job
    with np.load(path) as data:
        fused = _fused(data, views, calibration)
    if fused is None:
        return None
    return relation_histograms(*fused, groups)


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
        self.folder, self.dataset, self.jobs, self.log = Path(folder), dataset, jobs, log
        self.folder.mkdir(parents=True, exist_ok=True)
        manifest = dataset.root / "manifest.json"
        ident = manifest.read_bytes() if manifest.exists() else str(dataset.root).encode()
        self.dataset_key = hashlib.sha256(ident + dataset.split.encode()).hexdigest()[:16]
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

    def _texlet_folder(self, sensor: str) -> Path:
        key = _digest(
            {
                "format": _TEXLET_FORMAT,
                "dataset": self.dataset_key,
                "sensor": sensor,
                "defaults": {k: getattr(defaults, k) for k in _TEXLET_KEYS},
            }
        )
        return self.folder / f"texlets-{sensor}-{key}"

    def texlets(self, ids, sensor: str) -> list[Path]:
        """The texlet files of samples ``ids`` ((scene, image) pairs), made if missing."""
        folder = self._texlet_folder(sensor)
        folder.mkdir(exist_ok=True)
        paths = [folder / f"{s:06d}_{i:06d}.npz" for s, i in ids]
        root, split, key = str(self.dataset.root), self.dataset.split, self.dataset_key
        missing = [
            (root, split, key, sensor, s, i, p)
            for (s, i), p in zip(ids, paths, strict=True)
            if not p.exists()
        ]
        if missing:
            if self.log:
                self.log(f"texlets ({sensor}): {len(missing)} samples")
            self._map(_texlet_job, missing)
            self.computed += len(missing)
        return paths

    def _count_path(self, sensor, views, calibration, group) -> Path:
        relations, bins = group
        colour = bool(COLOUR_RELATIONS & set(relations))
        key = _digest(
            {
                "texlets": self._texlet_folder(sensor).name,
                "views": sorted(views),
                "calibration": calibration if colour else None,
                "group": [list(relations), bins],
                "ranges": {r: defaults.RELATION_RANGES[r] for r in relations},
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
            paths = dict(zip(todo, self.texlets(todo, sensor), strict=True))
            need = {g: set(wanted[g]) for g in groups}
            jobs = [
                (paths[i], tuple(views), calibration, [g for g in groups if i in need[g]])
                for i in todo
            ]
            results = self._map(_count_job, jobs)
            self.computed += len(todo)
            for i, job, result in zip(todo, jobs, results, strict=True):
                for k, g in enumerate(job[3]):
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
        bases = bases or {}
        source = {h: (h.relations, bases.get(h.relations, h.bins)) for h in spec.histograms}
        for h, (_, base) in source.items():
            if base % h.bins:
                raise TexrelError(f"histogram {h.name}: {h.bins} bins do not divide {base}")
        calibration = settings.calibration if settings.calibrate else None
        counts = self.counts(ids, settings.sensor, settings.views, calibration, source.values())
        parts = []
        for h in spec.histograms:
            base, d = source[h][1], len(h.relations)
            rows = counts[source[h]].reshape((len(ids),) + (base,) * d)
            hist = rebin(rows, h.bins, batch=True)
            totals = hist.reshape(len(ids), -1).sum(axis=1).reshape((-1,) + (1,) * d)
            with np.errstate(invalid="ignore", divide="ignore"):
                hist = np.where(totals > 0, hist / totals, 0.0)
            hist[np.isnan(totals).ravel()] = np.nan  # no object: the row stays NaN
            parts.append(smooth(hist, h.sigma, batch=True).reshape(len(ids), h.size))
        return np.hstack(parts)


def rebin(counts: np.ndarray, bins: int, batch: bool = False) -> np.ndarray:
    """(B,) * D counts summed down to (bins,) * D (B a multiple of bins); with
    ``batch``, the first axis indexes histograms."""
    lead = counts.shape[:1] if batch else ()
    base, d = counts.shape[len(lead)], counts.ndim - len(lead)
    f = base // bins
    axes = tuple(range(len(lead) + 1, len(lead) + 2 * d, 2))
    return counts.reshape(lead + sum(((bins, f) for _ in range(d)), ())).sum(axis=axes)

"""Segmentation on real or simulated captures, judged against their ground truth.

:func:`run` segments every capture of its sources (organised PCDs, BOP
datasets; :mod:`texrel.sources`) with one method of
:func:`texrel.segmentation.segment`, writes each capture's clusters as a
label image and an overlay per view, and, where the source has ground truth,
scores them (:func:`texrel.segmentation.segmentation_scores`): parts held
whole (one cluster holds more than half of the part and the part more than
half of the cluster), clusters that merge parts, parts split between
clusters, precision (whole parts over clusters) and recall (whole parts over
parts); per capture, per category where the source has categories (the
Object Segmentation Database's test scenes by number) and pooled. A single
view needs no colour checker and no second camera: its workspace is the
table it sees.
"""

from __future__ import annotations

import colorsys
import re
import shutil
import tempfile
from pathlib import Path

import numpy as np

from texrel.bop import write_json, write_png
from texrel.errors import TexrelError
from texrel.segmentation import check_segmentation, segment, segmentation_scores
from texrel.sources import Source, read_captures

__all__ = ["OSD_CATEGORIES", "category", "run", "score", "table_markdown"]

# The Object Segmentation Database's test scenes by number (Richtsfeld et al. 2012)
OSD_CATEGORIES = (
    ("boxes", 0, 15),
    ("stacked boxes", 16, 23),
    ("occluded objects", 24, 30),
    ("cylindrical objects", 31, 42),
    ("mixed objects", 43, 54),
    ("complex scenes", 55, 65),
)
COUNTS = ("clusters", "instances", "correct", "merged", "split")


def category(source: Source) -> str | None:
    """The database category of a test scene (``test<N>``), else None."""
    match = re.fullmatch(r"test(\d+)", source.name)
    if match is None:
        return None
    n = int(match.group(1))
    return next((name for name, lo, hi in OSD_CATEGORIES if lo <= n <= hi), None)


def score(clusters, source: Source) -> dict | None:
    """The clusters of a capture against its instances (None without ground
    truth): the counts of :func:`~texrel.segmentation.segmentation_scores`
    over the views, instances counted where visible with depth, plus
    ``precision`` and ``recall``."""
    if source.masks is None:
        return None
    views = [v for v in source.capture.rgbd_views if source.masks.get(v.name) is not None]
    ids = sorted({int(k) for v in views for k in np.unique(source.masks[v.name]) if k > 0})
    overlap = np.zeros((len(clusters), len(ids)), np.int64)
    cluster_px = np.zeros(len(clusters), np.int64)
    instance_px = np.zeros(len(ids), np.int64)
    for view in views:
        seen = np.isfinite(view.depth)
        truth = np.where(seen, source.masks[view.name], 0)
        for k, i in enumerate(ids):
            instance_px[k] += int((truth == i).sum())
        for c, cluster in enumerate(clusters):
            mask = cluster.masks.get(view.name)
            if mask is None:
                continue
            cluster_px[c] += int(mask.sum())
            hit = np.bincount(truth[mask].ravel(), minlength=max(ids, default=0) + 1)
            overlap[c] += hit[ids]
    present = instance_px > 0
    counts = segmentation_scores(overlap[:, present], cluster_px, instance_px[present])
    return counts | _rates(counts)


def _rates(counts: dict) -> dict:
    c, n, k = counts["clusters"], counts["instances"], counts["correct"]
    return {"precision": k / c if c else 0.0, "recall": k / n if n else 0.0}


def _colours(n: int) -> np.ndarray:
    """(n, 3) float distinct colours in [0, 255] (hues by the golden ratio)."""
    hues = [colorsys.hsv_to_rgb((0.618034 * k) % 1.0, 0.85, 1.0) for k in range(n)]
    return 255.0 * np.array(hues).reshape(-1, 3)


def _write(folder: Path, clusters, source: Source) -> None:
    """Per view, ``clusters_<view>.png`` (16-bit: 0 none, c + 1 cluster c) and
    ``overlay_<view>.png`` (the image, clusters tinted)."""
    folder.mkdir(parents=True, exist_ok=True)
    palette = _colours(len(clusters))
    for view in source.capture.rgbd_views:
        labels = np.zeros(view.depth.shape, np.uint16)
        for c, cluster in enumerate(clusters):
            mask = cluster.masks.get(view.name)
            if mask is not None:
                labels[mask] = c + 1
        write_png(folder / f"clusters_{view.name}.png", labels)
        overlay = view.rgb.astype(np.float32)
        hit = labels > 0
        overlay[hit] = 0.45 * overlay[hit] + 0.55 * palette[labels[hit] - 1]
        write_png(folder / f"overlay_{view.name}.png", overlay.astype(np.uint8))


def _pooled(rows: list[dict]) -> dict:
    counts = {k: sum(r[k] for r in rows) for k in COUNTS}
    return counts | _rates(counts) | {"captures": len(rows)}


def run(paths, out, method: str, log=print) -> dict:
    """Segment every capture of ``paths`` with ``method`` and write the report.

    Parameters
    ----------
    paths : sequence of str or Path
        Sources (:func:`texrel.sources.read_captures`).
    out : str or Path
        Report folder: ``<capture>/clusters_<view>.png`` and ``overlay_<view>.png``
        per capture, ``segment.json`` and ``segment.md``. Written only when
        every source was read (nothing is written on a bad input).
    method : str
        A method of :data:`~texrel.segmentation.SEGMENTATIONS`.

    Returns
    -------
    dict: ``method``, ``captures`` (name -> scores or None), ``skipped``
    (the PCDs of a folder that are no capture, with why), ``categories``
    (name -> pooled scores) and ``pooled`` (None without ground truth).
    """
    check_segmentation(method)
    paths = [Path(p) for p in paths]
    if not paths:
        raise TexrelError("segment: give at least one source")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=".segment-", dir=out.parent))
    try:
        captures, groups, skipped = {}, {}, {}

        def skip(file, err):
            skipped[str(file)] = str(err)
            log(f"skipped {err}")

        for path in paths:
            for source in read_captures(path, skip=skip):
                clusters = segment(source.capture, method=method)
                _write(stage / source.name, clusters, source)
                scores = score(clusters, source)
                captures[source.name] = scores
                if scores is not None:
                    groups.setdefault(category(source), []).append(scores)
                log(f"{source.name}: {len(clusters)} clusters" + _line(scores))
        scored = [s for s in captures.values() if s is not None]
        report = {
            "method": method,
            "sources": [str(p) for p in paths],
            "captures": captures,
            "skipped": skipped,
            "categories": {k: _pooled(v) for k, v in groups.items() if k is not None},
            "pooled": _pooled(scored) if scored else None,
        }
        write_json(stage / "segment.json", report)
        (stage / "segment.md").write_text(table_markdown(report))
        out.mkdir(parents=True, exist_ok=True)
        for item in stage.iterdir():
            target = out / item.name
            if target.is_dir():
                shutil.rmtree(target)
            item.replace(target)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return report


def _line(scores) -> str:
    if scores is None:
        return " (no ground truth)"
    return (
        f", {scores['correct']} of {scores['instances']} parts whole, "
        f"{scores['merged']} merged, {scores['split']} split"
    )


def table_markdown(report: dict) -> str:
    """One row per category and the pooled row: parts whole, clusters merged
    and parts split (each as a share with its count), precision, recall."""
    head = (
        f"Segmentation `{report['method']}`\n\n"
        "| captures | parts | whole | clusters | merged | split | precision | recall |\n"
        "|---|---|---|---|---|---|---|---|\n"
    )
    rows = [
        (name, report["categories"][name])
        for name, _, _ in OSD_CATEGORIES
        if name in report["categories"]
    ]
    if report["pooled"] is not None:
        rows.append(("pooled", report["pooled"]))
    lines = []
    for name, s in rows:
        n, c = max(s["instances"], 1), max(s["clusters"], 1)
        lines.append(
            f"| {name} ({s['captures']}) | {s['instances']} | {100 * s['correct'] / n:.0f} % "
            f"({s['correct']}) | {s['clusters']} | {100 * s['merged'] / c:.0f} % ({s['merged']}) | "
            f"{100 * s['split'] / n:.0f} % ({s['split']}) | {s['precision']:.2f} | "
            f"{s['recall']:.2f} |"
        )
    return head + "\n".join(lines) + "\n"

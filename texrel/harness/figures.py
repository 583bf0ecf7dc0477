"""Plots mirroring the paper's Figs. 9–16 from experiment results.

:func:`write_figures` draws every figure of :data:`FIGURES` into a report
folder (:func:`texrel.harness.report.write_report` writes them beside
``report.md``); :func:`save_figure` writes any figure in one step.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from texrel.bop import write_bytes
from texrel.dataset import BopDataset
from texrel.harness.results import ExperimentResults, Row, SweepRow
from texrel.harness.studies import LAB, SHAPE
from texrel.training import NO_OBJECT

__all__ = ["FIGURES", "save_figure", "write_figures"]

FIGURES = {
    "fig09_colour_bins.png": "Fig. 9: CIELAB relation sets against bins per dimension (σ = 1)",
    "fig10_colour_spaces.png": "Fig. 10: CIELAB vs HSV relation sets, with and without calibration",
    "fig11_colour_dimensionality.png": "Fig. 11: the CIELAB relations as 1D, 2D or 3D histograms",
    "fig12_shape_bins.png": "Fig. 12: shape relation sets against bins per dimension (σ = 0.5)",
    "fig13_combined.png": "Fig. 13: every configuration under the §IV-B protocol",
    "fig14_learning_curves.png": "Fig. 14: accuracy against training samples per object",
    "fig15_sensors.png": "Fig. 15: Kinect vs stereo, the paper's configuration",
    "fig16_least_recognised.png": "Fig. 16: the least recognised objects and their confusions",
}


def save_figure(fig, path) -> None:
    """Write a figure as PNG in one step, then close it."""
    import io

    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100)
    plt.close(fig)
    write_bytes(Path(path), buffer.getvalue())


def _figure(rows: list[SweepRow], figure: str) -> list[SweepRow]:
    return [r for r in rows if r.figure == figure]


def _dims(r: SweepRow, sets: dict) -> str:
    return f"{r.set} ({len(sets[r.set])}D)"


def _bins_plot(path, rows: list[SweepRow], sets: dict, title: str) -> None:
    """A Fig. 9 / 12 panel: each relation set's accuracy over the bins it ran."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4))
    for name in dict.fromkeys(r.set for r in rows):
        group = sorted((r for r in rows if r.set == name), key=lambda r: r.bins[0])
        ax.errorbar(
            [r.bins[0] for r in group],
            [100 * r.mean for r in group],
            yerr=[100 * r.std for r in group],
            marker="o",
            capsize=3,
            label=_dims(group[0], sets),
        )
    ax.set_xscale("log")
    ticks = sorted({r.bins[0] for r in rows})
    ax.set_xticks(ticks, [str(b) for b in ticks])
    ax.minorticks_off()
    ax.set_xlabel("bins per dimension (as run)")
    ax.set_ylabel("accuracy (%)")
    ax.set_title(f"{title}, {rows[0].runs} runs per point" if rows else title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path)


def _variant(r: SweepRow) -> str:
    return f"σ = {r.sigma:g}, " + ("calibrated" if r.calibrate else "uncalibrated")


def _grouped_bars(path, rows: list[SweepRow], title: str) -> None:
    """A Fig. 10 / 11 panel: one group of bars per relation set, one bar per
    (σ, calibration) variant."""
    import matplotlib.pyplot as plt

    names = list(dict.fromkeys(r.set for r in rows))
    variants = list(dict.fromkeys(map(_variant, rows)))
    width = 0.8 / len(variants)
    fig, ax = plt.subplots(figsize=(max(6.5, 0.6 * len(names)), 4.5))
    for k, variant in enumerate(variants):
        mine = {r.set: r for r in rows if _variant(r) == variant}
        xs = [i + (k - (len(variants) - 1) / 2) * width for i, n in enumerate(names) if n in mine]
        hits = [mine[n] for n in names if n in mine]
        ax.bar(
            xs,
            [100 * r.mean for r in hits],
            width,
            yerr=[100 * r.std for r in hits],
            capsize=2,
            label=variant,
        )
    bins = {r.set: r.bins for r in rows}
    labels = [f"{n}, bins {bins[n]}" for n in names]
    ax.set_xticks(range(len(names)), labels, rotation=35, ha="right", fontsize=7)
    ax.set_ylabel("accuracy (%)")
    ax.set_ylim(0, 100)
    ax.set_title(f"{title}, {rows[0].runs} runs per bar" if rows else title, fontsize=9)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path)


def _bars(path, labels, rows: list[Row], title):
    """Fig. 13 / 15: one bar (mean ± std over its runs) per configuration."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.5))
    means, stds = [100 * r.mean for r in rows], [100 * r.std for r in rows]
    ax.bar(labels, means, yerr=stds, capsize=4)
    runs = "/".join(str(n) for n in sorted({r.runs for r in rows}))
    title = f"{title}, {runs} runs per bar"
    ax.tick_params(axis="x", labelrotation=30)
    for label in ax.get_xticklabels():
        label.set_horizontalalignment("right")
    ax.set_ylabel("accuracy (%)")
    ax.set_ylim(0, 100)
    ax.set_title(title, fontsize=9)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path)


def _curves_plot(path, curves):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for views, points in curves.items():
        n = sorted(int(k) for k in points)
        runs = points[str(n[0])].runs
        ax.errorbar(
            n,
            [100 * points[str(k)].mean for k in n],
            yerr=[100 * points[str(k)].std for k in n],
            marker="o",
            capsize=3,
            label=f"{views} view(s), {len(runs)} runs",
        )
    ax.set_xlabel("training samples per object")
    ax.set_ylabel("accuracy (%)")
    ax.set_title(FIGURES["fig14_learning_curves.png"])
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    save_figure(fig, path)


def _thumbnail(dataset: BopDataset, scene_id: int, im_id: int, size: int = 96) -> np.ndarray:
    """The object's crop from the first RGBD view (its ground-truth mask's box)."""
    import cv2

    sample = dataset.read(scene_id, im_id)
    view = sample.capture.rgbd_views[0]
    mask = sample.truth.masks[view.name] > 0
    if not mask.any():
        return np.zeros((size, size, 3), np.uint8)
    rows, cols = np.nonzero(mask)
    r0, r1, c0, c1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
    pad = max(r1 - r0, c1 - c0) // 4
    crop = view.rgb[max(r0 - pad, 0) : r1 + pad, max(c0 - pad, 0) : c1 + pad]
    return cv2.resize(crop, (size, size), interpolation=cv2.INTER_AREA)


def _least_plot(path, dataset: BopDataset, least, index_of):
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(
        max(len(least), 1), 4, figsize=(8, 2.2 * max(len(least), 1)), squeeze=False
    )
    for ax in axes.ravel():
        ax.axis("off")
    for row, item in enumerate(least):
        objs = [(item.obj_id, item.accuracy)] + [(o, share) for o, share in item.confused_with]
        for col, (obj, share) in enumerate(objs[:4]):
            where = index_of.get(obj)
            if where is not None:
                axes[row, col].imshow(_thumbnail(dataset, *where))
            label = (
                f"obj {obj}: {100 * share:.0f}% right"
                if col == 0
                else f"as {_object(obj)}: {100 * share:.0f}%"
            )
            axes[row, col].set_title(label, fontsize=8)
    fig.suptitle(FIGURES["fig16_least_recognised.png"], fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)


def _object(obj_id: int) -> str:
    """How the report names a predicted label ("no object" for ``NO_OBJECT``)."""
    return "no object" if obj_id == NO_OBJECT else f"obj {obj_id}"


def write_figures(results: ExperimentResults, dataset: BopDataset, out: Path) -> None:
    """Draw every figure of :data:`FIGURES` into the folder ``out``."""
    sweeps = results.sweeps
    _bins_plot(
        out / "fig09_colour_bins.png",
        _figure(sweeps, "fig09"),
        LAB,
        FIGURES["fig09_colour_bins.png"],
    )
    _grouped_bars(
        out / "fig10_colour_spaces.png",
        _figure(sweeps, "fig10"),
        FIGURES["fig10_colour_spaces.png"],
    )
    _grouped_bars(
        out / "fig11_colour_dimensionality.png",
        _figure(sweeps, "fig11"),
        FIGURES["fig11_colour_dimensionality.png"],
    )
    _bins_plot(
        out / "fig12_shape_bins.png",
        _figure(sweeps, "fig12"),
        SHAPE,
        FIGURES["fig12_shape_bins.png"],
    )
    rows = results.rows
    _bars(out / "fig13_combined.png", [r.name for r in rows], rows, FIGURES["fig13_combined.png"])
    _curves_plot(out / "fig14_learning_curves.png", results.learning_curves)
    sensors = {"Kinect": results.row("paper"), "stereo": results.row("stereo")}
    sensors = {k: r for k, r in sensors.items() if r is not None}
    _bars(
        out / "fig15_sensors.png",
        list(sensors),
        list(sensors.values()),
        FIGURES["fig15_sensors.png"],
    )
    index_of = {}
    for item in results.least_recognised:
        if item.sample:
            index_of[item.obj_id] = tuple(item.sample)
    for item in results.least_recognised:
        for obj, _ in item.confused_with:
            if obj not in index_of:
                scene = next(
                    (
                        s
                        for s in dataset.scene_ids()
                        if dataset.obj_ids(s, dataset.image_ids(s)[0]) == [obj]
                    ),
                    None,
                )
                if scene is not None:
                    index_of[obj] = (scene, dataset.image_ids(scene)[0])
    _least_plot(out / "fig16_least_recognised.png", dataset, results.least_recognised, index_of)

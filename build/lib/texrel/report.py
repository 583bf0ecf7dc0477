"""Plots mirroring the paper's Figs. 9–16 and ``report.md`` from experiment results."""

from __future__ import annotations

import json
import platform
from dataclasses import asdict
from pathlib import Path

import numpy as np

from texrel.bop import write_bytes, write_json
from texrel.dataset import BopDataset
from texrel.defaults import CALIBRATION
from texrel.harness.experiment import DEFAULTS, LAB, SHAPE
from texrel.harness.results import PAPER, ExperimentResults, Plan, Row, SweepRow, Validation
from texrel.training import NO_OBJECT

__all__ = ["FIGURES", "save_figure", "write_report"]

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


def _row(name, ours, paper, unit="%"):
    if ours is None:
        return f"| {name} | n/a | {paper}{unit} | |"
    return f"| {name} | {ours:.1f}{unit} | {paper}{unit} | {ours - paper:+.1f} |"


def _config_row(r: Row) -> str:
    """A markdown row of one configuration (see :class:`texrel.harness.results.Row`)."""
    departs = "; ".join(r.departures) or "— (the paper's configuration)"
    diff = "" if r.paper is None else f"{100 * r.mean - r.paper:+.1f}"
    above = ""
    if r.mean > r.ceiling:
        apart = ", ".join(
            f"{'+'.join(map(str, g['objects']))}: {g['recall_sum']:.2f}" for g in r.told_apart
        )
        above = " ✗ exceeded" + (f" (recalls summed: {apart})" if apart else "")
    return (
        f"| {r.name} | {departs} | {100 * r.mean:.1f} ± {100 * r.std:.1f} % | {r.paper} % "
        f"| {diff} | {100 * r.ceiling:.0f} %{above} | {r.runs} "
        f"| {r.n_no_object} / {r.n_train_no_object} |"
    )


def _studies(results: ExperimentResults) -> list[str]:
    """The §IV-C studies' settings, choices and text-only tables."""
    c, best = results.sweep_config, results.best
    lines = [
        "## §IV-C studies",
        "",
        f"Forest depth {c['forest_depth']}, at least {c['min_samples_split']} samples to split, "
        f"calibration {c['calibration']} (eqs. 1, 2) where colours are calibrated. The studies "
        f"chose their bins, σ and arrangements on {c['chosen_on']}; the row "
        "'best of the §IV-C studies' is therefore a best-of figure, not a held-out one.",
        "",
        "Bins chosen per dimension: "
        + ", ".join(f"{k} {v}" for k, v in best.bins.items())
        + f"; σ: colour {best.colour_sigma:g}, shape {best.shape_sigma:g}; "
        f"best colour arrangement {best.colour.set} (bins {best.colour.bins}, "
        f"σ {best.colour.sigma:g}, {100 * best.colour.mean:.1f} %), best shape arrangement "
        f"{best.shape.set} (bins {best.shape.bins}, σ {best.shape.sigma:g}, "
        f"{100 * best.shape.mean:.1f} %).",
        "",
    ]
    for figure, title in (
        ("colour_sigma", "Filtering, colour (CIELAB sets at the chosen bins)"),
        ("shape_sigma", "Filtering, shape (at the chosen bins)"),
        ("shape_dimensionality", "Shape relations as 1D, 2D or 3D histograms"),
    ):
        rows = _figure(results.sweeps, figure)
        lines += [f"{title}:", "", "| set | bins | σ | accuracy | runs |", "|---|---|---|---|---|"]
        lines += [
            f"| {r.set} | {r.bins} | {r.sigma:g} | {100 * r.mean:.1f} ± {100 * r.std:.1f} % "
            f"| {r.runs} |"
            for r in rows
        ]
        lines.append("")
    return lines


def _validation(v: Validation | None) -> list[str]:
    """How the defaults were chosen: the validation's protocol and candidates."""
    lines = ["## How the defaults were chosen", ""]
    if v is None:
        return [
            *lines,
            "No validation was given (`--validation`): this report cannot say on what "
            "the defaults were chosen.",
            "",
        ]
    verdict = "are" if v.agrees(DEFAULTS) else "are NOT"
    lines += [
        f"On `{v.dataset}` (generation seed {v.seed}, dataset {v.identity}; {v.objects} "
        f"objects, {v.samples} samples), which shares no sample with this dataset: {v.protocol}, "
        f"{v.train_per_object} training and {v.test_per_object} test samples per object, "
        f"{v.seeds} forest seeds per held-out preset. Best: signature {v.chosen.signature}, "
        f"depth {v.chosen.forest_depth}, calibration {v.chosen.calibration} "
        f"({100 * v.chosen.mean:.1f} %). The package's defaults "
        f"(`{json.dumps(DEFAULTS)}`) {verdict} the validation's choice.",
        "",
        "| signature | forest depth | calibration | accuracy | runs | no object (test) |",
        "|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {c.signature} | {c.forest_depth} | {c.calibration or 'none'} "
        f"| {100 * c.mean:.1f} ± {100 * c.std:.1f} % | {c.runs} | {c.n_no_object} |"
        for c in v.candidates
    ]
    return [*lines, ""]


def write_report(results: ExperimentResults, dataset: BopDataset, out: Path) -> Path:
    """Write ``results.json``, the figures and ``report.md`` into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "results.json", results.to_json())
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
    text = _markdown(results, dataset)
    write_bytes(out / "report.md", text.encode())
    return out / "report.md"


def _rows_table(rows: list[Row]) -> list[str]:
    return [
        "Each configuration under the §IV-B protocol (held-out lighting); each row "
        "says where it departs from the paper's configuration (none for the "
        "paper's own). Accuracy is the mean ± std over the runs; samples without an "
        "object are wrong answers (test) or left out (training). The cue ceiling is "
        "the best accuracy a signature can reach when objects that share every cue it "
        "sees cannot be told apart (shape from the dataset's models; colour from them "
        "and, for objects of one model colour, as the first Kinect saw them under the "
        "held-out preset, mean over the presets). A row above its ceiling (✗ exceeded) "
        "tells apart objects the ceiling counts as one: it sees more than the cues "
        "the ceiling counts. Beside it are the groups of objects that share every cue "
        "the row sees (by their models) whose recalls, pooled over the runs, sum above "
        "one (about one when they look alike to the signature; up to the group's size "
        "when it tells them apart): e.g. a shape-only row that tells apart two tubes of "
        "one shape sees the Kinect's holes and noisier depth on the one of carbon-black "
        "plastic (its weak near-infrared return), a material cue in the geometry.",
        "",
        "| configuration | departs from the paper | ours | paper | difference | cue ceiling | runs "
        "| no object (test / train) |",
        "|---|---|---|---|---|---|---|---|",
        *(_config_row(r) for r in rows),
    ]


def _generation(dataset: BopDataset) -> str:
    info = dataset.info()
    made_by = json.dumps(info.made_by) if info is not None else "not recorded"
    return f"Made by: `{made_by}`; this run on Python {platform.python_version()}."


def write_rows(rows: list[Row], dataset: BopDataset, plan: Plan, seconds: float, out: Path) -> Path:
    """Write ``OUT/rows.json`` and ``OUT/rows.md``.

    Parameters
    ----------
    rows : list of Row
        From :func:`texrel.harness.experiment.run_rows`.
    dataset : BopDataset
        The set they ran on (what made it is quoted).
    plan : Plan
        The protocol's plan.
    seconds : float
        Wall time of the run.
    out : Path
        The report folder (created).

    Returns
    -------
    Path
        ``OUT/rows.md``.
    """
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "rows.json", {"plan": asdict(plan), "rows": [asdict(r) for r in rows]})
    lines = [
        "# texrel: configurations of the paper's §IV-B protocol",
        "",
        f"Dataset: `{dataset.root}`. Plan: `{json.dumps(asdict(plan))}`.",
        "",
        f"Wall time: {seconds:.0f} s.",
        "",
        _generation(dataset),
        "",
        *_rows_table(rows),
    ]
    write_bytes(out / "rows.md", ("\n".join(lines) + "\n").encode())
    return out / "rows.md"


def _markdown(results: ExperimentResults, dataset: BopDataset) -> str:
    mean = _means(results)
    curves = results.learning_curves
    pct = lambda v: None if v is None else 100.0 * v  # noqa: E731
    views = len(curves)  # the last curve uses every RGBD sensor (3 in the paper's cell)
    every = curves.get(str(views), {})
    largest = max((int(k) for k in every), default=None)
    at = lambda v, n: pct(getattr(curves.get(str(v), {}).get(str(n)), "mean", None))  # noqa: E731
    one, five = at(views, 1), at(views, 5)
    # all views, one fewer and one (the paper's 3, 2 and 1); None where they coincide
    v3 = at(views, largest)
    over = results.views_over
    v3_v1 = over.get(f"{views}-1") if views >= 2 else None
    v3_v2 = over.get(f"{views}-{views - 1}") if views >= 3 else None
    top = curves[str(views)][str(largest)].top_k if largest else []
    lines = [
        "# texrel: the paper's experiments on the simulated benchmark",
        "",
        f"Dataset: `{dataset.root}` ({results.objects} objects, {results.samples} samples). "
        f"Plan: `{json.dumps(asdict(results.plan))}`.",
        "",
        _generation(dataset),
        "",
        f"Wall time: {results.seconds['total']:.0f} s "
        f"({results.features_computed} texlet files and histogram rows computed, "
        "the rest read from the cache). "
        "Per stage (s): "
        + ", ".join(f"{k} {v:.0f}" for k, v in results.seconds.items() if k != "total")
        + ".",
        "",
        "## Our numbers next to the paper's",
        "",
        *_rows_table(results.rows),
        "",
        "| figure | ours | paper | difference |",
        "|---|---|---|---|",
        _row(f"{largest} samples across presets, {views} views", v3, PAPER["random_light_20"]),
        _row("1 sample per object", one, PAPER["one_sample"]),
        _row("5 samples per object", five, PAPER["five_samples"]),
        *(
            _row(_paired_label(label, p), p.mean, PAPER[key], " pt")
            for label, p, key in (
                (f"{views} views over 1", v3_v1, "three_vs_one_views"),
                (f"{views} views over {views - 1}", v3_v2, "three_vs_two_views"),
            )
            if p is not None
        ),
        _row(
            "Kinect over stereo, the paper's configuration (points)",
            None if mean["stereo"] is None else pct(mean["paper"] - mean["stereo"]),
            PAPER["kinect_vs_stereo"],
            " pt",
        ),
        _row(
            f"top-k at 0.25, §IV-D settings (± {pct(float(np.std(top))):.1f}, {len(top)} runs)",
            pct(results.top_k),
            PAPER["top_k"],
        ),
        "",
        f"Calibration, colour only: {pct(mean['colour']):.1f} % with the default "
        f"({CALIBRATION}) calibration, {pct(mean['colour_paper_calibration']):.1f} % with the "
        f"paper's eqs. (1, 2), {pct(mean['colour_uncalibrated']):.1f} % raw; per held-out preset "
        f"`{json.dumps(results.calibration_by_held_out)}`.",
        "",
        f"Samples where segmentation found no object in the headline protocol: "
        f"{results.protocol.train_no_object} training samples (left out) and "
        f"{results.protocol.test_no_object} of {results.protocol.test_samples} test samples "
        "(wrong answers).",
        "",
        "## Reading",
        "",
        *_reading(results, views, v3_v1, v3_v2),
        "",
        *_validation(results.validation),
        *_studies(results),
        "## Figures",
        "",
    ]
    for name, title in FIGURES.items():
        lines += [f"### {title}", "", f"![{title}]({name})", ""]
    least = results.least_recognised
    lines += [
        "Least recognised (§IV-F; the confusion pooled over the §IV-D runs with every "
        "view and the most training samples, as the paper derives Fig. 16):",
        "",
    ]
    for item in least:
        taken = ", ".join(f"{_object(o)} ({100 * s:.0f} %)" for o, s in item.confused_with)
        taken = taken or "nothing"
        lines.append(f"- obj {item.obj_id}: {100 * item.accuracy:.0f} % right; taken for {taken}")
    lines.append("")
    return "\n".join(lines)


def _paired_label(name: str, p) -> str:
    """A paired comparison's row label: its spread and the runs it won."""
    return f"{name} (points, ± {p.std:.1f}, better in {p.better} of {p.runs} paired runs)"


def _means(results: ExperimentResults) -> dict:
    """Mean accuracy of every row by key (``stereo`` None when not run)."""
    return {"stereo": None} | {r.key: r.mean for r in results.rows}


def _reading(results, views: int, over_one, over_fewer) -> list[str]:
    """Each of the paper's effects: holds with the paper's sign or not (view
    counts: a positive mean difference over the same runs)."""
    m = _means(results)
    paper = PAPER["combined"] / 100.0
    fewer = f" and {views - 1}" if over_fewer is not None else ""
    checks = [
        (
            f"{views} views beat 1{fewer}, paired over the same runs",
            None
            if over_one is None
            else over_one.mean > 0 and (over_fewer is None or over_fewer.mean > 0),
        ),
        (
            "Kinect beats stereo",
            None if m["stereo"] is None else m["paper"] > m["stereo"],
        ),
        ("calibration helps colour under held-out light", m["colour"] > m["colour_uncalibrated"]),
        (
            "the paper's calibration (eqs. 1, 2) helps colour under held-out light",
            m["colour_paper_calibration"] > m["colour_uncalibrated"],
        ),
        (
            "combined beats shape only and colour only",
            m["combined"] > max(m["shape"], m["colour"]),
        ),
        (f"the default reaches the paper's {PAPER['combined']:.0f} %", m["combined"] >= paper),
        (
            f"the paper's configuration reaches {PAPER['combined']:.0f} %",
            m["paper"] >= paper,
        ),
    ]
    return [
        f"- {name}: {'yes' if ok else 'no' if ok is not None else 'not measured'}"
        for name, ok in checks
    ]

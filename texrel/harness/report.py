"""``report.md`` and ``rows.md`` from experiment results: the paper's numbers
beside ours, the reading of its effects, how the defaults were chosen and
the §IV-C studies' tables; the figures they show are drawn by
:mod:`texrel.harness.figures`."""

from __future__ import annotations

import json
import platform
from dataclasses import asdict
from pathlib import Path

import numpy as np

from texrel.bop import write_bytes, write_json
from texrel.dataset import BopDataset
from texrel.defaults import CALIBRATION
from texrel.harness.figures import FIGURES, _figure, _object, write_figures
from texrel.harness.results import PAPER, ExperimentResults, NotMeasured, Plan, Row, Validation
from texrel.harness.validation import DEFAULTS

__all__ = ["write_report", "write_rows"]


def _row(name, ours, paper, unit="%"):
    if ours is None:
        return f"| {name} | not measured | {paper}{unit} | |"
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
    write_figures(results, dataset, out)
    text = _markdown(results, dataset)
    write_bytes(out / "report.md", text.encode())
    return out / "report.md"


def _unmeasured_row(m: NotMeasured) -> str:
    """A markdown row of a configuration the dataset cannot measure."""
    return f"| {m.name} | not measured: {m.why} | — | {m.paper} % | | | | |"


def _rows_table(rows: list[Row], missing: list[NotMeasured] = ()) -> list[str]:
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
        *(_unmeasured_row(m) for m in missing),
    ]


def _generation(dataset: BopDataset) -> str:
    info = dataset.info()
    made_by = json.dumps(info.made_by) if info is not None else "not recorded"
    return f"Made by: `{made_by}`; this run on Python {platform.python_version()}."


def write_rows(
    rows: list[Row],
    dataset: BopDataset,
    plan: Plan,
    seconds: float,
    out: Path,
    missing: list[NotMeasured] = (),
) -> Path:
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
    missing : list of NotMeasured
        The rows asked for that the dataset cannot measure
        (:func:`texrel.harness.protocol.not_measured`), listed as not measured.

    Returns
    -------
    Path
        ``OUT/rows.md``.
    """
    out.mkdir(parents=True, exist_ok=True)
    write_json(
        out / "rows.json",
        {
            "plan": asdict(plan),
            "rows": [asdict(r) for r in rows],
            "not_measured": [asdict(m) for m in missing],
        },
    )
    lines = [
        "# texrel: configurations of the paper's §IV-B protocol",
        "",
        f"Dataset: `{dataset.root}`. Plan: `{json.dumps(asdict(plan))}`.",
        "",
        f"Wall time: {seconds:.0f} s.",
        "",
        _generation(dataset),
        "",
        *_rows_table(rows, missing),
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
        *_rows_table(results.rows, results.not_measured),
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

"""The main job on a cell: generate, train, evaluate, pose, experiments, report.

:func:`run_demo` generates a single-object set (objects 1..N, samples
spread over the cell's lighting presets), a few multi-object tables of
separated objects and one table of each :data:`CLUTTER` layout, trains on
every preset but the cell's last, evaluates on the last, poses the tables
(§V; the clutter tables with each segmentation method), validates the
defaults on a small set of another seed (``experiment validate --quick``),
runs ``experiment paper --quick`` (§IV) with that validation and writes
``report.md`` with the demo's own runs appended.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

from sim.config import load_cell
from sim.generate.plan import GenerateConfig
from sim.generate.run import generate
from texrel.bop import write_bytes, write_json
from texrel.dataset import BopDataset
from texrel.defaults import SEGMENTATION, SEGMENTATIONS
from texrel.errors import TexrelError
from texrel.front_end import Settings
from texrel.harness.experiment import run
from texrel.harness.pose_eval import run as pose_run
from texrel.harness.report import write_report
from texrel.harness.results import Plan
from texrel.harness.validation import validate
from texrel.training import evaluate, extract_features, train

__all__ = ["DemoResult", "run_demo"]

STAGES = ("generate", "tables", "train", "evaluate", "pose", "validation", "experiment")
CLUTTER = ("touching", "occluding")  # a table of each besides the separated ones


@dataclass(frozen=True)
class DemoResult:
    """What the demo wrote (``report``) and its figures: held-out accuracy
    ``scores`` (:func:`texrel.training.evaluate`), ``pose`` metrics
    (:func:`texrel.harness.pose_eval.run`) on the separated tables and, per
    :data:`CLUTTER` layout and segmentation method, on its table
    (``clutter``), and its wall ``seconds``."""

    report: Path
    trained_on: tuple[str, ...]
    held_out: str
    scores: dict
    pose: dict
    clutter: dict
    seconds: float

    def summary(self) -> list[str]:
        """A line each: held-out recognition, pose recall on the separated
        tables and on each clutter table, time."""
        return [
            f"recognition accuracy {100 * self.scores['accuracy']:.1f} % "
            f"(held-out {self.held_out} light)",
            f"separated tables: {_recall(self.pose)}",
            *(
                f"{layout} table, {method} segmentation: {_recall(m)}"
                for layout, by_method in self.clutter.items()
                for method, m in by_method.items()
            ),
            f"time {self.seconds:.0f} s",
        ]


def _recall(metrics: dict) -> str:
    """ADD(-S) recall at 0.1 d over every trained instance on the tables, and
    among the clusters recognised right (``pose.count`` of them)."""
    overall, right = metrics["recall_over_all_instances"], metrics["pose"]
    return (
        f"ADD(-S) recall {100 * (overall or 0):.1f} % at 0.1 d of {metrics['trained_instances']} "
        f"trained instances ({100 * right.get('recall', 0):.1f} % of the "
        f"{right['count']} recognised right)"
    )


def _segmented(layout: str, metrics: dict) -> str:
    """A sentence on how a segmentation method segmented a table set."""
    seg = metrics["segmentation"]
    method = {
        "euclidean": "Euclidean clustering, §III-A",
        "regions": "colour regions",
        "convex": "smooth patches joined at convex edges",
    }
    return (
        f"Segmentation of the {layout} tables ({method[seg['method']]}): "
        f"{seg['correct']} of {seg['instances']} objects segmented correctly, "
        f"{seg['clusters']} clusters, {seg['merged']} merged, {seg['split']} split objects."
    )


def _own_runs(result: DemoResult, out: Path) -> list[str]:
    """The report's section on the demo's own runs."""
    scores, pose, p = result.scores, result.pose, result.pose["pose"]
    lines = [
        "",
        "## The demo's own runs",
        "",
        f"Recognition, trained on {list(result.trained_on)} and tested on {result.held_out}: "
        f"{100 * scores['accuracy']:.1f} % ({scores['samples']} samples, top-k "
        f"{100 * scores['top_k_accuracy']:.1f} %).",
        "",
        f"Pose on {pose['images']} tables ({pose['clusters']} clusters): recognition "
        f"{100 * (pose['recognition_accuracy'] or 0):.1f} %, {_recall(pose)}, "
        f"median rotation error {p.get('median_re_sym', 0):.2f}°, "
        f"median translation error {p.get('median_te_sym', 0):.2f} mm among those "
        "(symmetry-aware; all figures in `pose/metrics.json`).",
        "",
    ]
    for png in sorted((out / "pose" / "overlays").glob("*.png")):
        lines += [f"![{png.stem}](pose/overlays/{png.name})", ""]
    lines += [_segmented("separated", pose), ""]
    for layout, by_method in result.clutter.items():
        for method, metrics in by_method.items():
            right = metrics["recognition_accuracy"] or 0
            folder = f"pose-{layout}-{method}"
            lines += [
                f"The {layout} table, {method} segmentation: recognition {100 * right:.1f} %, "
                f"{_recall(metrics)} (`{folder}/metrics.json`). {_segmented(layout, metrics)}",
                "",
            ]
            for png in sorted((out / folder / "overlays").glob("*.png")):
                lines += [f"![{layout} {method} {png.stem}]({folder}/overlays/{png.name})", ""]
    return lines


def run_demo(
    scene, objects_file, objects: int, samples: int, tables: int, workers: int, out
) -> DemoResult:
    """Run the demo's stages with a progress bar; see the module docstring.

    Parameters
    ----------
    scene, objects_file : str or Path
        The cell and object-set TOML files.
    objects : int
        Objects 1..``objects`` of the set.
    samples : int
        Samples per object, spread over the cell's lighting presets.
    tables : int
        Multi-object tables to pose.
    workers : int
        Processes for generation and features.
    out : str or Path
        Output folder.
    """
    from tqdm import tqdm

    out, t0 = Path(out), time.perf_counter()
    for name, value in (("objects", objects), ("samples", samples), ("tables", tables)):
        if value < 1:
            raise TexrelError(f"demo: {name} must be >= 1, got {value}")
    presets = tuple(load_cell(scene).lighting)
    if len(presets) < 2:
        raise TexrelError(f"{scene}: the demo holds out one of two or more presets, got {presets}")
    held, trained_on = presets[-1], presets[:-1]
    common = {"lighting": presets, "subset": tuple(range(1, objects + 1)), "seed": 0}
    single = GenerateConfig(str(scene), str(objects_file), "objects", samples=samples, **common)
    table_set = GenerateConfig(str(scene), str(objects_file), "tables", tables=tables, **common)
    # another seed; the quick plan's objects, two samples of each per preset
    quick = Plan.quick()
    val_ids = tuple(range(1, min(objects, quick.objects) + 1))
    val_set = replace(single, samples=2 * len(presets), seed=1, subset=val_ids)
    bar = tqdm(total=len(STAGES), desc="demo", unit="stage", file=sys.stderr)

    def stage(name, fn):
        bar.set_postfix_str(name)
        value = fn()
        bar.update()
        return value

    quiet = lambda line: None  # noqa: E731

    def make(config, folder):
        """The demo's own set: one made with other arguments (or an older
        generator) is replaced, a matching one finished or reused."""
        return generate(config, out / folder, workers, overwrite=True, log=quiet)

    clutter = {c: replace(table_set, tables=1, layout=c) for c in CLUTTER}
    stage("generate", lambda: make(single, "data"))
    stage(
        "tables",
        lambda: [make(table_set, "tables")] + [make(v, f"tables-{c}") for c, v in clutter.items()],
    )
    data, settings = BopDataset(out / "data", "train"), Settings()

    def fit():
        feats = extract_features(data, settings, trained_on, keep_clouds=True, jobs=workers)
        return train(feats["X"], feats["y"], settings, 0, feats["clouds"], feats["poses"])

    model = stage("train", fit)
    model.save(out / "model.npz")

    def test():
        feats = extract_features(data, settings, {held}, jobs=workers)
        return evaluate(model, feats["X"], feats["y"])

    scores = stage("evaluate", test)

    def poses():
        def posed(folder, into, method=SEGMENTATION):
            data = BopDataset(out / folder, "test")
            return pose_run(data, model, "training", out / into, segmentation=method)

        return posed("tables", "pose"), {
            c: {m: posed(f"tables-{c}", f"pose-{c}-{m}", m) for m in SEGMENTATIONS} for c in clutter
        }

    pose, cluttered = stage("pose", poses)

    def validation():
        make(val_set, "validation-data")
        val = BopDataset(out / "validation-data", "train")
        return validate(val, out / "validation-cache", quick, workers)

    checked = stage("validation", validation)
    write_json(out / "validation.json", checked.to_json())
    results = stage(
        "experiment", lambda: run(data, out / "cache", quick, workers, validation=checked)
    )
    bar.close()
    report = write_report(results, data, out)
    result = DemoResult(report, trained_on, held, scores, pose, cluttered, time.perf_counter() - t0)
    text = report.read_text() + "\n".join(_own_runs(result, out))
    write_bytes(report, text.encode())
    return result

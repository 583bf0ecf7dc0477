"""The ``texrel`` command line: it parses arguments and calls the library.

texrel's own verbs (train, evaluate, recognize, pose, experiment) work on
any BOP dataset. Other packages add verbs through the ``texrel.verbs``
entry point group: each entry is a function that takes the parser's
sub-parsers and adds its verbs (the simulator's, ``sim.cli``, come with
the texrel-sim distribution), so this module imports nothing of theirs. A
:class:`~texrel.errors.TexrelError` (bad file, key, value or argument) is
printed on one line and exits with status 2; a usable result exits 0 and a check that fails exits 1.
"""

from __future__ import annotations

import argparse
import inspect
import sys
from importlib.metadata import entry_points
from pathlib import Path

from texrel.arguments import (
    choice_of,
    choices_of,
    fraction,
    id_ranges,
    non_negative_int,
    positive_int,
)
from texrel.defaults import (
    CALIBRATION,
    CLUTTER_SEGMENTATIONS,
    PART_SEGMENTATION,
    SEGMENTATION,
    SEGMENTATIONS,
    SIGNATURE,
    THREADS,
)
from texrel.errors import TexrelError
from texrel.workers import limit_threads

__all__ = ["add_verb", "main"]

VERB_PLUGINS = "texrel.verbs"  # entry point group of the verbs other packages add


def _settings(args):
    from texrel.features import PRESETS
    from texrel.front_end import Settings

    views = tuple(v.strip() for v in (args.views or "").split(",") if v.strip())
    spec = PRESETS[args.features]
    return Settings(args.sensor, views, not args.no_calibration, spec, args.calibration)


def _names(text):
    return None if not text else {p.strip() for p in text.split(",") if p.strip()}


def _train(args) -> int:
    """train the recogniser on a dataset
    (texlet-relation signatures of its single-object samples, Random Forest; paper §III)"""
    from texrel.dataset import BopDataset
    from texrel.training import extract_features, train

    settings = _settings(args)
    data = BopDataset(args.data, args.split)
    feats = extract_features(
        data,
        settings,
        _names(args.lighting),
        args.samples_per_object,
        args.seed,
        log=lambda line: print(line, file=sys.stderr),
        keep_clouds=True,
        jobs=args.jobs,
        objects=args.objects,
    )
    model = train(feats["X"], feats["y"], settings, args.seed, feats["clouds"], feats["poses"])
    model.save(args.out)
    print(
        f"trained on {len(feats['y']) - feats['missed']} samples of {len(model.classes)} objects "
        f"({feats['missed']} without an object left out, {feats['seconds'] * 1000:.0f} ms per "
        "sample): "
        f"{args.out}"
    )
    return 0


def _evaluate(args) -> int:
    """evaluate a model on a dataset
    (accuracy as the trace mean of the confusion matrix, the confusion
    matrix, per-object accuracy and top-k accuracy at 0.25)"""
    import json
    import time

    from texrel.bop import write_json
    from texrel.dataset import BopDataset
    from texrel.recognize import load_model
    from texrel.training import evaluate, extract_features

    model = load_model(args.model)
    data = BopDataset(args.data, args.split)
    feats = extract_features(
        data,
        model.settings,
        _names(args.lighting),
        None,
        0,
        log=lambda line: print(line, file=sys.stderr),
        jobs=args.jobs,
    )
    t0 = time.perf_counter()
    results = evaluate(model, feats["X"], feats["y"])
    results["seconds_per_sample_features"] = feats["seconds"]
    results["seconds_per_sample_prediction"] = (time.perf_counter() - t0) / len(feats["y"])
    write_json(args.out, results)
    print(
        json.dumps({k: results[k] for k in ("accuracy", "top_k_accuracy", "samples", "no_object")})
    )
    return 0


def _recognize(args) -> int:
    """recognise the object of one capture (its identity, confidence and candidates)"""
    from texrel.dataset import BopDataset
    from texrel.recognize import load_model

    model = load_model(args.model)
    sample = BopDataset(args.data, args.split).read(args.scene_id, args.image)
    result = model.recognise(sample.capture)
    if result.obj_id is None and not result.candidates:
        print(
            "no object"
            if result.confidence == 0
            else f"unknown (confidence {result.confidence:.2f})"
        )
        return 0
    cands = ", ".join(f"{o} ({c:.2f})" for o, c in result.candidates)
    print(f"object {result.obj_id} confidence {result.confidence:.2f}; candidates: {cands}")
    return 0


def _pose(args) -> int:
    """recognise and pose every object of a dataset's tables
    (align the nearest training sample or the mesh and score the poses
    against the ground truth, paper §V; writes OUT/results.csv in the --frame
    sensor's camera frame, OUT/metrics.json and OUT/overlays/)"""
    import json

    from texrel.dataset import BopDataset
    from texrel.harness.pose_eval import run
    from texrel.recognize import load_model

    model = load_model(args.model)
    data = BopDataset(args.data, args.split)
    metrics = run(
        data,
        model,
        args.model_source,
        args.out,
        log=lambda line: print(line, file=sys.stderr),
        frame=args.frame,
        segmentation=args.segmentation,
    )
    pose = metrics["pose"]
    summary = {
        "recognition_accuracy": metrics["recognition_accuracy"],
        "recall": pose.get("recall"),
        "ar": metrics["ar"],
        "median_re_sym": pose.get("median_re_sym"),
        "median_te_sym": pose.get("median_te_sym"),
        "median_seconds_per_object": metrics["seconds_per_object"].get("total", {}).get("median"),
    }
    print(json.dumps(summary))
    return 0


def _experiment(args) -> int:
    """§IV on a generated dataset: protocol, sweeps, learning curves, sensors
    (writes REPORT/results.json, the figures and REPORT/report.md)"""
    from texrel.dataset import BopDataset
    from texrel.harness.experiment import run
    from texrel.harness.report import write_report
    from texrel.harness.results import Plan

    data = BopDataset(args.data, args.split)
    plan = Plan.quick() if args.quick else Plan()
    validation = _read_validation(args.validation) if args.validation else None
    log = lambda line: print(line, file=sys.stderr)  # noqa: E731
    cache = args.cache or args.out / "cache"
    results = run(data, cache, plan, args.jobs, log, validation)
    report = write_report(results, data, args.out)
    figures = ", ".join(
        f"{key} {100 * results.row(key).mean:.1f} %"
        for key in ("paper", "combined", "shape", "colour")
    )
    print(f"{figures} ({results.seconds['total']:.0f} s): {report}")
    return 0


def _rows(args) -> int:
    """only some configurations of experiment paper, under the §IV-B protocol
    (no studies or curves: for re-running, say, the colour rows after a change
    to colour; writes REPORT/rows.json and REPORT/rows.md)"""
    import time

    from texrel.dataset import BopDataset
    from texrel.harness.experiment import run_rows
    from texrel.harness.report import write_rows
    from texrel.harness.results import Plan

    t0 = time.perf_counter()
    data = BopDataset(args.data, args.split)
    plan = Plan.quick() if args.quick else Plan()
    log = lambda line: print(line, file=sys.stderr)  # noqa: E731
    rows = run_rows(data, args.cache or args.out / "cache", plan, args.rows, args.jobs, log)
    report = write_rows(rows, data, plan, time.perf_counter() - t0, args.out)
    print(", ".join(f"{r.key} {100 * r.mean:.1f} %" for r in rows) + f": {report}")
    return 0


def _read_validation(path: Path):
    """A ``validation.json`` of ``texrel experiment validate``."""
    from texrel.bop import read_json
    from texrel.harness.results import Validation

    try:
        return Validation.from_json(read_json(path))
    except (KeyError, TypeError, ValueError) as exc:
        raise TexrelError(
            f"{path}: not a validation.json of texrel experiment validate ({exc})"
        ) from None


def _validate(args) -> int:
    """choose the defaults that depart from the paper on a validation dataset
    (another generation seed than the reported one): signature, forest depth
    and calibration under the §IV-B protocol (writes OUT/validation.json)"""
    from dataclasses import replace

    from texrel.bop import write_json
    from texrel.dataset import BopDataset
    from texrel.harness.experiment import DEFAULTS, validate
    from texrel.harness.results import Plan

    data = BopDataset(args.data, args.split)
    plan = Plan.quick() if args.quick else Plan()
    counts = {"train_per_object": args.train_per_object, "test_per_object": args.test_per_object}
    plan = replace(plan, **{k: v for k, v in counts.items() if v is not None})
    log = lambda line: print(line, file=sys.stderr)  # noqa: E731
    result = validate(data, args.cache or args.out / "cache", plan, args.jobs, log)
    write_json(args.out / "validation.json", result.to_json())
    c = result.chosen
    agree = "the defaults" if result.agrees(DEFAULTS) else f"not the defaults {DEFAULTS}"
    print(
        f"best: {c.signature}, depth {c.forest_depth}, calibration {c.calibration}: "
        f"{100 * c.mean:.1f} ± {100 * c.std:.1f} % ({agree}): {args.out / 'validation.json'}"
    )
    return 0


def _realism(args) -> int:
    """what each sensor effect costs: recognition (§IV-B) and pose (§V) on
    datasets that differ in one effect (DATA/all/{objects,tables} with every
    effect on, DATA/no_<effect>/... with one off; writes OUT/realism.json,
    OUT/realism.md and OUT/realism.png)"""
    from texrel.harness.realism import run
    from texrel.harness.results import Plan

    plan = Plan.quick() if args.quick else Plan()
    log = lambda line: print(line, file=sys.stderr)  # noqa: E731
    result = run(args.data, args.out, plan, args.jobs, log)
    line = ", ".join(
        f"{name} {100 * row['recognition']['paper']['mean']:.1f} %"
        for name, row in result["variants"].items()
    )
    print(f"paper configuration: {line}: {args.out / 'realism.md'}")
    return 0


def _open_set(args) -> int:
    """choose the open-set rule's values on dev tables and report them on test
    tables (the grid of texrel.defaults.OPEN_SET_GRID; writes OUT/open_set.json
    and OUT/open_set.md, and each set's robustness runs under OUT/dev, OUT/test)"""
    from texrel.harness.open_set import run
    from texrel.recognize import load_model

    model = load_model(args.model)
    log = lambda line: print(line, file=sys.stderr)  # noqa: E731
    result = run(args.dev, args.test, model, args.out, args.segmentation, log)
    test = result["test_chosen"]
    print(
        f"chosen {result['chosen']}: test distractors flagged "
        f"{100 * (test['distractors']['share'] or 0):.1f} %, right answers flagged "
        f"{100 * (test['right']['share'] or 0):.1f} %: {args.out / 'open_set.md'}"
    )
    return 0


def _robustness(args) -> int:
    """segmentation, recognition, rejection and pose under clutter: every
    table of DATA (a dataset of tables or a folder of them, one group each,
    e.g. per layout) with each --segmentation method, per group, visible
    fraction and condition (writes OUT/robustness.md, .json and .png)"""
    from texrel.harness.robustness import run
    from texrel.recognize import load_model

    model = load_model(args.model)
    log = lambda line: print(line, file=sys.stderr)  # noqa: E731
    result = run(args.data, model, args.out, args.segmentation, log)
    for group, by_method in result["groups"].items():
        line = ", ".join(
            f"{m} {f['segmentation']['correct']}/{f['segmentation']['instances']} segmented"
            for m, f in by_method.items()
        )
        print(f"{group}: {line}")
    print(f"report: {args.out / 'robustness.md'}")
    return 0


def _add_segmentation(parser, default: str) -> None:
    parser.add_argument(
        "--segmentation",
        choices=SEGMENTATIONS,
        default=default,
        help=f"euclidean (the paper's clustering), regions (its clusters split by colour) "
        f"or convex (split at concave creases); default {default}",
    )


def _segment(args) -> int:
    """segment every capture of PCD files or folders and BOP datasets, and
    score the clusters where the data has ground truth (parts whole, merged,
    split, precision, recall; per capture, per database category, pooled):
    OUT/<capture>/clusters_<view>.png and overlay_<view>.png, OUT/segment.json
    and OUT/segment.md"""
    from texrel.harness.segment_report import run

    report = run(args.data, args.out, args.segmentation)
    pooled = report["pooled"]
    if pooled is not None:
        print(
            f"{args.segmentation}: {pooled['correct']} of {pooled['instances']} parts whole, "
            f"{pooled['merged']} of {pooled['clusters']} clusters merged, "
            f"{pooled['split']} parts split over {pooled['captures']} captures"
        )
    print(f"report: {args.out / 'segment.md'}")
    return 0


def _sensor_stats(args) -> int:
    """depth statistics of RGBD views, real or simulated, by one procedure
    (valid shares, table noise and its autocorrelation, quantisation, edges;
    PCD files or folders, BOP datasets): OUT/sensor_stats.json, .md and .png,
    each source against the first (or --reference) within its bands"""
    from texrel.bop import write_json
    from texrel.harness.sensor_stats import compare, measure, plot, table_markdown

    names = [str(p) for p in args.data]
    if len(set(names)) != len(names):
        raise TexrelError(f"--data: a source is given twice: {names}")
    reference = str(args.reference or args.data[0])
    if reference not in names:
        raise TexrelError(f"--reference {reference!r}: not among --data {names}")
    stats = {
        name: measure(path, args.limit, args.ir_black)
        for name, path in zip(names, args.data, strict=True)
    }
    args.out.mkdir(parents=True, exist_ok=True)
    bands = {n: compare(stats[reference], stats[n]) for n in names if n != reference}
    write_json(
        args.out / "sensor_stats.json",
        {
            "reference": reference,
            "sources": {n: st.as_dict() for n, st in stats.items()},
            "bands": bands,
        },
    )
    (args.out / "sensor_stats.md").write_text(table_markdown(stats, reference))
    plot(stats, args.out / "sensor_stats.png")
    for name, rows in bands.items():
        judged = [r for r in rows if r["ok"] is not None]
        held = sum(r["ok"] for r in judged)
        print(f"{name}: {held} of {len(judged)} statistics within their bands of {reference}")
    print(f"report: {args.out / 'sensor_stats.md'}")
    return 0


def add_verb(verbs, name: str, run) -> argparse.ArgumentParser:
    """Add the sub-command ``name`` that calls ``run(args)``; the first line of
    ``run``'s docstring is its help, the whole docstring its description."""
    doc = inspect.cleandoc(run.__doc__ or "")
    parser = verbs.add_parser(name, help=doc.partition("\n")[0], description=" ".join(doc.split()))
    parser.set_defaults(run=run)
    return parser


def _add_dataset(parser, split: str, what: str = "dataset folder") -> None:
    parser.add_argument("--data", type=Path, required=True, help=what)
    parser.add_argument("--split", default=split, help=f"dataset split (default {split})")


class _Parser(argparse.ArgumentParser):
    """argparse's parser, with a bad argument reported on one line (no usage)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="texrel",
        description="Multi-view object instance recognition and pose estimation "
        "(the simulated work cell's verbs come with texrel-sim).",
    )
    parser.add_argument(
        "--threads",
        type=positive_int,
        default=THREADS,
        help=f"library threads of this process (default {THREADS}; worker processes run one each)",
    )
    verbs = parser.add_subparsers(dest="verb", metavar="VERB", required=True)
    tr = add_verb(verbs, "train", _train)
    _add_dataset(tr, "train")
    tr.add_argument("--out", type=Path, required=True, help="model file (.npz)")
    tr.add_argument("--sensor", choices=("kinect", "stereo"), default="kinect")
    tr.add_argument("--views", help="comma-separated sensor names or stereo pairs (default all)")
    tr.add_argument(
        "--features",
        type=choice_of("texrel.features", "PRESETS"),
        default=SIGNATURE,
        help="preset: texrel, paper, colour, shape",
    )
    tr.add_argument("--no-calibration", action="store_true", help="skip colour calibration")
    tr.add_argument("--calibration", choices=("linear", "paper"), default=CALIBRATION)
    tr.add_argument("--lighting", help="train on these presets only, e.g. standard,dark")
    tr.add_argument(
        "--samples-per-object", type=positive_int, help="images per object (default all)"
    )
    tr.add_argument(
        "--objects", type=id_ranges, metavar="IDS", help="train on these objects only, e.g. 1-20"
    )
    tr.add_argument("--seed", type=non_negative_int, default=0)
    tr.add_argument("--jobs", type=positive_int, default=1, help="feature extraction processes")

    ev = add_verb(verbs, "evaluate", _evaluate)
    _add_dataset(ev, "train")
    ev.add_argument("--model", type=Path, required=True)
    ev.add_argument("--lighting", help="evaluate on these presets only, e.g. bright")
    ev.add_argument("--out", type=Path, required=True, help="results JSON")
    ev.add_argument("--jobs", type=positive_int, default=1, help="feature extraction processes")

    rc = add_verb(verbs, "recognize", _recognize)
    _add_dataset(rc, "train")
    rc.add_argument("--scene", dest="scene_id", type=non_negative_int, required=True)
    rc.add_argument("--image", type=non_negative_int, required=True)
    rc.add_argument("--model", type=Path, required=True)

    po = add_verb(verbs, "pose", _pose)
    _add_dataset(po, "test", "dataset of tables")
    po.add_argument("--model", type=Path, required=True, help="model from texrel train")
    po.add_argument("--out", type=Path, required=True, help="output folder")
    po.add_argument("--model-source", choices=("training", "mesh"), default="training")
    po.add_argument("--frame", help="sensor of the results' camera frame (default: first RGBD)")
    _add_segmentation(po, SEGMENTATION)

    sg = add_verb(verbs, "segment", _segment)
    sg.add_argument(
        "--data", type=Path, nargs="+", required=True, help="PCD files or folders, BOP datasets"
    )
    sg.add_argument("--out", type=Path, required=True, help="report folder")
    _add_segmentation(sg, PART_SEGMENTATION)

    ss = add_verb(verbs, "sensor-stats", _sensor_stats)
    ss.add_argument(
        "--data", type=Path, nargs="+", required=True, help="PCD files or folders, BOP datasets"
    )
    ss.add_argument("--out", type=Path, required=True, help="report folder")
    ss.add_argument("--reference", type=Path, help="the source the others are held against")
    ss.add_argument("--limit", type=positive_int, help="captures read per source (default all)")
    ss.add_argument(
        "--ir-black",
        type=fraction,
        metavar="R",
        help="leave out of the object statistics the objects a BOP dataset declares "
        "below this near-infrared reflectance (models_info ir_reflectance); kept off the table",
    )

    ex = verbs.add_parser("experiment", help="run the paper's experiments")
    studies = ex.add_subparsers(dest="experiment", required=True)
    paper = add_verb(studies, "paper", _experiment)
    _add_dataset(paper, "train", "dataset from texrel generate")
    paper.add_argument("--out", type=Path, required=True, help="report folder")
    paper.add_argument("--validation", type=Path, help="validation.json of experiment validate")
    va = add_verb(studies, "validate", _validate)
    _add_dataset(va, "train", "validation dataset (another seed than the reported one)")
    va.add_argument("--out", type=Path, required=True, help="folder for validation.json")
    va.add_argument(
        "--train-per-object", type=positive_int, metavar="N", help="(default 20, quick 4)"
    )
    va.add_argument(
        "--test-per-object", type=positive_int, metavar="N", help="(default 10, quick 2)"
    )
    rows = add_verb(studies, "rows", _rows)
    _add_dataset(rows, "train", "dataset from texrel generate")
    rows.add_argument("--out", type=Path, required=True, help="report folder")
    rows.add_argument(
        "--rows",
        type=choices_of("texrel.harness.experiment", "CONFIGURATIONS"),
        required=True,
        help="comma-separated, e.g. paper,combined,colour",
    )
    for study in (paper, va, rows):
        study.add_argument("--cache", type=Path, help="feature cache (default OUT/cache)")
    re_ = add_verb(studies, "realism", _realism)
    re_.add_argument("--data", type=Path, required=True, help="folder of variant datasets")
    re_.add_argument("--out", type=Path, required=True, help="report folder")
    ro = add_verb(studies, "robustness", _robustness)
    ro.add_argument("--data", type=Path, required=True, help="tables, or a folder of table sets")
    ro.add_argument("--model", type=Path, required=True, help="model from texrel train")
    ro.add_argument("--out", type=Path, required=True, help="report folder")
    os_ = add_verb(studies, "open-set", _open_set)
    os_.add_argument("--dev", type=Path, required=True, help="tables the values are chosen on")
    os_.add_argument("--test", type=Path, required=True, help="tables of another seed, reported")
    os_.add_argument("--model", type=Path, required=True, help="model from texrel train")
    os_.add_argument("--out", type=Path, required=True, help="report folder")
    for clutter in (ro, os_):
        clutter.add_argument(
            "--segmentation",
            type=choices_of("texrel.defaults", "SEGMENTATIONS"),
            default=",".join(CLUTTER_SEGMENTATIONS),
            help=f"comma-separated methods of {','.join(SEGMENTATIONS)} "
            f"(default {','.join(CLUTTER_SEGMENTATIONS)})",
        )
    for study in (paper, va, rows, re_):
        study.add_argument("--quick", action="store_true", help="a small subset (tests, demo)")
        study.add_argument(
            "--jobs", type=positive_int, default=1, help="feature extraction processes"
        )

    for plugin in entry_points(group=VERB_PLUGINS):
        plugin.load()(verbs)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit status."""
    args = _parser().parse_args(argv)
    try:
        limit_threads(args.threads)
        return args.run(args)
    except TexrelError as exc:
        print(f"texrel {args.verb}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # unwritable or missing output paths
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"texrel {args.verb}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

"""The evaluation harness's verbs of the ``texrel`` command line.

``texrel segment``, ``texrel sensor-stats`` and ``texrel experiment`` with
its studies (paper, validate, rows, realism, robustness, open-set): each
parses its arguments and calls the harness. :func:`add_verbs` adds them to
the parser of :mod:`texrel.cli`, whose helpers they share.
"""

from __future__ import annotations

import sys
from pathlib import Path

from texrel.arguments import choices_of, fraction, positive_int
from texrel.cli import add_dataset, add_segmentation, add_verb
from texrel.defaults import CLUTTER_SEGMENTATIONS, PART_SEGMENTATION, SEGMENTATIONS
from texrel.errors import TexrelError

__all__ = ["add_verbs"]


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
    from texrel.harness.protocol import not_measured
    from texrel.harness.report import write_rows
    from texrel.harness.results import Plan

    t0 = time.perf_counter()
    data = BopDataset(args.data, args.split)
    plan = Plan.quick() if args.quick else Plan()
    log = lambda line: print(line, file=sys.stderr)  # noqa: E731
    rows = run_rows(data, args.cache or args.out / "cache", plan, args.rows, args.jobs, log)
    missing = not_measured(data, args.rows)
    report = write_rows(rows, data, plan, time.perf_counter() - t0, args.out, missing)
    said = [f"{r.key} {100 * r.mean:.1f} %" for r in rows]
    said += [f"{m.key} not measured ({m.why})" for m in missing]
    print(", ".join(said) + f": {report}")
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
    from texrel.harness.results import Plan
    from texrel.harness.validation import DEFAULTS, validate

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


def add_verbs(verbs) -> None:
    """Add ``segment``, ``sensor-stats`` and ``experiment`` to the sub-parsers ``verbs``."""
    sg = add_verb(verbs, "segment", _segment)
    sg.add_argument(
        "--data", type=Path, nargs="+", required=True, help="PCD files or folders, BOP datasets"
    )
    sg.add_argument("--out", type=Path, required=True, help="report folder")
    add_segmentation(sg, PART_SEGMENTATION)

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
    add_dataset(paper, "train", "dataset from texrel generate")
    paper.add_argument("--out", type=Path, required=True, help="report folder")
    paper.add_argument("--validation", type=Path, help="validation.json of experiment validate")
    va = add_verb(studies, "validate", _validate)
    add_dataset(va, "train", "validation dataset (another seed than the reported one)")
    va.add_argument("--out", type=Path, required=True, help="folder for validation.json")
    va.add_argument(
        "--train-per-object", type=positive_int, metavar="N", help="(default 20, quick 4)"
    )
    va.add_argument(
        "--test-per-object", type=positive_int, metavar="N", help="(default 10, quick 2)"
    )
    rows = add_verb(studies, "rows", _rows)
    add_dataset(rows, "train", "dataset from texrel generate")
    rows.add_argument("--out", type=Path, required=True, help="report folder")
    rows.add_argument(
        "--rows",
        type=choices_of("texrel.harness.protocol", "CONFIGURATIONS"),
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

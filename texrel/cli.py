"""The ``texrel`` command line: it parses arguments and calls the library.

texrel's own verbs work on any BOP dataset: train, evaluate, recognize and
pose are here, the evaluation harness's (segment, sensor-stats, experiment)
in :mod:`texrel.harness.cli`, which this module's parser calls. Other
packages add verbs through the ``texrel.verbs`` entry point group: each
entry is a function that takes the parser's sub-parsers and adds its verbs
(the simulator's, ``sim.cli``, come with the texrel-sim distribution), so
this module imports nothing of theirs. A
:class:`~texrel.errors.TexrelError` (bad file, key, value or argument) is
printed on one line and exits with status 2; a usable result exits 0 and a check that fails exits 1.
"""

from __future__ import annotations

import argparse
import inspect
import sys
from importlib.metadata import entry_points
from pathlib import Path

from texrel.arguments import add_renamed, choice_of, id_ranges, non_negative_int, positive_int
from texrel.defaults import CALIBRATION, SEGMENTATION, SEGMENTATIONS, SIGNATURE, THREADS
from texrel.errors import TexrelError
from texrel.workers import limit_threads

__all__ = ["add_dataset", "add_segmentation", "add_verb", "main"]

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
        objects=args.object_ids,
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


def add_segmentation(parser, default: str) -> None:
    """Add ``--segmentation``, one method of ``SEGMENTATIONS`` (``default``)."""
    parser.add_argument(
        "--segmentation",
        choices=SEGMENTATIONS,
        default=default,
        help=f"euclidean (the paper's clustering), regions (its clusters split by colour) "
        f"or convex (split at concave creases); default {default}",
    )


def add_verb(verbs, name: str, run) -> argparse.ArgumentParser:
    """Add the sub-command ``name`` that calls ``run(args)``; the first line of
    ``run``'s docstring is its help, the whole docstring its description."""
    doc = inspect.cleandoc(run.__doc__ or "")
    parser = verbs.add_parser(name, help=doc.partition("\n")[0], description=" ".join(doc.split()))
    parser.set_defaults(run=run)
    return parser


def add_dataset(parser, split: str, what: str = "dataset folder") -> None:
    """Add ``--data`` (a folder, help ``what``) and ``--split`` (default ``split``)."""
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
    add_dataset(tr, "train")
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
    add_renamed(
        tr,
        "--object-ids",
        "--objects",
        type=id_ranges,
        metavar="IDS",
        help="train on these objects only, e.g. 1-20",
    )
    tr.add_argument("--seed", type=non_negative_int, default=0)
    tr.add_argument("--jobs", type=positive_int, default=1, help="feature extraction processes")

    ev = add_verb(verbs, "evaluate", _evaluate)
    add_dataset(ev, "train")
    ev.add_argument("--model", type=Path, required=True)
    ev.add_argument("--lighting", help="evaluate on these presets only, e.g. bright")
    ev.add_argument("--out", type=Path, required=True, help="results JSON")
    ev.add_argument("--jobs", type=positive_int, default=1, help="feature extraction processes")

    rc = add_verb(verbs, "recognize", _recognize)
    add_dataset(rc, "train")
    add_renamed(rc, "--scene-id", "--scene", type=non_negative_int, required=True)
    rc.add_argument("--image", type=non_negative_int, required=True)
    rc.add_argument("--model", type=Path, required=True)

    po = add_verb(verbs, "pose", _pose)
    add_dataset(po, "test", "dataset of tables")
    po.add_argument("--model", type=Path, required=True, help="model from texrel train")
    po.add_argument("--out", type=Path, required=True, help="output folder")
    po.add_argument("--model-source", choices=("training", "mesh"), default="training")
    po.add_argument("--frame", help="sensor of the results' camera frame (default: first RGBD)")
    add_segmentation(po, SEGMENTATION)

    from texrel.harness.cli import add_verbs  # segment, sensor-stats, experiment

    add_verbs(verbs)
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

"""The ``texrel`` command line: the one place that composes ``texrel`` and ``sim``.

Verbs import ``sim`` lazily, inside the function that needs it. A
:class:`~texrel.errors.TexrelError` (bad file, key, value or argument) is
printed on one line and exits with status 2; a usable result exits 0 and a
check that fails exits 1.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from texrel.defaults import CALIBRATION
from texrel.errors import TexrelError

__all__ = ["main"]

DEFAULT_SCENE = "scenes/workcell.toml"
DEFAULT_OBJECTS = "scenes/objects100.toml"


def _check_cell(args) -> int:
    from sim.cell import check_cell
    from sim.config import load_cell

    report = check_cell(load_cell(args.scene))
    spec, ws = report.spec, report.workspace
    print(f"cell {spec.name!r} from {spec.file}: {len(spec.heads)} sensor heads")
    print(
        f"{'sensor':<16}{'kind':<14}{'position (m)':<26}{'dist (m)':>9}{'down (deg)':>11}"
        f"{'checker':>9}"
    )
    for s in report.sensors:
        pos = "(" + ", ".join(f"{v:+.3f}" for v in s.position) + ")"
        seen = "-" if s.sees_checker is None else ("full" if s.sees_checker else "NO")
        print(f"{s.name:<16}{s.kind:<14}{pos:<26}{s.distance:>9.3f}{s.down_angle:>11.1f}{seen:>9}")
    cx, cy = ws.centroid
    print(
        f"workspace: {ws.area:.3f} m² (seen by all {len(spec.heads)} RGBD cameras, within "
        f"{spec.reach_radius:.2f} m reach), centroid ({cx:+.3f}, {cy:+.3f}) m"
    )
    print(f"largest disc centred at the origin inside it: radius {report.disc_radius:.3f} m")
    if report.checker_off_workspace is not None:
        state = "off" if report.checker_off_workspace else "ON"
        print(f"colour checker: {state} the workspace")
    if report.usable:
        print("cell usable: yes")
        return 0
    print("cell usable: no")
    for problem in report.problems:
        print(f"  - {problem}")
    return 1


def _objects_list(args) -> int:
    import json

    from sim.objects import load_objects, object_info

    rows = [object_info(obj) for obj in load_objects(args.objects).objects]
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0
    print(
        f"{'id':>4}  {'name':<28}{'family / mesh':<42}{'size (mm)':<22}{'diam':>7}  "
        f"{'colour':<9}{'tex':<5}symmetry"
    )
    for r in rows:
        size = " x ".join(f"{v:.0f}" for v in r["size_mm"])
        print(
            f"{r['id']:>4}  {r['name']:<28}{r['source']:<42}{size:<22}{r['diameter_mm']:>7.1f}  "
            f"{r['colour']:<9}{'yes' if r['textured'] else 'no':<5}{r['symmetry']}"
        )
    print(f"{len(rows)} objects")
    return 0


def _objects_export(args) -> int:
    from sim.objects import export_models, load_objects

    objects = load_objects(args.objects)
    export_models(objects, args.out / "models")
    print(f"wrote {len(objects.objects)} models and models_info.json to {args.out / 'models'}")
    return 0


def _render(args) -> int:
    import numpy as np

    from sim.cell import sense, workspace
    from sim.config import load_cell
    from sim.objects import load_objects
    from sim.output import write_scene
    from sim.placement import Placer, place_table
    from sim.render import RenderScene, SceneObject, create_renderer

    cell = load_cell(args.scene)
    objects = load_objects(args.objects)
    specs = [objects.get(i) for i in args.object]
    if args.lighting not in cell.lighting:
        raise TexrelError(f"unknown lighting {args.lighting!r}; the cell has {list(cell.lighting)}")
    renderer = create_renderer(args.backend)
    args.out.mkdir(parents=True, exist_ok=True)  # fail early on an unwritable folder
    with Placer() as placer:
        poses, _ = place_table(placer, specs, workspace(cell), np.random.default_rng(args.seed))
    placed = tuple(SceneObject(s, p) for s, p in zip(specs, poses, strict=True))
    scene = RenderScene(cell, cell.lighting[args.lighting], placed)
    cameras = cell.cameras()
    renders = {cam.name: renderer.render(scene, cam) for cam in cameras}
    visibility = renderer if args.backend == "raycast" else create_renderer("raycast")
    visibility.prepare(scene)
    capture, _ = sense(scene, renders, visibility, args.seed)
    folder = write_scene(args.out, objects, scene, renders, capture)
    print(
        f"rendered and sensed {len(cameras)} cameras of {len(specs)} objects with "
        f"{args.backend} under {args.lighting!r}: {folder} and {args.out / 'preview.png'}"
    )
    return 0


def _ids(text: str) -> tuple[int, ...]:
    """``1-20,25`` -> (1, ..., 20, 25)."""
    out = []
    for part in text.split(","):
        lo, _, hi = part.strip().partition("-")
        try:
            a, b = int(lo), int(hi or lo)
        except ValueError:
            raise argparse.ArgumentTypeError(f"bad id range {part!r} (use e.g. 1-20,25)") from None
        if a < 1 or b < a:
            raise argparse.ArgumentTypeError(f"bad id range {part!r}")
        out += range(a, b + 1)
    return tuple(out)


def _range(text: str) -> tuple[int, int]:
    """``3-6`` -> (3, 6)."""
    ids = _ids(text)
    return ids[0], ids[-1]


def _generate(args) -> int:
    from sim.config import load_cell
    from sim.generate import GenerateConfig, generate

    cell = load_cell(args.scene)
    lighting = tuple(p.strip() for p in args.lighting.split(",") if p.strip())
    unknown = [p for p in lighting if p not in cell.lighting]
    if not lighting or unknown:
        raise TexrelError(
            f"unknown lighting {unknown or args.lighting!r}; the cell has {list(cell.lighting)}"
        )
    if args.workers < 1:
        raise TexrelError(f"--workers must be >= 1, got {args.workers}")
    tables = args.verb == "generate-tables"
    config = GenerateConfig(
        scene=str(args.scene),
        objects=str(args.objects),
        kind="tables" if tables else "objects",
        seed=args.seed,
        lighting=lighting,
        backend=args.backend,
        samples=0 if tables else args.samples,
        subset=args.objects_subset or (),
        tables=args.tables if tables else 0,
        per_table=args.per_table if tables else (3, 6),
    )
    counts = generate(
        config,
        args.out,
        args.workers,
        args.executor,
        args.ray_address,
        args.overwrite,
        log=lambda line: print(line, file=sys.stderr),
    )
    print(
        f"{counts['samples']} samples in {counts['scenes']} scenes in {args.out} "
        f"({counts['made']} made now)"
    )
    return 0


def _add_inputs(parser: argparse.ArgumentParser, scene: bool = True) -> None:
    if scene:
        parser.add_argument(
            "--scene", default=DEFAULT_SCENE, help=f"cell TOML (default {DEFAULT_SCENE})"
        )
    parser.add_argument(
        "--objects", default=DEFAULT_OBJECTS, help=f"object-set TOML (default {DEFAULT_OBJECTS})"
    )


def _settings(args):
    from texrel.features import PRESETS
    from texrel.recognize import Settings

    if args.features not in PRESETS:
        raise TexrelError(f"unknown --features {args.features!r}; choose from {list(PRESETS)}")
    views = tuple(v.strip() for v in (args.views or "").split(",") if v.strip())
    spec = PRESETS[args.features]
    return Settings(args.sensor, views, not args.no_calibration, spec, args.calibration)


def _names(text):
    return None if not text else {p.strip() for p in text.split(",") if p.strip()}


def _train(args) -> int:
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
    )
    model = train(feats["X"], feats["y"], settings, args.seed, feats["clouds"], feats["poses"])
    model.save(args.out)
    print(
        f"trained on {len(feats['y'])} samples of {len(model.classes)} objects "
        f"({feats['missed']} without an object, {feats['seconds'] * 1000:.0f} ms per sample): "
        f"{args.out}"
    )
    return 0


def _evaluate(args) -> int:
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
    results["missed"] = feats["missed"]
    write_json(args.out, results)
    print(json.dumps({k: results[k] for k in ("accuracy", "top_k_accuracy", "samples", "missed")}))
    return 0


def _recognize(args) -> int:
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
    import json

    from texrel.dataset import BopDataset
    from texrel.pose_eval import run
    from texrel.recognize import load_model

    model = load_model(args.model)
    data = BopDataset(args.data, args.split)
    metrics = run(
        data, model, args.model_source, args.out, log=lambda line: print(line, file=sys.stderr)
    )
    pose = metrics["pose"]
    summary = {
        "recognition_accuracy": metrics["recognition_accuracy"],
        "recall": pose.get("recall"),
        "median_re_sym": pose.get("median_re_sym"),
        "median_te_sym": pose.get("median_te_sym"),
        "median_seconds_per_object": metrics["seconds_per_object"].get("total", {}).get("median"),
    }
    print(json.dumps(summary))
    return 0


def _experiment(args) -> int:
    from texrel.dataset import BopDataset
    from texrel.experiment import Plan, run
    from texrel.report import write_report

    data = BopDataset(args.data, args.split)
    plan = Plan.quick() if args.quick else Plan()
    log = lambda line: print(line, file=sys.stderr)  # noqa: E731
    cache = args.cache or args.out / "cache"
    results = run(data, cache, plan, args.jobs, log)
    report = write_report(results, data, args.out)
    cs = results["combined_vs_single"]
    print(
        f"combined {100 * cs['combined']:.1f} %, shape {100 * cs['shape']:.1f} %, "
        f"colour {100 * cs['colour']:.1f} % ({results['seconds']['total']:.0f} s): {report}"
    )
    return 0


def _demo(args) -> int:
    """The main job on the default cell: generate, train, evaluate, pose, experiments."""
    import time

    from tqdm import tqdm

    from sim.generate import GenerateConfig, generate
    from texrel.bop import _atomic_write
    from texrel.dataset import BopDataset
    from texrel.experiment import Plan, run
    from texrel.pose_eval import run as pose_run
    from texrel.recognize import Settings
    from texrel.report import write_report
    from texrel.training import evaluate, extract_features, train

    out, t0 = args.out, time.perf_counter()
    presets = ("standard", "dark", "bright")
    subset = tuple(range(1, args.objects + 1))
    quiet = lambda line: None  # noqa: E731
    stages = tqdm(total=6, desc="demo", unit="stage", file=sys.stderr)

    def stage(name, fn):
        stages.set_postfix_str(name)
        value = fn()
        stages.update()
        return value

    scene, objects = str(args.scene), str(args.objects_file)
    common = {"lighting": presets, "subset": subset, "seed": 0}
    single = GenerateConfig(scene, objects, "objects", samples=args.samples, **common)
    tables = GenerateConfig(scene, objects, "tables", tables=args.tables, **common)
    stage("generate", lambda: generate(single, out / "data", args.workers, log=quiet))
    stage("tables", lambda: generate(tables, out / "tables", args.workers, log=quiet))
    data = BopDataset(out / "data", "train")
    settings, held = Settings(), "bright"
    trained_on = sorted(set(presets) - {held})

    def fit():
        feats = extract_features(data, settings, trained_on, keep_clouds=True, jobs=args.workers)
        X, y = feats["X"], feats["y"]
        return train(X, y, settings, 0, feats["clouds"], feats["poses"])

    model = stage("train", fit)
    model.save(out / "model.npz")

    def test():
        feats = extract_features(data, settings, {held}, jobs=args.workers)
        return evaluate(model, feats["X"], feats["y"])

    scores = stage("evaluate", test)
    table_data = BopDataset(out / "tables", "test")
    pose = stage("pose", lambda: pose_run(table_data, model, "training", out / "pose"))
    results = stage("experiment", lambda: run(data, out / "cache", Plan.quick(), args.workers))
    stages.close()
    report = write_report(results, data, out)
    p = pose["pose"]
    lines = [
        "",
        "## The demo's own runs",
        "",
        f"Recognition, trained on {trained_on} and tested on {held}: "
        f"{100 * scores['accuracy']:.1f} % ({scores['samples']} samples, top-k "
        f"{100 * scores['top_k_accuracy']:.1f} %).",
        "",
        f"Pose on {pose['images']} tables ({pose['clusters']} clusters): recognition "
        f"{100 * (pose['recognition_accuracy'] or 0):.1f} %, ADD(-S) recall at 0.1 d "
        f"{100 * p.get('recall', 0):.1f} %, "
        f"median rotation error {p.get('median_re_sym', 0):.2f}°, "
        f"median translation error {p.get('median_te_sym', 0):.2f} mm "
        "(symmetry-aware; all figures in `pose/metrics.json`).",
        "",
    ]
    for png in sorted((out / "pose" / "overlays").glob("*.png")):
        lines += [f"![{png.stem}](pose/overlays/{png.name})", ""]
    _atomic_write(report, (report.read_text() + "\n".join(lines)).encode())
    total = time.perf_counter() - t0
    print(report)
    print(f"recognition accuracy {100 * scores['accuracy']:.1f} % (held-out {held} light)")
    print(f"pose recall {100 * p.get('recall', 0):.1f} % at 0.1 d ({pose['clusters']} clusters)")
    print(f"time {total:.0f} s")
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="texrel",
        description="Multi-view object instance recognition and pose estimation, "
        "with a simulated robot work cell.",
    )
    verbs = parser.add_subparsers(dest="verb", metavar="VERB", required=True)
    check = verbs.add_parser(
        "check-cell",
        help="check a cell's geometry: sensors, workspace, colour checker",
        description="Print each sensor's distance and viewing angle, the workspace all RGBD "
        "cameras see within the robot's reach, and whether the colour checker is fully "
        "visible. Exit 0 when the cell is usable, 1 when it is not, 2 on a bad file.",
    )
    check.add_argument(
        "--scene", default=DEFAULT_SCENE, help=f"cell TOML (default {DEFAULT_SCENE})"
    )
    check.set_defaults(run=_check_cell)

    objects = verbs.add_parser("objects", help="inspect an object set")
    object_verbs = objects.add_subparsers(dest="object_verb", metavar="ACTION", required=True)
    listing = object_verbs.add_parser(
        "list",
        help="one row per object",
        description="One row per object: id, name, family or mesh, size and diameter (mm), "
        "colour, whether it is textured, symmetry. Exit 2 on a bad file.",
    )
    _add_inputs(listing, scene=False)
    listing.add_argument("--json", action="store_true", help="print a JSON list instead")
    listing.set_defaults(run=_objects_list)
    export = object_verbs.add_parser(
        "export",
        help="write the set as BOP models",
        description="Write OUT/models/obj_<id:06d>.ply (mm, vertex normals and colours) and "
        "OUT/models/models_info.json (diameter, bounding box, symmetries).",
    )
    _add_inputs(export, scene=False)
    export.add_argument("--out", type=Path, required=True, help="dataset folder")
    export.set_defaults(run=_objects_export)

    render = verbs.add_parser(
        "render",
        help="place objects and render every camera of the cell",
        description="Drop the objects on the table (physics), render every camera, apply the "
        "sensor models and write what the sensors deliver (colour; Kinect depth) next to "
        "the clean depth (depth_gt_<sensor>) and visible masks in BOP's multi-sensor "
        "layout (OUT/test/000000/), the objects' models (OUT/models/) and a contact sheet "
        "(OUT/preview.png). A previous render in OUT is replaced.",
    )
    _add_inputs(render)
    render.add_argument(
        "--object",
        type=int,
        action="append",
        required=True,
        metavar="ID",
        help="object id to place (repeat for several)",
    )
    render.add_argument("--lighting", default="standard", help="lighting preset (default standard)")
    render.add_argument("--backend", default="raycast", help="raycast | pybullet | mitsuba")
    render.add_argument("--seed", type=int, default=0, help="placement and noise seed (default 0)")
    render.add_argument("--out", type=Path, required=True, help="output folder")
    render.set_defaults(run=_render)

    for verb in ("generate", "generate-tables"):
        tables = verb == "generate-tables"
        gen = verbs.add_parser(
            verb,
            help="make a multi-object pose dataset (BOP)"
            if tables
            else "make a single-object recognition dataset (BOP)",
            description=(
                "Separated multi-object tables, one BOP scene each (paper §V)."
                if tables
                else "One BOP scene per object with SAMPLES resting poses spread evenly over the "
                "lighting presets (paper §IV-A)."
            )
            + " Every sensor is written; re-running the same command finishes an "
            "interrupted run; the files do not depend on --workers.",
        )
        _add_inputs(gen)
        if tables:
            gen.add_argument("--tables", type=int, required=True, help="number of tables")
            gen.add_argument(
                "--per-table",
                type=_range,
                default=(3, 6),
                metavar="LO-HI",
                help="objects per table (default 3-6)",
            )
        else:
            gen.add_argument(
                "--samples",
                type=int,
                default=30,
                help="samples per object over all presets (default 30)",
            )
        gen.add_argument(
            "--lighting",
            default="standard,dark,bright",
            help="comma-separated presets (default standard,dark,bright)",
        )
        gen.add_argument("--seed", type=int, default=0, help="dataset seed (default 0)")
        gen.add_argument("--out", type=Path, required=True, help="dataset folder")
        gen.add_argument(
            "--objects-subset",
            type=_ids,
            metavar="IDS",
            help="object ids to use, e.g. 1-20,25 (default all)",
        )
        gen.add_argument("--backend", default="raycast", help="raycast | pybullet | mitsuba")
        gen.add_argument("--workers", type=int, default=1, help="parallel workers (default 1)")
        gen.add_argument(
            "--executor",
            choices=("local", "ray"),
            default="local",
            help="local process pool (default) or Ray tasks",
        )
        gen.add_argument("--ray-address", help="address of a running Ray cluster")
        gen.add_argument(
            "--overwrite", action="store_true", help="replace a dataset made with other arguments"
        )
        gen.set_defaults(run=_generate)

    tr = verbs.add_parser(
        "train",
        help="train the recogniser on a dataset",
        description="Extract texlet-relation signatures from a dataset's "
        "single-object samples and train the Random Forest (paper §III).",
    )
    tr.add_argument("--data", type=Path, required=True, help="dataset folder")
    tr.add_argument("--out", type=Path, required=True, help="model file (.npz)")
    tr.add_argument("--sensor", choices=("kinect", "stereo"), default="kinect")
    tr.add_argument("--views", help="comma-separated views (default all), e.g. kinect1,kinect2")
    tr.add_argument(
        "--features", default="texrel", help="feature preset: texrel, paper, colour, shape"
    )
    tr.add_argument("--no-calibration", action="store_true", help="skip colour calibration")
    tr.add_argument(
        "--calibration",
        choices=("linear", "paper"),
        default=CALIBRATION,
        help=f"colour calibration method (default {CALIBRATION})",
    )
    tr.add_argument("--lighting", help="train on these presets only, e.g. standard,dark")
    tr.add_argument("--samples-per-object", type=int, help="images per object (default all)")
    tr.add_argument("--seed", type=int, default=0)
    tr.add_argument("--split", default="train", help="dataset split (default train)")
    tr.add_argument("--jobs", type=int, default=1, help="feature extraction processes")
    tr.set_defaults(run=_train)

    ev = verbs.add_parser(
        "evaluate",
        help="evaluate a model on a dataset",
        description="Accuracy (trace mean of the confusion matrix), the "
        "confusion matrix, per-object accuracy and top-k accuracy at 0.25.",
    )
    ev.add_argument("--data", type=Path, required=True)
    ev.add_argument("--model", type=Path, required=True)
    ev.add_argument("--lighting", help="evaluate on these presets only, e.g. bright")
    ev.add_argument("--out", type=Path, required=True, help="results JSON")
    ev.add_argument("--split", default="train", help="dataset split (default train)")
    ev.add_argument("--jobs", type=int, default=1, help="feature extraction processes")
    ev.set_defaults(run=_evaluate)

    rc = verbs.add_parser("recognize", help="recognise the object of one capture")
    rc.add_argument("--data", type=Path, required=True)
    rc.add_argument("--scene", dest="scene_id", type=int, required=True)
    rc.add_argument("--image", type=int, required=True)
    rc.add_argument("--model", type=Path, required=True)
    rc.add_argument("--split", default="train", help="dataset split (default train)")
    rc.set_defaults(run=_recognize)

    po = verbs.add_parser(
        "pose",
        help="recognise and pose every object of a dataset's tables",
        description="Recognise each cluster of each table, align the nearest training "
        "sample (or the mesh) and score the poses against the ground truth (paper §V). "
        "Writes OUT/results.csv (BOP results, kinect1 frame), OUT/metrics.json and "
        "OUT/overlays/.",
    )
    po.add_argument("--data", type=Path, required=True, help="dataset of tables")
    po.add_argument("--model", type=Path, required=True, help="model from texrel train")
    po.add_argument("--out", type=Path, required=True, help="output folder")
    po.add_argument("--model-source", choices=("training", "mesh"), default="training")
    po.add_argument("--split", default="test", help="dataset split (default test)")
    po.set_defaults(run=_pose)

    ex = verbs.add_parser("experiment", help="run the paper's experiments")
    ex_verbs = ex.add_subparsers(dest="experiment", required=True)
    paper = ex_verbs.add_parser(
        "paper",
        help="§IV on a generated dataset: protocol, sweeps, learning curves, sensors",
        description="Run every experiment of the paper's §IV on a dataset from texrel "
        "generate; write REPORT/results.json, the figures and REPORT/report.md.",
    )
    paper.add_argument("--data", type=Path, required=True, help="dataset from texrel generate")
    paper.add_argument("--out", type=Path, required=True, help="report folder")
    paper.add_argument("--quick", action="store_true", help="a small subset (tests, demo)")
    paper.add_argument("--jobs", type=int, default=1, help="feature extraction processes")
    paper.add_argument("--cache", type=Path, help="feature cache (default REPORT/cache)")
    paper.add_argument("--split", default="train", help="dataset split (default train)")
    paper.set_defaults(run=_experiment)

    demo = verbs.add_parser(
        "demo",
        help="the main job: generate, train, evaluate, pose, experiments, report",
        description="Generate a small set on the default cell (objects x samples over the "
        "three presets, plus multi-object tables), train, evaluate on held-out light, "
        "pose the tables, run experiment paper --quick and write OUT/report.md.",
    )
    demo.add_argument("--scene", type=Path, default=Path("scenes/workcell.toml"))
    demo.add_argument("--objects-file", type=Path, default=Path("scenes/objects100.toml"))
    demo.add_argument("--objects", type=int, default=20, help="objects 1..N (default 20)")
    demo.add_argument("--samples", type=int, default=9, help="samples per object (default 9)")
    demo.add_argument("--tables", type=int, default=5, help="multi-object tables (default 5)")
    demo.add_argument("--workers", type=int, default=2)
    demo.add_argument("--out", type=Path, default=Path("out/demo"))
    demo.set_defaults(run=_demo)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit status."""
    args = _parser().parse_args(argv)
    try:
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

"""The simulator's verbs of the ``texrel`` command line.

texrel's CLI finds them through the ``texrel.verbs`` entry point and calls
:func:`register`, so the user types ``texrel VERB`` while ``texrel`` itself
never imports ``sim``. Each verb parses its arguments and calls the library
(imported when the verb runs, so ``texrel --help`` stays quick); errors are
:class:`~texrel.errors.TexrelError`, which the CLI prints on one line with
exit status 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sim.defaults import RECYCLE_AFTER
from texrel.arguments import (
    add_renamed,
    choice_of,
    count_range,
    id_ranges,
    non_negative_int,
    positive_int,
)
from texrel.cli import add_verb

__all__ = ["DEFAULT_OBJECTS", "DEFAULT_SCENE", "register"]

DEFAULT_SCENE = "scenes/workcell.toml"
DEFAULT_OBJECTS = "scenes/objects100.toml"


def _add_cell(parser: argparse.ArgumentParser, **kwargs) -> None:
    kwargs.setdefault("default", DEFAULT_SCENE)
    add_renamed(parser, "--cell", "--scene", help=f"cell TOML (default {DEFAULT_SCENE})", **kwargs)


def _add_inputs(parser: argparse.ArgumentParser, cell: bool = True) -> None:
    if cell:
        _add_cell(parser)
    add_renamed(
        parser,
        "--object-set",
        "--objects",
        default=DEFAULT_OBJECTS,
        help=f"object-set TOML (default {DEFAULT_OBJECTS})",
    )


def _check_cell(args) -> int:
    """check a cell's geometry: sensors, workspace, colour checker
    (each sensor's distance and viewing angle, the workspace all RGBD cameras
    see within the robot's reach, whether the colour checker is fully visible,
    how far each camera's calibration puts the workspace from the first
    Kinect's, median and 95th percentile, in mm, and the calibration procedure's
    residuals; exit 0 when the cell is usable, 1 when it is not, 2 on a bad
    file)"""
    from sim.cell import check_cell
    from sim.config import load_cell

    report = check_cell(load_cell(args.cell))
    spec, ws = report.spec, report.workspace
    print(f"cell {spec.name!r} from {spec.file}: {len(spec.heads)} sensor heads")
    print(
        f"{'sensor':<16}{'kind':<14}{'position (m)':<26}{'dist (m)':>9}{'down (deg)':>11}"
        f"{'checker':>9}{'apart (mm)':>12}"
    )
    for s in report.sensors:
        pos = "(" + ", ".join(f"{v:+.3f}" for v in s.position) + ")"
        seen = "-" if s.sees_checker is None else ("full" if s.sees_checker else "NO")
        mid, top = (1000 * v for v in report.misregistration.get(s.name, (float("nan"),) * 2))
        print(
            f"{s.name:<16}{s.kind:<14}{pos:<26}{s.distance:>9.3f}{s.down_angle:>11.1f}{seen:>9}"
            f"{f'{mid:.1f}/{top:.1f}':>12}"
        )
    cx, cy = ws.centroid
    print(
        f"workspace: {ws.area:.3f} m² (seen by all {len(spec.heads)} RGBD cameras, within "
        f"{spec.reach_radius:.2f} m reach), centroid ({cx:+.3f}, {cy:+.3f}) m"
    )
    print(f"largest disc centred at the origin inside it: radius {report.disc_radius:.3f} m")
    if report.checker_off_workspace is not None:
        state = "off" if report.checker_off_workspace else "ON"
        print(f"colour checker: {state} the workspace")
    _print_calibration(spec, report.calibration)
    if report.usable:
        print("cell usable: yes")
        return 0
    print("cell usable: no")
    for problem in report.problems:
        print(f"  - {problem}")
    return 1


def _print_calibration(spec, procedure) -> None:
    if not spec.effects.calibration_error:
        print("calibration: exact (calibration_error is off)")
        return
    if procedure is None:
        print("calibration: the drawing (method 'spread': the units keep their drawn error)")
        return
    board = spec.calibration.board
    print(
        f"calibration: procedure, {len(board.poses)} board poses "
        f"({len(board.on_table())} on the table register the units)"
    )
    for name, fit in procedure.cameras.items():
        print(f"  {name:<16}{fit['views']:>3} views, reprojection RMS {fit['rms_px']:.2f} px")
    for name, fit in procedure.stereo.items():
        print(
            f"  {name:<16}{fit['views']:>3} views, stereo RMS {fit['rms_px']:.2f} px, "
            f"rectified baseline {1000 * fit['baseline_m']:.1f} mm"
        )
    for name, fit in procedure.depth.items():
        print(
            f"  {name:<16}depth z = {fit['gain']:.4f} z_board {fit['bias_mm']:+.1f} mm "
            f"after a disparity pattern of RMS {fit['field_rms_px']:.3f} px, "
            f"fit RMS {fit['rms_mm']:.1f} mm over {fit['pixels']} px"
        )


def _objects_list(args) -> int:
    """one row per object
    (id, name, family or mesh, size and diameter in mm, colour, textured, symmetry)"""
    import json

    from sim.objects import load_objects, object_info

    rows = [object_info(obj) for obj in load_objects(args.object_set).objects]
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
    """write the set as BOP models
    (OUT/models/obj_<id:06d>.ply in mm with vertex normals and colours, and
    OUT/models/models_info.json with diameters, boxes and symmetries)"""
    from sim.objects import export_models, load_objects

    objects = load_objects(args.object_set)
    export_models(objects, args.out)
    print(f"wrote {len(objects.objects)} models and models_info.json to {args.out / 'models'}")
    return 0


_backend = choice_of("sim.render", "BACKENDS")


def _shard(text: str) -> tuple[int, int]:
    """``2/8`` -> (2, 8): shard 2 of 8, counted from 0."""
    index, slash, count = text.partition("/")
    try:
        shard = int(index), int(count)
    except ValueError:
        raise argparse.ArgumentTypeError(f"bad shard {text!r} (use I/N, e.g. 0/4)") from None
    if not slash or shard[1] < 1 or not 0 <= shard[0] < shard[1]:
        raise argparse.ArgumentTypeError(f"bad shard {text!r}: need 0 <= I < N")
    return shard


def _render(args) -> int:
    """place objects and render every camera of the cell
    (physics placement, rendering and the sensor models; writes what the
    sensors deliver next to the clean depth (depth_gt_<sensor>) and visible
    masks in BOP's multi-sensor layout under OUT/test/000000/, the models
    under OUT/models/ and a contact sheet OUT/preview.png, replacing a
    previous render in OUT)"""
    import numpy as np

    from sim.cell import capture
    from sim.config import load_cell
    from sim.objects import load_objects
    from sim.output import check_writable, write_scene
    from sim.render import create_renderer

    cell = load_cell(args.cell)
    objects = load_objects(args.object_set)
    specs = [objects.get(i) for i in args.object]
    renderer = create_renderer(args.backend)
    check_writable(args.out)
    shot = capture(cell, specs, args.lighting, renderer, np.random.default_rng(args.seed))
    folder = write_scene(args.out, objects, shot)
    print(
        f"rendered and sensed {len(cell.cameras())} cameras of {len(specs)} objects with "
        f"{args.backend} under {args.lighting!r}: {folder} and {args.out / 'preview.png'}"
    )
    return 0


def _generate(args) -> int:
    """make a single-object recognition dataset (BOP)
    (one scene per object, SAMPLES resting poses spread evenly over the
    lighting presets, paper §IV-A; every sensor is written unless --sensors
    names some, re-running the same command finishes an interrupted run, the
    files do not depend on --workers or the executor)"""
    from sim.generate.plan import GenerateConfig
    from sim.generate.run import generate

    tables = args.verb == "generate-tables"
    config = GenerateConfig(
        scene=str(args.cell),
        objects=str(args.object_set),
        kind="tables" if tables else "objects",
        seed=args.seed,
        lighting=_names(args.lighting),
        backend=args.backend,
        samples=0 if tables else args.samples,
        subset=args.object_ids or (),
        tables=args.tables if tables else 0,
        per_table=args.per_table if tables else (3, 6),
        effects_off=_effects_off(args),
        layout=args.layout if tables else "separated",
        distractors=args.distractors if tables else 0,
        randomise=args.randomise,
        sensors=None if args.sensors is None else _names(args.sensors),
    )
    counts = generate(
        config,
        args.out,
        args.workers,
        args.executor,
        args.ray_address,
        args.overwrite,
        log=lambda line: print(line, file=sys.stderr),
        shard=args.shard,
        recycle=args.recycle,
    )
    part = f" of shard {args.shard[0]}/{args.shard[1]}" if args.shard[1] > 1 else ""
    print(
        f"{counts['samples']} samples{part} in {counts['scenes']} scenes in {args.out} "
        f"({counts['made']} made now)"
    )
    return 0


def _names(text: str) -> tuple[str, ...]:
    """``'a, b'`` -> ('a', 'b'): a comma-separated list (the library checks the names)."""
    return tuple(p.strip() for p in text.split(",") if p.strip())


def _merge_shards(args) -> int:
    """join the shard folders of one dataset
    (folders made by generate or generate-tables with --shard I/N and the same
    other arguments; OUT gets the files one run makes)"""
    from sim.generate.manifest import merge_shards

    counts = merge_shards(args.shards, args.out, args.overwrite)
    missing = f"; {counts['missing']} still missing" if counts["missing"] else ""
    print(
        f"merged {len(args.shards)} shards: {counts['samples']} samples in "
        f"{counts['scenes']} scenes in {args.out}{missing}"
    )
    return 0


def _effects_off(args) -> tuple[str, ...]:
    """The effects ``--off`` and ``--perfect-calibration`` switch off, in the cell's order."""
    from sim.sensor_specs import EFFECTS

    off = set(args.off or ()) | ({"calibration_error"} if args.perfect_calibration else set())
    return tuple(n for n in EFFECTS if n in off) + tuple(sorted(off - set(EFFECTS)))


def _colour_check(args) -> int:
    """measure the colour calibrations on the rendered cell
    (every camera photographs the ColorChecker and charts of 29 held-out
    reflectances under every lighting preset; each calibration is fitted on
    the checker and scored in CIEDE2000 on both; writes OUT/colour.json and
    OUT/colour.md)"""
    from sim.colour_check import report, run
    from sim.config import load_cell

    print(report(run(load_cell(args.cell), args.out, args.colour_model, args.seed)), end="")
    return 0


def _generate_tables(args) -> int:
    """make a multi-object pose dataset (BOP)
    (one scene per table of objects in a --layout, separated by default as
    in paper §V; every sensor is written unless --sensors names some,
    re-running the same command finishes an interrupted run)"""
    return _generate(args)


def _demo(args) -> int:
    """the main job: generate, train, evaluate, pose, experiments, report
    (a small set on the cell over its lighting presets plus multi-object
    tables; trains on all presets but the last, evaluates on the last, poses
    the tables, runs experiment paper --quick and writes OUT/report.md)"""
    from sim.demo import run_demo

    result = run_demo(
        args.cell,
        args.object_set,
        args.object_count,
        args.samples,
        args.tables,
        args.workers,
        args.out,
    )
    print(result.report)
    for line in result.summary():
        print(line)
    return 0


def register(verbs) -> None:
    """Add the simulator's verbs to the ``texrel`` parser's sub-parsers ``verbs``."""
    check = add_verb(verbs, "check-cell", _check_cell)
    _add_cell(check)

    objects = verbs.add_parser("objects", help="inspect an object set")
    actions = objects.add_subparsers(dest="object_verb", metavar="ACTION", required=True)
    listing = add_verb(actions, "list", _objects_list)
    _add_inputs(listing, cell=False)
    listing.add_argument("--json", action="store_true", help="print a JSON list instead")
    export = add_verb(actions, "export", _objects_export)
    _add_inputs(export, cell=False)
    export.add_argument("--out", type=Path, required=True, help="dataset folder")

    render = add_verb(verbs, "render", _render)
    _add_inputs(render)
    render.add_argument(
        "--object",
        type=positive_int,
        action="append",
        required=True,
        metavar="ID",
        help="object id to place",
    )
    render.add_argument("--lighting", default="standard", help="lighting preset (default standard)")
    render.add_argument(
        "--backend", type=_backend, default="raycast", help="raycast | pybullet | mitsuba"
    )
    render.add_argument(
        "--seed", type=non_negative_int, default=0, help="placement and noise seed (default 0)"
    )
    render.add_argument("--out", type=Path, required=True, help="output folder")

    for verb, run in (("generate", _generate), ("generate-tables", _generate_tables)):
        gen = add_verb(verbs, verb, run)
        _add_inputs(gen)
        if run is _generate_tables:
            gen.add_argument("--tables", type=positive_int, required=True, help="number of tables")
            gen.add_argument("--per-table", type=count_range, default=(3, 6), metavar="LO-HI")
            gen.add_argument(
                "--distractors",
                type=non_negative_int,
                default=0,
                metavar="K",
                help="add K objects from outside --object-ids to each table (default 0)",
            )
            gen.add_argument(
                "--layout",
                type=choice_of("sim.placement.layouts", "LAYOUTS"),
                default="separated",
                help="how a table's objects lie: separated (apart by 20 mm), touching (in "
                "pairs, in contact), occluding (the shortest behind the tallest from one "
                "Kinect), pile (dropped onto each other)",
            )
        else:
            gen.add_argument(
                "--samples", type=positive_int, default=30, help="per object (default 30)"
            )
        gen.add_argument("--lighting", default="standard,dark,bright", help="comma-separated")
        gen.add_argument(
            "--seed", type=non_negative_int, default=0, help="dataset seed (default 0)"
        )
        gen.add_argument("--out", type=Path, required=True, help="dataset folder")
        gen.add_argument(
            "--sensors",
            metavar="NAME,...",
            help="only these sensors of the cell, comma-separated: Kinects (e.g. kinect1) and "
            "stereo pairs (e.g. stereo1, both cameras); the others still light the cell "
            "(default every sensor)",
        )
        add_renamed(
            gen,
            "--object-ids",
            "--objects-subset",
            type=id_ranges,
            metavar="IDS",
            help="only these objects of the set, e.g. 1-20,25",
        )
        gen.add_argument(
            "--backend", type=_backend, default="raycast", help="raycast | pybullet | mitsuba"
        )
        gen.add_argument(
            "--workers", type=positive_int, default=1, help="parallel workers (default 1)"
        )
        gen.add_argument(
            "--executor",
            type=choice_of("sim.generate.executors", "EXECUTORS"),
            default="local",
            help="local (processes) or ray",
        )
        gen.add_argument("--ray-address", help="address of a running Ray cluster")
        gen.add_argument(
            "--shard",
            type=_shard,
            default=(0, 1),
            metavar="I/N",
            help="make only shard I of N (0 <= I < N; every N-th sample from the I-th); "
            "join the N folders with merge-shards",
        )
        gen.add_argument(
            "--recycle",
            type=positive_int,
            default=RECYCLE_AFTER,
            metavar="K",
            help=f"replace a worker process after K samples (default {RECYCLE_AFTER})",
        )
        gen.add_argument("--overwrite", action="store_true", help="replace another dataset")
        gen.add_argument(
            "--off",
            action="append",
            type=choice_of("sim.sensor_specs", "EFFECTS"),
            metavar="EFFECT",
            help="switch a sensor effect of the cell off (repeatable): calibration_error, "
            "structured_light, ir_dropout, exposure_limit, bayer, lens",
        )
        gen.add_argument(
            "--randomise",
            action="store_true",
            help="draw each sample's light positions, intensities and spectrum, table colour "
            "and finish and a small head jitter from the cell's [randomise] ranges (recorded "
            "as 'conditions' in scene_camera)",
        )
        gen.add_argument(
            "--perfect-calibration",
            action="store_true",
            help="take images with the calibrated geometry (as --off calibration_error)",
        )

    merge = add_verb(verbs, "merge-shards", _merge_shards)
    merge.add_argument("shards", type=Path, nargs="+", metavar="SHARD", help="shard folders")
    merge.add_argument("--out", type=Path, required=True, help="merged dataset folder")
    merge.add_argument("--overwrite", action="store_true", help="replace another dataset")

    colour = add_verb(verbs, "colour-check", _colour_check)
    _add_cell(colour)
    add_renamed(
        colour,
        "--colour-model",
        "--model",
        type=choice_of("sim.cell_spec", "COLOUR_MODELS"),
        help="spectral | rgb (default: the cell's)",
    )
    colour.add_argument("--seed", type=non_negative_int, default=0, help="noise seed (default 0)")
    colour.add_argument("--out", type=Path, required=True, help="report folder")

    demo = add_verb(verbs, "demo", _demo)
    _add_cell(demo, type=Path, default=Path(DEFAULT_SCENE))
    add_renamed(
        demo,
        "--object-set",
        "--objects-file",
        type=Path,
        default=Path(DEFAULT_OBJECTS),
        help=f"object-set TOML (default {DEFAULT_OBJECTS})",
    )
    add_renamed(
        demo, "--object-count", "--objects", type=positive_int, default=20, help="objects 1..N"
    )
    demo.add_argument(
        "--samples", type=positive_int, default=9, help="samples per object (default 9)"
    )
    demo.add_argument(
        "--tables", type=positive_int, default=5, help="multi-object tables (default 5)"
    )
    demo.add_argument("--workers", type=positive_int, default=2)
    demo.add_argument("--out", type=Path, default=Path("out/demo"))

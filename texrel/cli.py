"""The ``texrel`` command line: the one place that composes ``texrel`` and ``sim``.

Verbs import ``sim`` lazily, inside the function that needs it. A
:class:`~texrel.errors.TexrelError` (bad file, key, value or argument) is
printed on one line and exits with status 2; a usable result exits 0 and a
check that fails exits 1.
"""

from __future__ import annotations

import argparse
import sys

from texrel.errors import TexrelError

__all__ = ["main"]

DEFAULT_SCENE = "scenes/workcell.toml"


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
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit status."""
    args = _parser().parse_args(argv)
    try:
        return args.run(args)
    except TexrelError as exc:
        print(f"texrel {args.verb}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

"""The cell's geometry checked before anything is rendered (paper §III-B, Fig. 1b).

:func:`check_cell` reports, for a loaded :class:`~sim.config.CellSpec`, each
sensor's distance and viewing angle, the workspace the three RGBD cameras
share within the robot's reach, and whether the colour checker is usable:
fully in view of every camera, facing it, and off the workspace.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.config import CellSpec
from texrel.camera import Camera, transform_points
from texrel.workspace import Workspace, compute_workspace

__all__ = ["CellReport", "SensorReport", "check_cell", "workspace"]

CHECKER_SAMPLES = 24  # board samples per side when testing overlap with the workspace


@dataclass(frozen=True)
class SensorReport:
    """One camera: ``distance`` (m) from the origin, ``down_angle`` (deg) of its
    optical axis below the horizontal, and whether it sees the whole checker."""

    name: str
    kind: str
    position: tuple[float, float, float]
    distance: float
    down_angle: float
    sees_checker: bool | None


@dataclass(frozen=True)
class CellReport:
    """Result of :func:`check_cell`; ``problems`` is empty when the cell is usable."""

    spec: CellSpec
    sensors: tuple[SensorReport, ...]
    workspace: Workspace
    disc_radius: float
    checker_off_workspace: bool | None
    problems: tuple[str, ...]

    @property
    def usable(self) -> bool:
        """True when nothing stops the cell from being used."""
        return not self.problems


def workspace(spec: CellSpec) -> Workspace:
    """The cell's workspace: seen by every Kinect within its range and in reach."""
    return compute_workspace(
        spec.rgbd_cameras(),
        [head.kinect.z_range for head in spec.heads],
        spec.table_size,
        spec.reach_centre,
        spec.reach_radius,
    )


def _sees_checker(cam: Camera, corners: np.ndarray, normal: np.ndarray) -> bool:
    uv, z = cam.project(corners)
    facing = np.all((cam.centre - corners) @ normal > 0)
    return bool(cam.in_image(uv).all() and np.all(z > 0) and facing)


def check_cell(spec: CellSpec) -> CellReport:
    """Check a cell's geometry.

    Parameters
    ----------
    spec : CellSpec

    Returns
    -------
    CellReport
    """
    ws = workspace(spec)
    radius = ws.disc_radius()
    checker = spec.checker.geometry() if spec.checker else None
    sensors = []
    for head in spec.heads:
        for cam, kind in zip(head.cameras(), ("rgbd", "stereo-left", "stereo-right"), strict=True):
            sensors.append(
                SensorReport(
                    name=cam.name,
                    kind=kind,
                    position=tuple(float(v) for v in cam.centre),
                    distance=float(np.linalg.norm(cam.centre)),
                    down_angle=float(np.degrees(np.arcsin(-cam.axis[2]))),
                    sees_checker=(
                        _sees_checker(cam, checker.board_corners(), checker.normal)
                        if checker
                        else None
                    ),
                )
            )
    problems = []
    if radius < spec.min_workspace_radius:
        problems.append(
            f"workspace disc radius {radius:.3f} m is below workspace.min_radius "
            f"{spec.min_workspace_radius:.3f} m"
        )
    off = None
    if checker is None:
        problems.append("no colour checker in the cell: colour calibration is impossible")
    else:
        blind = [s.name for s in sensors if not s.sees_checker]
        if blind:
            problems.append(f"colour checker not fully visible in {', '.join(blind)}")
        hx, hy = checker.board_size[0] / 2, checker.board_size[1] / 2
        gx, gy = np.meshgrid(
            np.linspace(-hx, hx, CHECKER_SAMPLES), np.linspace(-hy, hy, CHECKER_SAMPLES)
        )
        local = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
        board = transform_points(checker.world_from_checker, local)
        off = not ws.contains(board[:, :2]).any()
        if not off:
            problems.append("colour checker overlaps the workspace")
    return CellReport(spec, tuple(sensors), ws, radius, off, tuple(problems))

"""The cell file: TOML read into the cell's frozen specs, strictly validated.

:func:`load_cell` validates a cell file into its declared tables
(:class:`sim.cell_file.CellFile`), builds a :class:`~sim.cell_spec.CellSpec`
with the heads of :mod:`sim.sensor_specs` from them, and checks what only
the built cell shows: unique sensor names, cameras that see the table, a
calibration board that stays above it. Every problem in a file raises one
:class:`~texrel.errors.ConfigError` naming the file, the key path and the
bad value.
"""

from __future__ import annotations

import math

import numpy as np

from sim.cell_file import Board, CellFile, Fixture, Head, Lighting
from sim.cell_spec import CellSpec, FixtureSpec, LightingSpec, LightSpec
from sim.schema import read_toml, validate
from sim.sensor_specs import (
    BoardSpec,
    CalibrationSpec,
    HeadSpec,
    Intrinsics,
    KinectSpec,
    StereoSpec,
)
from sim.textures import Finish
from texrel.errors import ConfigError

__all__ = ["load_cell"]


def _intrinsics(m) -> Intrinsics:
    return Intrinsics(m.fx, m.fy, m.cx, m.cy, m.width, m.height)


def _head(m: Head) -> HeadSpec:
    k, s = m.kinect, m.stereo
    kinect = KinectSpec(
        k.name,
        _intrinsics(k),
        k.z_range,
        k.ir_offset,
        k.projector_baseline,
        k.active,
        k.vibration,
        k.camera or m.camera,
    )
    stereo = StereoSpec(s.name, _intrinsics(s), s.baseline, s.offset, s.camera or m.camera)
    return HeadSpec(m.name, m.position, m.look_at, kinect, stereo)


def _lighting(name: str, m: Lighting) -> LightingSpec:
    lights = tuple(
        LightSpec(lt.kind, lt.position, lt.intensity, lt.light, getattr(lt, "size", 0.0))
        for lt in m.lights
    )
    return LightingSpec(name, m.ambient.intensity, m.ambient.light, lights)


def _board(m: Board) -> BoardSpec:
    return BoardSpec(
        m.squares, m.square_mm / 1000.0, m.thickness_mm / 1000.0, m.lighting, tuple(m.poses)
    )


def _fixture(m: Fixture) -> FixtureSpec:
    if m.kind == "box":
        return FixtureSpec(m.name, m.kind, m.colour, m.centre, m.size, yaw_deg=m.yaw_deg, ir=m.ir)
    return FixtureSpec(m.name, m.kind, m.colour, m.start, m.end, radius=m.radius, ir=m.ir)


def _check_views(path, heads: tuple[HeadSpec, ...], table_size) -> None:
    """Every camera's axis meets the table top."""
    for i, head in enumerate(heads):
        for cam in head.cameras():
            c, d = cam.centre, cam.axis
            hit = c - d * (c[2] / d[2]) if d[2] < 0 else None
            if hit is None or abs(hit[0]) > table_size[0] / 2 or abs(hit[1]) > table_size[1] / 2:
                raise ConfigError(
                    path,
                    f"heads[{i}].look_at",
                    f"camera {cam.name!r} does not look at the table (axis "
                    f"{np.round(d, 3).tolist()} from {np.round(c, 3).tolist()}), "
                    f"got {list(head.target)}",
                )


def _check_board(path, board: BoardSpec) -> None:
    """No pose of the board cuts the table top."""
    sx, sy = board.size
    outline = np.array(
        [[u, v, -board.thickness] for u in (-sx / 2, sx / 2) for v in (-sy / 2, sy / 2)]
    )
    for k, pose in enumerate(board.poses):
        T = board.world_from_board(k)
        if (outline @ T[:3, :3].T + T[:3, 3])[:, 2].min() < -1e-9:
            raise ConfigError(
                path,
                f"calibration.board.poses[{k}]",
                f"the board would cut the table in pose {pose}",
            )


def _check_unique_names(path, heads: tuple[HeadSpec, ...]) -> None:
    """Head names are unique among heads; camera names among all cameras."""
    seen: dict[tuple[str, str], str] = {}
    for i, head in enumerate(heads):
        entries = [("head", "name", head.name), ("camera", "kinect.name", head.kinect.name)]
        entries += [("camera", "stereo.name", cam.name) for cam in head.cameras()[1:]]
        for space, key, name in entries:
            if (space, name) in seen:
                raise ConfigError(
                    path,
                    f"heads[{i}].{key}",
                    f"duplicate {space} name {name!r} (as {seen[space, name]})",
                )
            seen[space, name] = f"heads[{i}].{key}"


def load_cell(path) -> CellSpec:
    """Load and validate a cell TOML file.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    CellSpec

    Raises
    ------
    ConfigError
        On the first problem, naming the file, key path and bad value.
    """
    m: CellFile = validate(CellFile, read_toml(path), path)
    heads = tuple(_head(h) for h in m.heads)
    _check_unique_names(path, heads)
    _check_views(path, heads, m.table.size)
    cal = m.calibration
    board = None if cal.board is None else _board(cal.board)
    if board is not None:
        _check_board(path, board)
    table = m.table
    return CellSpec(
        name=m.cell.name,
        file=str(path),
        table_size=table.size,
        table_colour=table.colour,
        table_ir=table.ir,
        table_spectrum=table.spectrum,
        table_finish=(
            None if table.texture is table.wear is None else Finish(table.texture, table.wear)
        ),
        reach_centre=m.robot.base,
        reach_radius=m.robot.reach,
        min_workspace_radius=m.workspace.min_radius,
        heads=heads,
        checker=m.checker,
        fixtures=tuple(_fixture(f) for f in m.fixtures),
        lighting={name: _lighting(name, p) for name, p in m.lighting.items()},
        colour=m.colour,
        sensors=m.sensors,
        calibration=CalibrationSpec(
            method=cal.method,
            seed=cal.seed,
            position=cal.position_mm / 1000.0,
            rotation=math.radians(cal.rotation_deg),
            focal=cal.focal_px,
            centre=cal.centre_px,
            depth_scale=cal.depth_scale,
            depth_offset=cal.depth_offset_mm / 1000.0,
            disparity_field=cal.disparity_field_px,
            board=board,
        ),
        effects=m.effects,
        randomise=m.randomise,
    )

"""The cell file's tables as declared pydantic models (keys and units as written).

:func:`sim.config.load_cell` validates a parsed cell file into
:class:`CellFile` (:func:`sim.schema.validate`) and builds the cell's specs
from it. Each field's type carries its range; a check across the fields of
one table is a model validator raising :func:`~sim.schema.invalid` at the
key it blames. Tables that map one to one onto a spec are that spec itself
(:class:`~sim.sensor_specs.SensorSpec`, :class:`~sim.sensor_specs.EffectsSpec`,
:class:`~sim.cell_spec.ColourSpec`, :class:`~sim.cell_spec.CheckerSpec`,
:class:`~sim.textures.TableTexture`, :class:`~sim.textures.Wear`,
:class:`~sim.randomise.RandomiseSpec`).
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from pydantic import Discriminator, Field, model_validator

from sim.cell_spec import CheckerSpec, ColourSpec
from sim.defaults import BLACKBODY_RANGE, COLOUR_CAMERA
from sim.randomise import RandomiseSpec
from sim.schema import (
    NAME,
    Choice,
    Colour,
    FileModel,
    Flag,
    Integer,
    Material,
    Name,
    Number,
    Spectrum,
    Surface,
    Text,
    Vector,
    invalid,
    rule,
)
from sim.sensor_specs import CALIBRATION_METHODS, EffectsSpec, SensorSpec
from sim.spectra import camera_sensitivities, illuminant, reflectance
from sim.textures import TableTexture, Wear

__all__ = ["Board", "CellFile", "Fixture", "Head", "Kinect", "Lighting", "Stereo"]

CameraModel = Spectrum(camera_sensitivities)
Position = Vector(3, -10.0, 10.0)


_above_table = rule(lambda p: p[2] > 0, "must be above the table (z > 0), got {value}")


class _Cell(FileModel):
    name: Name


class _Table(Surface):
    size: Vector(2, 0.1, 20.0)
    colour: Colour
    material: Material = "laminate"
    spectrum: Spectrum(reflectance) | None = None
    texture: TableTexture | None = None
    wear: Wear | None = None


class _Robot(FileModel):
    base: Vector(2, -10.0, 10.0)
    reach: Number(0, 10.0, lo_open=True)


class _Workspace(FileModel):
    min_radius: Number(0, 5.0, lo_open=True)


class _Lens(FileModel):
    """A camera's pinhole intrinsics (px), written in its unit's table, and
    its spectral sensitivities (default: its head's)."""

    fx: Number(0, lo_open=True)
    fy: Number(0, lo_open=True)
    cx: Number(0)
    cy: Number(0)
    width: Integer(16, 8192)
    height: Integer(16, 8192)
    camera: CameraModel | None = None

    @model_validator(mode="after")
    def _centre_in_image(self):
        for key, v, n in (("cx", self.cx, self.width), ("cy", self.cy, self.height)):
            if v > n:
                raise invalid(f"must be <= {n}, got {v!r}", key)
        return self


class Kinect(_Lens):
    """A ``[heads.kinect]`` table."""

    name: Name
    z_range: Annotated[
        Vector(2, 0.05, 20.0), rule(lambda z: z[0] < z[1], "near must be below far, got {value}")
    ]
    ir_offset: Number(-0.5, 0.5)
    projector_baseline: Number(0, 0.5, lo_open=True)
    active: Flag
    vibration: Flag


class Stereo(_Lens):
    """A ``[heads.stereo]`` table."""

    name: Name
    baseline: Number(0, 1.0, lo_open=True)
    offset: Vector(3, -0.5, 0.5)


class Head(FileModel):
    """A ``[[heads]]`` entry."""

    name: Name
    camera: CameraModel = COLOUR_CAMERA
    position: Annotated[Position, _above_table]
    look_at: Position
    kinect: Kinect
    stereo: Stereo

    @model_validator(mode="after")
    def _apart(self):
        if np.allclose(self.position, self.look_at):
            raise invalid(f"coincides with the position {list(self.position)}", "look_at")
        return self


class _Emitter(FileModel):
    """A light's ``spectrum``, or ``temperature`` (K) as shorthand for a blackbody."""

    intensity: Number(0.0)
    spectrum: Spectrum(illuminant) | None = None
    temperature: Number(*BLACKBODY_RANGE) | None = None

    @model_validator(mode="after")
    def _one_spectrum(self):
        if (self.spectrum is None) == (self.temperature is None):
            raise invalid("give either spectrum or temperature (K)", "spectrum")
        return self

    @property
    def light(self) -> str:
        """The spectrum's name (``blackbody:T`` for a temperature)."""
        return self.spectrum or f"blackbody:{self.temperature:g}"


class _Light(_Emitter):
    position: Annotated[Vector(3, -20.0, 20.0), _above_table]


class PointLight(_Light):
    kind: Literal["point"]


class AreaLight(_Light):
    kind: Literal["area"]
    size: Number(0, 10.0, lo_open=True)


class Lighting(FileModel):
    """A ``[lighting.NAME]`` preset."""

    ambient: _Emitter
    lights: Annotated[
        list[Annotated[PointLight | AreaLight, Discriminator("kind")]], Field(min_length=1)
    ]


_Pose = Annotated[
    Vector(5),
    rule(
        lambda p: 0.0 <= p[2] <= 2.0 and 0.0 <= p[3] <= 80.0,
        "height must lie in [0, 2] m and tilt in [0, 80] deg",
    ),
]


class Board(FileModel):
    """The ``[calibration.board]`` recipe: the checkerboard and its poses."""

    squares: Annotated[
        Vector(2, 3, 40, of=int),
        rule(lambda s: sum(s) % 2, "must be whole counts, one even and one odd, got {value}"),
    ]
    square_mm: Number(0, 500.0, lo_open=True)
    thickness_mm: Number(0, 50.0, lo_open=True)
    lighting: Name
    poses: Annotated[
        list[_Pose],
        rule(len, "needs at least one board pose (the common one)"),
        rule(
            lambda ps: any(p[3] == 0.0 for p in ps),
            "needs a pose flat on the table (tilt 0) to register the units",
        ),
    ]

    @model_validator(mode="after")
    def _flat_on_the_table(self):
        thickness = self.thickness_mm / 1000.0
        for i, (_, _, z, tilt, _) in enumerate(self.poses):
            if tilt == 0.0 and abs(z - thickness) > 1e-6:
                raise invalid(f"a flat pose lies on the table: z = {thickness} m", f"poses[{i}]")
        return self


class Calibration(FileModel):
    """The ``[calibration]`` table (file units: mm, deg, px)."""

    method: Choice(CALIBRATION_METHODS)
    seed: Integer(0)
    position_mm: Number(0.0, 100.0)
    rotation_deg: Number(0.0, 10.0)
    focal_px: Number(0.0, 100.0)
    centre_px: Number(0.0, 100.0)
    depth_scale: Number(0.0, 0.1)
    depth_offset_mm: Number(0.0, 100.0)
    disparity_field_px: Number(0.0, 5.0)
    board: Board | None = None

    @model_validator(mode="after")
    def _board_for_procedure(self):
        if self.method == "procedure" and self.board is None:
            raise invalid("the procedure method needs a [calibration.board] recipe", "board")
        return self


class _Fixture(Surface):
    name: Text
    colour: Colour
    material: Material = "painted"


class Box(_Fixture):
    kind: Literal["box"]
    centre: Position
    size: Vector(3, 0.001, 10.0)
    yaw_deg: Number(-360.0, 360.0) = 0.0


class Cylinder(_Fixture):
    kind: Literal["cylinder"]
    start: Position
    end: Position
    radius: Number(0.0, 1.0, lo_open=True)

    @model_validator(mode="after")
    def _long(self):
        if math.dist(self.start, self.end) < 1e-3:
            raise invalid(f"{list(self.end)} is where the cylinder starts", "end")
        return self


Fixture = Annotated[Box | Cylinder, Discriminator("kind")]

_Presets = Annotated[
    dict[
        Annotated[str, rule(NAME.match, "preset names must be identifiers")],
        Lighting,
    ],
    rule(len, "needs at least one lighting preset"),
]


class CellFile(FileModel):
    """A whole cell file (``scenes/workcell.toml`` documents every key)."""

    cell: _Cell
    table: _Table
    robot: _Robot
    workspace: _Workspace
    heads: Annotated[list[Head], Field(min_length=1)]
    lighting: _Presets
    colour: ColourSpec
    sensors: SensorSpec
    calibration: Calibration
    effects: EffectsSpec
    checker: CheckerSpec | None = None
    fixtures: tuple[Fixture, ...] = ()
    randomise: RandomiseSpec = RandomiseSpec()

    @model_validator(mode="after")
    def _presets_known(self):
        board = self.calibration.board
        if board is not None and board.lighting not in self.lighting:
            raise invalid(
                f"must be one of {list(self.lighting)}, got {board.lighting!r}",
                "calibration.board.lighting",
            )
        lowest = min(lt.position[2] for p in self.lighting.values() for lt in p.lights)
        lift = self.randomise.light_lift_m
        if lowest + lift[0] <= 0:
            raise invalid(
                f"would put a light at z = {lowest + lift[0]:g} m, below the table "
                f"top, got {list(lift)}",
                "randomise.light_lift_m",
            )
        return self

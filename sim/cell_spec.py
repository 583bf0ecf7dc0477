"""The cell description (paper §III-B): frozen dataclasses that the rest of ``sim`` reads.

A cell is a table, a robot reach, three sensor heads (each one Kinect-like
RGBD camera plus one stereo pair, :mod:`sim.sensor_specs`), a ColorChecker
lying on the table and a set of lighting presets. The cell file's reader,
:func:`sim.config.load_cell`, builds them.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from pydantic.dataclasses import dataclass as declared

from sim.defaults import IR_REFLECTANCE
from sim.randomise import RandomiseSpec
from sim.schema import STRICT, Choice, Number, Spectrum, Vector
from sim.sensor_specs import CalibrationSpec, EffectsSpec, HeadSpec, SensorSpec
from sim.spectra import illuminant
from sim.textures import Finish
from texrel.camera import Camera
from texrel.capture import CheckerGeometry
from texrel.errors import TexrelError

__all__ = [
    "COLOUR_MODELS",
    "FIXTURE_KINDS",
    "WHITE_BALANCE",
    "CellSpec",
    "CheckerSpec",
    "ColourSpec",
    "FixtureSpec",
    "LightSpec",
    "LightingSpec",
]


@dataclass(frozen=True)
class LightSpec:
    """One light: ``kind`` point or area, world ``position`` (m), radiant
    ``intensity`` (W/sr for a point, W/(m²·sr) for an area light; luminance
    1 per unit), its ``spectrum`` (a name of :func:`sim.spectra.illuminant`)
    and ``size`` (side in m, area lights only)."""

    kind: str
    position: tuple[float, float, float]
    intensity: float
    spectrum: str
    size: float


@dataclass(frozen=True)
class LightingSpec:
    """A lighting preset: uniform ambient light plus a list of lights."""

    name: str
    ambient_intensity: float
    ambient_spectrum: str
    lights: tuple[LightSpec, ...]

    @property
    def spectra(self) -> tuple[str, ...]:
        """The distinct spectra of the preset, ambient first."""
        return tuple(dict.fromkeys((self.ambient_spectrum, *(lt.spectrum for lt in self.lights))))


COLOUR_MODELS = ("spectral", "rgb")
WHITE_BALANCE = ("fixed", "grey_world")


@declared(frozen=True, config=STRICT)
class ColourSpec:
    """How colour is formed.

    Attributes
    ----------
    model : str
        ``spectral``: surfaces, lights and cameras have spectra and each
        camera's processor develops its raw signal (:mod:`sim.spectra`);
        ``rgb``: linear sRGB albedo times the light's colour, and a 3×3
        crosstalk per camera (the model before spectra, kept for comparison).
    white_balance : str
        ``fixed``: gains set once for ``white_balance_light``; ``grey_world``:
        each image's channel means are made equal (spectral model only).
    white_balance_light : str
        The illuminant fixed white balance is set for.
    """

    model: Choice(COLOUR_MODELS)
    white_balance: Choice(WHITE_BALANCE)
    white_balance_light: Spectrum(illuminant)


@declared(frozen=True, config=STRICT)
class CheckerSpec:
    """The ColorChecker lying on the table: centre (x, y), yaw about z (deg),
    scale of the standard chart and board thickness (m)."""

    position: Vector(2, -10.0, 10.0)
    yaw_deg: Number(-360.0, 360.0)
    scale: Number(0, 10.0, lo_open=True)
    thickness: Number(0, 0.05, lo_open=True)

    def geometry(self) -> CheckerGeometry:
        """Where the patch face lies in the world."""
        yaw = math.radians(self.yaw_deg)
        T = np.eye(4)
        c, s = math.cos(yaw), math.sin(yaw)
        T[:2, :2] = [[c, -s], [s, c]]
        T[:3, 3] = [self.position[0], self.position[1], self.thickness]
        return CheckerGeometry(T, self.scale)


FIXTURE_KINDS = ("box", "cylinder")


@dataclass(frozen=True)
class FixtureSpec:
    """A static solid of the cell that the cameras see and that is no object
    (paper Fig. 1a: the robot arms, the frame carrying the sensor heads).

    A box is centred at ``a`` with extents ``b`` (x, y, z) turned by
    ``yaw_deg`` about z; a cylinder of ``radius`` runs from ``a`` to ``b``.
    World metres, sRGB ``colour``, ``ir`` its near-infrared reflectance
    (:data:`~sim.defaults.IR_REFLECTANCE`).
    """

    name: str
    kind: str
    colour: str
    a: tuple[float, float, float]
    b: tuple[float, float, float]
    radius: float = 0.0
    yaw_deg: float = 0.0
    ir: float = IR_REFLECTANCE["painted"]


@dataclass(frozen=True, eq=False)
class CellSpec:
    """The work cell.

    Attributes
    ----------
    name : str
    file : str
        Where it was loaded from.
    table_size : (sx, sy) metres, table top z = 0 centred at the origin.
    table_colour : sRGB hex.
    table_ir : float
        The table's near-infrared reflectance (:data:`~sim.defaults.IR_REFLECTANCE`).
    reach_centre : (x, y) of the robot base; reach_radius in metres.
    min_workspace_radius : float
        The cell is usable only if a disc of this radius (m) centred at the
        origin lies in the workspace.
    heads : tuple of HeadSpec
    table_spectrum : str or None
        The table's reflectance (None: its colour's upsampled spectrum).
    table_finish : Finish or None
        The table top's pattern and wear (None: plain).
    checker : CheckerSpec or None
    fixtures : tuple of FixtureSpec
    lighting : dict name -> LightingSpec
    colour : ColourSpec
    sensors : SensorSpec
    calibration : CalibrationSpec
    effects : EffectsSpec
    randomise : RandomiseSpec
        The ranges ``--randomise`` draws from (the defaults where the file
        has no ``[randomise]``).
    """

    name: str
    file: str
    table_size: tuple[float, float]
    table_colour: str
    table_ir: float
    table_spectrum: str | None
    table_finish: Finish | None
    reach_centre: tuple[float, float]
    reach_radius: float
    min_workspace_radius: float
    heads: tuple[HeadSpec, ...]
    checker: CheckerSpec | None
    fixtures: tuple[FixtureSpec, ...]
    lighting: dict[str, LightingSpec]
    colour: ColourSpec
    sensors: SensorSpec
    calibration: CalibrationSpec
    effects: EffectsSpec
    randomise: RandomiseSpec

    def without(self, names) -> CellSpec:
        """The same cell with the effects ``names`` switched off."""
        return dataclasses.replace(self, effects=self.effects.without(names))

    def with_kinects(self, off=(), vibrating=None) -> CellSpec:
        """The same cell with the Kinects named in ``off`` switched off (no
        projector: no depth, no interference) and, when ``vibrating`` is
        given, exactly the Kinects it names shaken by their motors."""
        names = [h.kinect.name for h in self.heads]
        unknown = sorted((set(off) | set(vibrating or ())) - set(names))
        if unknown:
            raise TexrelError(f"unknown Kinects {unknown}; the cell has {names}")
        heads = []
        for h in self.heads:
            k = h.kinect
            shake = k.vibration if vibrating is None else k.name in vibrating
            active = k.active and k.name not in off
            heads.append(
                dataclasses.replace(
                    h, kinect=dataclasses.replace(k, active=active, vibration=shake)
                )
            )
        return dataclasses.replace(self, heads=tuple(heads))

    def with_colour(self, **changes) -> CellSpec:
        """The same cell with ``changes`` to its :class:`ColourSpec` (``model=...``)."""
        return dataclasses.replace(self, colour=dataclasses.replace(self.colour, **changes))

    def camera_model(self, name: str) -> str:
        """The spectral sensitivities of camera ``name``; a camera that is
        not the cell's has the first Kinect's."""
        for head in self.heads:
            kin, left, right = head.camera_names()
            if name == kin:
                return head.kinect.camera
            if name in (left, right):
                return head.stereo.camera
        return self.heads[0].kinect.camera

    def cameras(self) -> tuple[Camera, ...]:
        """Every camera of the cell, head by head: Kinect, stereo left, stereo right."""
        return tuple(cam for head in self.heads for cam in head.cameras())

    def rgbd_cameras(self) -> tuple[Camera, ...]:
        """The Kinect colour cameras (depth registered to them)."""
        return tuple(head.cameras()[0] for head in self.heads)

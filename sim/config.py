"""The cell description: TOML loaded into frozen dataclasses, strictly validated.

A cell (paper §III-B) is a table, a robot reach, three sensor heads (each one
Kinect-like RGBD camera plus one stereo pair), a ColorChecker lying on the
table and a set of lighting presets. Every problem in a file raises one
:class:`~texrel.errors.ConfigError` naming the file, the key path and the bad
value.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from sim.defaults import BLACKBODY_RANGE, COLOUR_CAMERA, IR_REFLECTANCE
from sim.randomise import RandomiseSpec, read_randomise
from sim.schema import NAME, Section, ir_reflectance, read_toml
from sim.schema import spectrum_name as _spectrum
from sim.spectra import camera_sensitivities, illuminant, reflectance
from sim.textures import TABLE_PATTERNS, Finish, TableTexture, Wear
from texrel.camera import Camera, look_at
from texrel.capture import CheckerGeometry
from texrel.errors import ConfigError, TexrelError

__all__ = [
    "CALIBRATION_METHODS",
    "COLOUR_MODELS",
    "EFFECTS",
    "FIXTURE_KINDS",
    "WHITE_BALANCE",
    "BoardSpec",
    "CalibrationSpec",
    "CellSpec",
    "CheckerSpec",
    "ColourSpec",
    "EffectsSpec",
    "FixtureSpec",
    "HeadSpec",
    "Intrinsics",
    "KinectSpec",
    "LightSpec",
    "LightingSpec",
    "SensorSpec",
    "StereoSpec",
    "load_cell",
]


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    @property
    def K(self) -> np.ndarray:
        """(3, 3) float64 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @staticmethod
    def read(sec: Section) -> Intrinsics:
        width = sec.integer("width", 16, 8192)
        height = sec.integer("height", 16, 8192)
        return Intrinsics(
            fx=sec.number("fx", 0, lo_open=True),
            fy=sec.number("fy", 0, lo_open=True),
            cx=sec.number("cx", 0, width),
            cy=sec.number("cy", 0, height),
            width=width,
            height=height,
        )


@dataclass(frozen=True)
class KinectSpec:
    """A Kinect-like RGBD sensor; depth is registered to its colour camera.

    ``z_range`` is the (near, far) planar depth range in metres;
    ``ir_offset`` the IR camera's offset from the colour camera along its x
    axis; ``projector_baseline`` the IR projector's offset from the IR camera
    along the same axis (the triangulation baseline);
    ``active`` whether its projector is on (and so interferes with others);
    ``vibration`` whether a vibration motor shakes it (Shake'n'Sense);
    ``camera`` the colour camera's spectral sensitivities (a name of
    :func:`sim.spectra.camera_sensitivities`).
    """

    name: str
    intrinsics: Intrinsics
    z_range: tuple[float, float]
    ir_offset: float
    projector_baseline: float
    active: bool
    vibration: bool
    camera: str

    @property
    def projector_offset(self) -> float:
        """The projector's offset from the colour camera along its x axis (m)."""
        return self.ir_offset + self.projector_baseline


@dataclass(frozen=True)
class SensorSpec:
    """Sensor-model settings shared by the cell's cameras.

    Attributes
    ----------
    seed : int
        Draws each camera's colour mixing and white-balance error.
    interference_loss, interference_corrupt : float
        Probability that a Kinect pixel also lit by another active projector
        loses its depth, or gets a wrong one (without vibration).
    mixing : float
        Spread of the off-diagonal colour crosstalk of each camera.
    white_balance_error : float
        Relative spread of each camera's white-balance gains.
    full_well, read_noise : float
        Electrons at full scale, and the read noise (electrons).
    exposure_target : float
        Mean linear luma (as a fraction of full scale) that auto exposure aims for.
    photon_rate : float
        Photo-electrons per second a pixel collects from unit linear radiance.
    max_exposure : float
        Longest exposure (s): one frame time; below that light the gain rises.
    lens_k1, lens_k2 : float
        Mean radial Brown–Conrady coefficients of the lenses; each camera
        draws its own within ``lens_spread`` (relative) of them.
    lens_tangential : float
        Spread of the tangential coefficients p1, p2.
    lens_spread : float
    vibration_blur : float
        Motion blur (px) of a vibrating Kinect's colour image.
    optical_blur : float
        Gaussian point-spread σ (px) of every camera's lens.
    """

    seed: int
    interference_loss: float
    interference_corrupt: float
    mixing: float
    white_balance_error: float
    full_well: float
    read_noise: float
    exposure_target: float
    photon_rate: float
    max_exposure: float
    lens_k1: float
    lens_k2: float
    lens_tangential: float
    lens_spread: float
    vibration_blur: float
    optical_blur: float


EFFECTS = (
    "calibration_error",
    "structured_light",
    "ir_dropout",
    "exposure_limit",
    "bayer",
    "lens",
)


@dataclass(frozen=True)
class EffectsSpec:
    """Which departures from an ideal sensor the cell simulates; each switches off alone.

    Attributes
    ----------
    calibration_error : bool
        Images are taken with each unit's true geometry, which differs from
        the calibrated one the dataset records (off: they are equal).
    structured_light : bool
        Kinect depth from a correlation window in a separate IR camera,
        registered to colour (off: i.i.d. per-pixel noise on the colour grid).
    ir_dropout : bool
        Depth is lost where the IR dot is too faint or saturates.
    exposure_limit : bool
        Exposure is capped by the frame rate and gain rises beyond it
        (off: exposure is free, so every preset collects the same electrons).
    bayer : bool
        Cameras sample one colour per pixel and demosaic with OpenCV.
    lens : bool
        Brown–Conrady distortion and cos⁴ vignetting.
    """

    calibration_error: bool = True
    structured_light: bool = True
    ir_dropout: bool = True
    exposure_limit: bool = True
    bayer: bool = True
    lens: bool = True

    def without(self, names) -> EffectsSpec:
        """These effects with ``names`` switched off."""
        return dataclasses.replace(self, **{n: False for n in names})


CALIBRATION_METHODS = ("procedure", "spread")


@dataclass(frozen=True)
class BoardSpec:
    """The calibration recipe's target and the poses it is held in.

    Attributes
    ----------
    squares : (columns, rows) of the printed checkerboard; one even and one
        odd count, so that its corners have one order.
    square : float
        Side of a square (m).
    thickness : float
        Board thickness (m).
    lighting : str
        The lighting preset the board is photographed under.
    poses : tuple of (x, y, z, tilt, azimuth)
        The printed face's centre (m, world), its tilt from the table's plane
        (deg) and the direction (deg, counter-clockwise from +x) its face
        turns to. Poses with tilt 0 lie on the table (z = thickness) at
        marks, their world poses known: they register the units to the
        world; the others are held, their poses unknown to the procedure.
    """

    squares: tuple[int, int]
    square: float
    thickness: float
    lighting: str
    poses: tuple[tuple[float, float, float, float, float], ...]

    @property
    def corners(self) -> tuple[int, int]:
        """Inner corners per row and column (OpenCV's pattern size)."""
        return (self.squares[0] - 1, self.squares[1] - 1)

    @property
    def size(self) -> tuple[float, float]:
        """(sx, sy) of the board (m): the squares and a one-square white margin."""
        return ((self.squares[0] + 2) * self.square, (self.squares[1] + 2) * self.square)

    def object_points(self) -> np.ndarray:
        """(n, 3) float32 inner corners in the board frame (origin at the face's
        centre, z out of the face), row by row as OpenCV orders them."""
        nx, ny = self.corners
        i, j = np.meshgrid(np.arange(nx), np.arange(ny))
        x = (i.ravel() - (nx - 1) / 2) * self.square
        y = (j.ravel() - (ny - 1) / 2) * self.square
        return np.column_stack([x, y, np.zeros_like(x)]).astype(np.float32)

    def on_table(self) -> tuple[int, ...]:
        """The poses that lie flat on the table (tilt 0)."""
        return tuple(k for k, p in enumerate(self.poses) if p[3] == 0.0)

    def world_from_board(self, k: int) -> np.ndarray:
        """(4, 4) float64 pose of the board in its ``k``-th pose: turned by the
        azimuth about z after tilting about y, face centre at (x, y, z)."""
        x, y, z, tilt, azimuth = self.poses[k]
        t, a = math.radians(tilt), math.radians(azimuth)
        Ry = np.array([[math.cos(t), 0, math.sin(t)], [0, 1, 0], [-math.sin(t), 0, math.cos(t)]])
        Rz = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
        T = np.eye(4)
        T[:3, :3] = Rz @ Ry
        T[:3, 3] = (x, y, z)
        return T


@dataclass(frozen=True)
class CalibrationSpec:
    """How each unit is calibrated, and how far it is built from its drawing.

    The spreads are standard deviations of a seeded draw per unit (a Kinect,
    a stereo pair) or per camera: how far each camera as built lies from the
    cell file's geometry. ``method`` says what the dataset then records:
    ``procedure`` photographs ``board`` in its poses through every camera's
    sensor model and records OpenCV's estimates (:mod:`sim.board_calibration`);
    ``spread`` records the drawing, so the draw itself is the calibration's
    error (a badly calibrated cell). The default cell's spreads follow the
    literature (DESIGN "Sensor facts": checkerboard extrinsics good to a few
    mm and tenths of a degree; Kinect depth good to a few mm at 1 m, with a
    fixed spatial disparity pattern, Smisek et al. 2011, Herrera et al. 2012).

    Attributes
    ----------
    method : str
        One of :data:`CALIBRATION_METHODS`.
    seed : int
    position : float
        Translation error of a unit's pose per axis (m).
    rotation : float
        Rotation error of a unit's pose about each axis (rad).
    focal, centre : float
        Focal-length and principal-point errors of each camera (px).
    depth_scale : float
        Relative depth-scale error of each Kinect.
    depth_offset : float
        Depth offset of each Kinect (m).
    disparity_field : float
        RMS of each Kinect's smooth spatial disparity distortion (px).
    board : BoardSpec or None
        The recipe (required by ``procedure``).
    """

    method: str
    seed: int
    position: float
    rotation: float
    focal: float
    centre: float
    depth_scale: float
    depth_offset: float
    disparity_field: float
    board: BoardSpec | None = None


@dataclass(frozen=True)
class StereoSpec:
    """A rectified stereo pair: the right camera sits ``baseline`` metres along
    the left camera's x axis; ``offset`` places the left camera in the head
    (Kinect) camera frame; ``camera`` names both cameras' spectral
    sensitivities."""

    name: str
    intrinsics: Intrinsics
    baseline: float
    offset: tuple[float, float, float]
    camera: str


@dataclass(frozen=True)
class HeadSpec:
    """A sensor head: a Kinect and a stereo pair on one mount looking at ``target``."""

    name: str
    position: tuple[float, float, float]
    target: tuple[float, float, float]
    kinect: KinectSpec
    stereo: StereoSpec

    @property
    def world_from_head(self) -> np.ndarray:
        """(4, 4) float64 pose of the head (= the Kinect colour camera)."""
        return look_at(self.position, self.target)

    def cameras(self) -> tuple[Camera, Camera, Camera]:
        """The head's cameras: Kinect, stereo left, stereo right."""
        head = self.world_from_head
        k, s = self.kinect, self.stereo
        left = head.copy()
        left[:3, 3] = head[:3, :3] @ np.asarray(s.offset) + head[:3, 3]
        right = left.copy()
        right[:3, 3] += s.baseline * left[:3, 0]
        ki, si = k.intrinsics, s.intrinsics
        return (
            Camera(k.name, ki.K, ki.width, ki.height, head),
            Camera(f"{s.name}_left", si.K, si.width, si.height, left),
            Camera(f"{s.name}_right", si.K, si.width, si.height, right),
        )

    def camera_names(self) -> tuple[str, str, str]:
        """The names of :meth:`cameras`, without building them."""
        return (self.kinect.name, f"{self.stereo.name}_left", f"{self.stereo.name}_right")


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


@dataclass(frozen=True)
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

    model: str
    white_balance: str
    white_balance_light: str


@dataclass(frozen=True)
class CheckerSpec:
    """The ColorChecker lying on the table: centre (x, y), yaw about z (deg),
    scale of the standard chart and board thickness (m)."""

    position: tuple[float, float]
    yaw_deg: float
    scale: float
    thickness: float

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


def _camera(sec: Section, default: str) -> str:
    return _spectrum(sec, "camera", camera_sensitivities, default)


def _light_spectrum(sec: Section) -> str:
    """``spectrum``, or ``temperature`` (K) as shorthand for a blackbody."""
    if sec.has("temperature") == sec.has("spectrum"):
        raise sec.error("spectrum", "give either spectrum or temperature (K)")
    if sec.has("temperature"):
        return f"blackbody:{sec.number('temperature', *BLACKBODY_RANGE):g}"
    return _spectrum(sec, "spectrum", illuminant)


def _read_colour(sec: Section) -> ColourSpec:
    spec = ColourSpec(
        model=sec.string("model", COLOUR_MODELS),
        white_balance=sec.string("white_balance", WHITE_BALANCE),
        white_balance_light=_spectrum(sec, "white_balance_light", illuminant),
    )
    sec.done()
    return spec


def _read_kinect(sec: Section, camera: str) -> KinectSpec:
    z_range = sec.vector("z_range", 2, 0.05, 20.0)
    if z_range[0] >= z_range[1]:
        raise sec.error("z_range", f"near must be below far, got {list(z_range)}")
    spec = KinectSpec(
        name=sec.name("name"),
        intrinsics=Intrinsics.read(sec),
        z_range=z_range,
        ir_offset=sec.number("ir_offset", -0.5, 0.5),
        projector_baseline=sec.number("projector_baseline", 0, 0.5, lo_open=True),
        active=sec.boolean("active"),
        vibration=sec.boolean("vibration"),
        camera=_camera(sec, camera),
    )
    sec.done()
    return spec


def _read_stereo(sec: Section, camera: str) -> StereoSpec:
    spec = StereoSpec(
        name=sec.name("name"),
        intrinsics=Intrinsics.read(sec),
        baseline=sec.number("baseline", 0, 1.0, lo_open=True),
        offset=sec.vector("offset", 3, -0.5, 0.5),
        camera=_camera(sec, camera),
    )
    sec.done()
    return spec


def _read_head(sec: Section, table_size) -> HeadSpec:
    camera = _camera(sec, COLOUR_CAMERA)
    head = HeadSpec(
        name=sec.name("name"),
        position=sec.vector("position", 3, -10.0, 10.0),
        target=sec.vector("look_at", 3, -10.0, 10.0),
        kinect=_read_kinect(sec.section("kinect"), camera),
        stereo=_read_stereo(sec.section("stereo"), camera),
    )
    sec.done()
    if head.position[2] <= 0:
        raise sec.error("position", f"must be above the table (z > 0), got {list(head.position)}")
    if np.allclose(head.position, head.target):
        raise sec.error("look_at", f"coincides with the position {list(head.position)}")
    for cam in head.cameras():
        c, d = cam.centre, cam.axis
        hit = c - d * (c[2] / d[2]) if d[2] < 0 else None
        if hit is None or abs(hit[0]) > table_size[0] / 2 or abs(hit[1]) > table_size[1] / 2:
            raise sec.error(
                "look_at",
                f"camera {cam.name!r} does not look at the table (axis {np.round(d, 3).tolist()}"
                f" from {np.round(c, 3).tolist()}), got {list(head.target)}",
            )
    return head


def _read_light(sec: Section) -> LightSpec:
    kind = sec.string("kind", ("point", "area"))
    light = LightSpec(
        kind=kind,
        position=sec.vector("position", 3, -20.0, 20.0),
        intensity=sec.number("intensity", 0.0),
        spectrum=_light_spectrum(sec),
        size=sec.number("size", 0, 10.0, lo_open=True) if kind == "area" else 0.0,
    )
    sec.done()
    if light.position[2] <= 0:
        raise sec.error("position", f"must be above the table (z > 0), got {list(light.position)}")
    return light


def _read_lighting(sec: Section, name: str) -> LightingSpec:
    ambient = sec.section("ambient")
    spec = LightingSpec(
        name=name,
        ambient_intensity=ambient.number("intensity", 0.0),
        ambient_spectrum=_light_spectrum(ambient),
        lights=tuple(_read_light(s) for s in sec.sections("lights")),
    )
    ambient.done()
    sec.done()
    return spec


def _read_sensors(sec: Section) -> SensorSpec:
    spec = SensorSpec(
        seed=sec.integer("seed", 0),
        interference_loss=sec.number("interference_loss", 0.0, 1.0),
        interference_corrupt=sec.number("interference_corrupt", 0.0, 1.0),
        mixing=sec.number("mixing", 0.0, 0.5),
        white_balance_error=sec.number("white_balance_error", 0.0, 0.5),
        full_well=sec.number("full_well", 0, lo_open=True),
        read_noise=sec.number("read_noise", 0.0),
        exposure_target=sec.number("exposure_target", 0, 1.0, lo_open=True),
        photon_rate=sec.number("photon_rate", 0, lo_open=True),
        max_exposure=sec.number("max_exposure", 0, 10.0, lo_open=True),
        lens_k1=sec.number("lens_k1", -1.0, 1.0),
        lens_k2=sec.number("lens_k2", -2.0, 2.0),
        lens_tangential=sec.number("lens_tangential", 0.0, 0.05),
        lens_spread=sec.number("lens_spread", 0.0, 1.0),
        vibration_blur=sec.number("vibration_blur", 0.0, 20.0),
        optical_blur=sec.number("optical_blur", 0.0, 10.0),
    )
    if spec.interference_loss + spec.interference_corrupt > 1:
        raise sec.error("interference_corrupt", "loss and corrupt probabilities exceed 1 together")
    sec.done()
    return spec


def _read_effects(sec: Section) -> EffectsSpec:
    spec = EffectsSpec(**{n: sec.boolean(n) for n in EFFECTS})
    sec.done()
    return spec


def _read_board(sec: Section, lighting) -> BoardSpec:
    squares = tuple(int(v) for v in sec.vector("squares", 2, 3, 40))
    if any(v != int(v) for v in sec.get("squares")) or sum(squares) % 2 == 0:
        raise sec.error("squares", f"must be whole counts, one even and one odd, got {squares}")
    poses = sec.vector_list("poses", 5)
    if not poses:
        raise sec.error("poses", "needs at least one board pose (the common one)")
    thickness = sec.number("thickness_mm", 0, 50.0, lo_open=True) / 1000.0
    for i, (_, _, z, tilt, _) in enumerate(poses):
        if not (0.0 <= z <= 2.0 and 0.0 <= tilt <= 80.0):
            raise sec.error(f"poses[{i}]", "height must lie in [0, 2] m and tilt in [0, 80] deg")
        if tilt == 0.0 and abs(z - thickness) > 1e-6:
            raise sec.error(f"poses[{i}]", f"a flat pose lies on the table: z = {thickness} m")
    if not any(p[3] == 0.0 for p in poses):
        raise sec.error("poses", "needs a pose flat on the table (tilt 0) to register the units")
    spec = BoardSpec(
        squares=squares,
        square=sec.number("square_mm", 0, 500.0, lo_open=True) / 1000.0,
        thickness=thickness,
        lighting=sec.string("lighting", choices=tuple(lighting)),
        poses=tuple(tuple(p) for p in poses),
    )
    sx, sy = spec.size
    outline = np.array(
        [[u, v, -spec.thickness] for u in (-sx / 2, sx / 2) for v in (-sy / 2, sy / 2)]
    )
    for k in range(len(poses)):
        T = spec.world_from_board(k)
        if (outline @ T[:3, :3].T + T[:3, 3])[:, 2].min() < -1e-9:
            raise sec.error(f"poses[{k}]", f"the board would cut the table in pose {poses[k]}")
    sec.done()
    return spec


def _read_calibration(sec: Section, lighting) -> CalibrationSpec:
    method = sec.string("method", CALIBRATION_METHODS)
    board = _read_board(sec.section("board"), lighting) if sec.has("board") else None
    if method == "procedure" and board is None:
        raise sec.error("board", "the procedure method needs a [calibration.board] recipe")
    spec = CalibrationSpec(
        method=method,
        seed=sec.integer("seed", 0),
        position=sec.number("position_mm", 0.0, 100.0) / 1000.0,
        rotation=math.radians(sec.number("rotation_deg", 0.0, 10.0)),
        focal=sec.number("focal_px", 0.0, 100.0),
        centre=sec.number("centre_px", 0.0, 100.0),
        depth_scale=sec.number("depth_scale", 0.0, 0.1),
        depth_offset=sec.number("depth_offset_mm", 0.0, 100.0) / 1000.0,
        disparity_field=sec.number("disparity_field_px", 0.0, 5.0),
        board=board,
    )
    sec.done()
    return spec


def _read_checker(sec: Section) -> CheckerSpec:
    spec = CheckerSpec(
        position=sec.vector("position", 2, -10.0, 10.0),
        yaw_deg=sec.number("yaw_deg", -360.0, 360.0),
        scale=sec.number("scale", 0, 10.0, lo_open=True),
        thickness=sec.number("thickness", 0, 0.05, lo_open=True),
    )
    sec.done()
    return spec


def _read_finish(table: Section) -> Finish | None:
    """The table's optional ``texture`` and ``wear`` tables (None when neither is given)."""
    texture = wear = None
    if table.has("texture"):
        sec = table.section("texture")
        texture = TableTexture(
            pattern=sec.string("pattern", TABLE_PATTERNS),
            scale=sec.number("scale_mm", 0.1, 1000.0),
            contrast=sec.number("contrast", 0.0, 0.5),
            seed=sec.integer("seed", 0, 2**32 - 1, default=0),
        )
        sec.done()
    if table.has("wear"):
        sec = table.section("wear")
        wear = Wear(
            amount=sec.number("amount", 0.0, 1.0),
            contrast=sec.number("contrast", -0.5, 0.5),
            scale=sec.number("scale_mm", 1.0, 1000.0),
            seed=sec.integer("seed", 0, 2**32 - 1, default=0),
        )
        sec.done()
    return None if texture is None and wear is None else Finish(texture, wear)


def _read_fixture(sec: Section) -> FixtureSpec:
    name, kind = sec.string("name"), sec.string("kind", FIXTURE_KINDS)
    if kind == "box":
        a, b = sec.vector("centre", 3, -10.0, 10.0), sec.vector("size", 3, 0.001, 10.0)
        shape = {"yaw_deg": sec.number("yaw_deg", -360.0, 360.0, default=0.0)}
    else:
        a, b = sec.vector("start", 3, -10.0, 10.0), sec.vector("end", 3, -10.0, 10.0)
        shape = {"radius": sec.number("radius", 0.0, 1.0, lo_open=True)}
        if math.dist(a, b) < 1e-3:
            raise sec.error("end", f"{list(b)} is where the cylinder starts")
    shape["ir"] = ir_reflectance(sec, "painted")
    spec = FixtureSpec(name, kind, sec.colour("colour"), a, b, **shape)
    sec.done()
    return spec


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
    root = Section(read_toml(path), path)
    cell = root.section("cell")
    table = root.section("table")
    robot = root.section("robot")
    workspace = root.section("workspace")
    table_size = table.vector("size", 2, 0.1, 20.0)
    heads = tuple(_read_head(s, table_size) for s in root.sections("heads"))
    _check_unique_names(path, heads)
    lighting_sec = root.section("lighting")
    if not lighting_sec.data:
        raise lighting_sec.error("", "needs at least one lighting preset")
    lighting = {}
    for name in list(lighting_sec.data):
        if not NAME.match(name):
            raise lighting_sec.error(name, "preset names must be identifiers")
        lighting[name] = _read_lighting(lighting_sec.section(name), name)
    spec = CellSpec(
        name=cell.name("name"),
        file=str(path),
        table_size=table_size,
        table_colour=table.colour("colour"),
        table_ir=ir_reflectance(table, "laminate"),
        table_spectrum=(
            _spectrum(table, "spectrum", reflectance) if table.has("spectrum") else None
        ),
        table_finish=_read_finish(table),
        reach_centre=robot.vector("base", 2, -10.0, 10.0),
        reach_radius=robot.number("reach", 0, 10.0, lo_open=True),
        min_workspace_radius=workspace.number("min_radius", 0, 5.0, lo_open=True),
        heads=heads,
        checker=_read_checker(root.section("checker")) if root.has("checker") else None,
        fixtures=tuple(_read_fixture(s) for s in root.sections("fixtures", [], min_len=0)),
        lighting=lighting,
        colour=_read_colour(root.section("colour")),
        sensors=_read_sensors(root.section("sensors")),
        calibration=_read_calibration(root.section("calibration"), lighting),
        effects=_read_effects(root.section("effects")),
        randomise=read_randomise(root.section("randomise", {}), lighting),
    )
    for sec in (cell, table, robot, workspace, lighting_sec, root):
        sec.done()
    return spec

"""The sensor heads' specs (paper §III-B): frozen dataclasses of the cameras and their models.

A head is one Kinect-like RGBD camera plus one stereo pair on one mount
(:class:`HeadSpec`); :class:`SensorSpec` and :class:`EffectsSpec` say how
their images depart from ideal ones, :class:`CalibrationSpec` how far each
unit is built from its drawing and how it is calibrated. The cell file's
reader, :func:`sim.config.load_cell`, builds them.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from pydantic import model_validator
from pydantic.dataclasses import dataclass as declared

from sim.schema import STRICT, Flag, Integer, Number, invalid
from texrel.camera import Camera, look_at

__all__ = [
    "CALIBRATION_METHODS",
    "EFFECTS",
    "BoardSpec",
    "CalibrationSpec",
    "EffectsSpec",
    "HeadSpec",
    "Intrinsics",
    "KinectSpec",
    "SensorSpec",
    "StereoSpec",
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


@declared(frozen=True, config=STRICT)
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

    seed: Integer(0)
    interference_loss: Number(0.0, 1.0)
    interference_corrupt: Number(0.0, 1.0)
    mixing: Number(0.0, 0.5)
    white_balance_error: Number(0.0, 0.5)
    full_well: Number(0, lo_open=True)
    read_noise: Number(0.0)
    exposure_target: Number(0, 1.0, lo_open=True)
    photon_rate: Number(0, lo_open=True)
    max_exposure: Number(0, 10.0, lo_open=True)
    lens_k1: Number(-1.0, 1.0)
    lens_k2: Number(-2.0, 2.0)
    lens_tangential: Number(0.0, 0.05)
    lens_spread: Number(0.0, 1.0)
    vibration_blur: Number(0.0, 20.0)
    optical_blur: Number(0.0, 10.0)

    @model_validator(mode="after")
    def _interference(self):
        if self.interference_loss + self.interference_corrupt > 1:
            raise invalid(
                "loss and corrupt probabilities exceed 1 together", "interference_corrupt"
            )
        return self


@declared(frozen=True, config=STRICT)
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

    calibration_error: Flag = True
    structured_light: Flag = True
    ir_dropout: Flag = True
    exposure_limit: Flag = True
    bayer: Flag = True
    lens: Flag = True

    def without(self, names) -> EffectsSpec:
        """These effects with ``names`` switched off."""
        return dataclasses.replace(self, **{n: False for n in names})


EFFECTS = tuple(f.name for f in dataclasses.fields(EffectsSpec))
"""The effects' names, in the order :class:`EffectsSpec` declares them."""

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

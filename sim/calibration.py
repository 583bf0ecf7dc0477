"""Each unit as built, and what its calibration says (DESIGN "Sensor facts").

A cell's geometry as drawn (its file) is not the geometry as built: each
Kinect or stereo pair sits a few mm and tenths of a degree off its drawing
(one rigid unit), each camera's intrinsics a pixel or two off the data
sheet, each lens has its own Brown–Conrady coefficients, and each Kinect a
depth-scale error, an offset and a fixed, smooth pattern of disparity
distortion (Smisek et al. 2011; Herrera et al. 2012). :func:`as_built`
draws that truth from the cell's ``[calibration]`` seed (what takes the
images); :func:`units` adds what the dataset records: with the ``procedure``
method the estimates of a simulated board calibration
(:mod:`sim.board_calibration`), with ``spread`` the drawing itself (the draw
is then the calibration's error: a badly calibrated cell).
:func:`misregistration` says how far apart two units put the same point.
Every draw depends only on the seeds and the camera's name, so switching one
effect off leaves every other draw as it was.
"""

from __future__ import annotations

import dataclasses
import warnings
import zlib
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from sim.cell_spec import CellSpec
from sim.defaults import DISTORTION_GRID, IR_FOCAL, MISREGISTRATION_WINDOW
from texrel.camera import Camera, remap, transform_points

__all__ = [
    "DepthDistortion",
    "Unit",
    "as_built",
    "depth_distortion",
    "misregistration",
    "moved",
    "units",
]


@dataclass(frozen=True, eq=False)
class DepthDistortion:
    """A Kinect's depth errors: the output depth is
    ``fb / (d + field) · (1 + scale) + offset`` for true disparity d (px).

    ``field`` is (H, W) float32 in px, over the IR camera's pixels."""

    scale: float
    offset: float
    field: np.ndarray

    def corrected(self, gain: float, bias: float, field=None) -> DepthDistortion:
        """These errors after the depth correction: the disparity pattern
        ``field`` ((H, W) px, an estimate of :attr:`field`) taken off the
        disparity, then ``z' = (z − bias) / gain``. The residual scale and
        offset (a few 0.1 % and mm) stay applied after the pattern, as the
        Kinect applies its own: taking the pattern off first instead changes
        the depth by their product with it only (below 0.001 mm at 1 m)."""
        rest = self.field if field is None else (self.field - field).astype(np.float32)
        return DepthDistortion((1.0 + self.scale) / gain - 1.0, (self.offset - bias) / gain, rest)


@dataclass(frozen=True, eq=False)
class Unit:
    """One camera: ``true`` takes the images through the lens ``lens`` ((5,)
    Brown–Conrady coefficients in OpenCV's order k1, k2, p1, p2, k3; zeros
    without lens distortion); ``calibrated`` is what the dataset records,
    with the coefficients ``lens_estimate``.

    ``depth`` (Kinects) is the depth error its images keep after the depth
    calibration. ``rectify`` (a stereo camera delivering rectified images)
    is (K, coefficients, R, K_rect) for ``cv2.initUndistortRectifyMap``: the
    raw camera's estimate, the rotation into the rectified frame and the
    rectified intrinsics; ``calibrated`` is then the rectified camera and
    ``lens_estimate`` zeros."""

    true: Camera
    calibrated: Camera
    lens: np.ndarray
    lens_estimate: np.ndarray
    depth: DepthDistortion | None = None
    rectify: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None

    @property
    def delivered(self) -> Camera:
        """The camera that took the delivered image: ``true``, or for a
        rectified view the true camera turned into its rectified frame, with
        the rectified intrinsics (exact up to the calibration's residual)."""
        if self.rectify is None:
            return self.true
        T = np.eye(4)
        T[:3, :3] = self.rectify[2].T
        t = self.true
        return Camera(t.name, self.rectify[3], t.width, t.height, t.world_from_camera @ T)

    def deliver(self, image: np.ndarray, nearest: bool = False) -> np.ndarray:
        """An image of the camera's own (lens-distorted) pixels as delivered:
        itself, or rectified (linear, or nearest for labels and depth)."""
        if self.rectify is None:
            return image
        return remap(image, *_rectify_maps(self), nearest)

    def deliver_depth(self, depth: np.ndarray) -> np.ndarray:
        """Planar depth (H, W) of the camera's own pixels as delivered: for a
        rectified view resampled and measured along the rectified axis."""
        if self.rectify is None:
            return depth
        _, _, R, K_rect = self.rectify
        v, u = np.mgrid[0 : depth.shape[0], 0 : depth.shape[1]]
        ray = np.stack([u, v, np.ones_like(u)], axis=-1) @ np.linalg.inv(K_rect).T
        along = (ray @ R)[..., 2]  # the raw axis component of each rectified ray
        return (self.deliver(depth, True) / along).astype(np.float32)


def _rectify_maps(unit: Unit) -> tuple[np.ndarray, np.ndarray]:
    """``cv2.initUndistortRectifyMap`` of a stereo camera's rectification."""
    K, coeffs, R, K_rect = unit.rectify
    size = (unit.true.width, unit.true.height)
    return cv2.initUndistortRectifyMap(K, coeffs, R, K_rect, size, cv2.CV_32FC1)


def _rng(seed: int, name: str, purpose: int) -> np.random.Generator:
    return np.random.default_rng([seed, zlib.crc32(name.encode()), purpose])


def _pose_error(rng: np.random.Generator, position: float, rotation: float) -> np.ndarray:
    """(4, 4) rigid motion in a unit's own frame: a rotation vector and a
    translation, each N(0, σ²) per axis."""
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(rng.normal(0.0, rotation, 3))[0]
    T[:3, 3] = rng.normal(0.0, position, 3)
    return T


def _intrinsics_error(cam: Camera, rng: np.random.Generator, focal: float, centre: float):
    K = cam.K.copy()
    K[0, 0] += rng.normal(0.0, focal)
    K[1, 1] += rng.normal(0.0, focal)
    K[0, 2] += rng.normal(0.0, centre)
    K[1, 2] += rng.normal(0.0, centre)
    return K


def _lens(cell: CellSpec, name: str) -> np.ndarray:
    s = cell.sensors
    rng = _rng(s.seed, name, 1)
    k1 = s.lens_k1 * (1.0 + s.lens_spread * rng.standard_normal())
    k2 = s.lens_k2 * (1.0 + s.lens_spread * rng.standard_normal())
    p1, p2 = rng.normal(0.0, s.lens_tangential, 2)
    return np.array([k1, k2, p1, p2, 0.0])


@lru_cache(maxsize=16)
def depth_distortion(cell: CellSpec, name: str, height: int, width: int) -> DepthDistortion:
    """Kinect ``name``'s depth errors as built (none without ``calibration_error``).

    The disparity field is a smooth random surface: normal draws on a coarse
    grid of :data:`~sim.defaults.DISTORTION_GRID` cells, interpolated
    bicubically and scaled to the configured RMS.
    """
    c = cell.calibration
    if not cell.effects.calibration_error:
        return DepthDistortion(0.0, 0.0, np.zeros((height, width), np.float32))
    rng = _rng(c.seed, name, 2)
    scale, offset = rng.normal(0.0, c.depth_scale), rng.normal(0.0, c.depth_offset)
    coarse = rng.standard_normal((DISTORTION_GRID[0] + 1, DISTORTION_GRID[1] + 1))
    field = cv2.resize(coarse, (width, height), interpolation=cv2.INTER_CUBIC)
    rms = np.sqrt(np.mean(field**2))
    return DepthDistortion(
        float(scale), float(offset), (field * (c.disparity_field / rms)).astype(np.float32)
    )


def as_built(cell: CellSpec) -> dict[str, Unit]:
    """Every camera of the cell by name, in cell order, as built, recorded as
    drawn (``calibrated`` is the cell file's camera, ``lens_estimate`` the
    true lens, ``depth`` the Kinect's errors as built).

    Without the ``calibration_error`` effect the true cameras are the drawn
    ones; without ``lens`` the coefficients are zero.
    """
    c, effects = cell.calibration, cell.effects
    out = {}
    for head in cell.heads:
        kin, left, right = head.cameras()
        rigid = {
            kin.name: _pose_error(_rng(c.seed, kin.name, 0), c.position, c.rotation),
            head.stereo.name: _pose_error(
                _rng(c.seed, head.stereo.name, 0), c.position, c.rotation
            ),
        }
        mounts = (
            (kin, kin.name, kin),
            (left, head.stereo.name, left),
            (right, head.stereo.name, left),
        )
        for cam, unit, base in mounts:
            true = cam
            if effects.calibration_error:
                # the unit moves as one body about its first camera
                world_from_true = (
                    base.world_from_camera
                    @ rigid[unit]
                    @ (base.camera_from_world @ cam.world_from_camera)
                )
                K = _intrinsics_error(cam, _rng(c.seed, cam.name, 1), c.focal, c.centre)
                true = Camera(cam.name, K, cam.width, cam.height, world_from_true)
            lens = _lens(cell, cam.name) if effects.lens else np.zeros(5)
            depth = depth_distortion(cell, cam.name, cam.height, cam.width) if cam is kin else None
            out[cam.name] = Unit(true, cam, lens, lens, depth)
    return out


@lru_cache(maxsize=16)
def units(cell: CellSpec) -> dict[str, Unit]:
    """Every camera of the cell by name, in cell order: as built and as its
    calibration records it.

    Without ``calibration_error`` the cell is built and calibrated exactly;
    with it, the ``procedure`` method records the estimates of
    :func:`sim.board_calibration.calibrate` and ``spread`` the drawing.
    """
    built = as_built(cell)
    if not cell.effects.calibration_error or cell.calibration.method == "spread":
        return built
    from sim.board_calibration import calibrate

    return calibrate(cell, built).units


def moved(base: dict[str, Unit], cell: CellSpec) -> dict[str, Unit]:
    """The units of ``cell``, a cell whose heads were moved from those of the
    cell ``base`` was calibrated for (randomised mounting), recalibrated with
    the same residual: each camera keeps, in its own frame, the error of
    pose, intrinsics, lens and depth that the procedure left on ``base``.

    Parameters
    ----------
    base : dict camera name -> Unit
        From :func:`units` of the cell before the move.
    cell : CellSpec
        The moved cell (same cameras, same calibration settings).

    Returns
    -------
    dict camera name -> Unit
    """
    drawn = as_built(cell)
    out = {}
    for name, new in drawn.items():
        old = base[name]
        residual = old.true.camera_from_world @ old.calibrated.world_from_camera
        dK = old.calibrated.K - old.true.K
        cam = new.true
        calibrated = Camera(
            name, cam.K + dK, cam.width, cam.height, cam.world_from_camera @ residual
        )
        rectify = None
        if old.rectify is not None:
            K_raw, coeffs, R, K_rect = old.rectify
            rectify = (cam.K + (K_raw - old.true.K), coeffs, R, K_rect)
        out[name] = dataclasses.replace(
            old, true=cam, calibrated=calibrated, lens=new.lens, rectify=rectify
        )
    return out


def misregistration(
    cell: CellSpec, points, built: dict[str, Unit] | None = None, depths=None
) -> dict[str, np.ndarray]:
    """How far each camera's calibration places physical points from where the
    first Kinect's places them: the disagreement that fusing their views meets.

    A camera sees the true point X at pixel u through its true geometry and
    lens. A Kinect places it along the ray its calibration gives u, at the
    depth it measures: read from ``depths`` where given (the median of the
    :data:`~sim.defaults.MISREGISTRATION_WINDOW` pixels square about u: what
    it delivers, its noise averaged), else modelled from the errors its depth
    calibration left (the fixed disparity pattern included). A stereo pair
    places it where the two calibrated rays of its pixels meet (the midpoint
    of their closest approach): what it triangulates, so both of its cameras
    place it alike.

    Parameters
    ----------
    cell : CellSpec
    points : (n, 3) array
        True world points (m), in view of every camera.
    built : dict camera name -> Unit, optional
        The units (default :func:`units` of ``cell``).
    depths : dict Kinect name -> (H, W) float32, optional
        Each Kinect's delivered depth (m, NaN where none) of a capture of the
        points.

    Returns
    -------
    dict camera name -> (n,) float64
        Distances (m), in cell order; NaN where a Kinect has no depth or a
        camera does not see the point.
    """
    built = units(cell) if built is None else built
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    depths = depths or {}
    placed = {}
    for head in cell.heads:
        kin, left, right = head.camera_names()
        f = IR_FOCAL * head.kinect.projector_baseline
        placed[kin] = _kinect_placed(built[kin], pts, f, depths.get(kin))
        placed[left] = placed[right] = _triangulated(built[left], built[right], pts)
    ref = placed[cell.rgbd_cameras()[0].name]
    return {name: np.linalg.norm(placed[name] - ref, axis=1) for name in built}


def _pixels(unit: Unit, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n, 2) pixels where ``unit`` sees the world points ``pts`` through its
    true geometry and lens, NaN outside its image, and their (n,) true
    depths (m)."""
    true = unit.true
    local = transform_points(true.camera_from_world, pts)
    uv, _ = cv2.projectPoints(local, np.zeros(3), np.zeros(3), true.K, unit.lens)
    uv = uv.reshape(-1, 2)
    uv[~true.in_image(uv) | (local[:, 2] <= 0)] = np.nan
    return uv, local[:, 2]


def _rays(unit: Unit, uv: np.ndarray) -> np.ndarray:
    """(n, 3) rays (z = 1) the calibration gives the camera's pixels ``uv``,
    in its calibrated camera frame (the rectified one where it rectifies)."""
    if unit.rectify is not None:
        K_raw, coeffs, R, _ = unit.rectify
        xy = cv2.undistortPoints(uv.reshape(-1, 1, 2), K_raw, coeffs, R=R)
    else:
        xy = cv2.undistortPoints(uv.reshape(-1, 1, 2), unit.calibrated.K, unit.lens_estimate)
    xy = xy.reshape(-1, 2)
    return np.column_stack([xy, np.ones(len(xy))])


def _kinect_placed(unit: Unit, pts: np.ndarray, fb: float, depth=None) -> np.ndarray:
    """(n, 3) where a Kinect's calibration places the true points ``pts``
    (``fb``: its focal length times projector baseline, px·m; ``depth``: its
    delivered depth image, if measured)."""
    true = unit.true
    uv, z = _pixels(unit, pts)
    seen = np.isfinite(uv[:, 0])
    pix = np.where(seen[:, None], uv, 0.0)
    if depth is not None:
        h = MISREGISTRATION_WINDOW // 2
        col = np.clip(np.rint(pix[:, 0]).astype(int), h, true.width - 1 - h)
        row = np.clip(np.rint(pix[:, 1]).astype(int), h, true.height - 1 - h)
        window = np.stack(
            [depth[row + dv, col + du] for dv in range(-h, h + 1) for du in range(-h, h + 1)],
            axis=1,
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # a window without depth: NaN
            z = np.nanmedian(window, axis=1).astype(np.float64)
    else:
        d = unit.depth
        col = np.clip(np.rint(pix[:, 0]).astype(int), 0, true.width - 1)
        row = np.clip(np.rint(pix[:, 1]).astype(int), 0, true.height - 1)
        z = fb / (fb / z + d.field[row, col]) * (1.0 + d.scale) + d.offset
    z = np.where(seen, z, np.nan)
    return transform_points(unit.calibrated.world_from_camera, _rays(unit, uv) * z[:, None])


def _triangulated(left: Unit, right: Unit, pts: np.ndarray) -> np.ndarray:
    """(n, 3) where a stereo pair's calibration triangulates the true points
    ``pts``: the midpoint of the closest approach of its two cameras' rays."""
    origins, directions = [], []
    for unit in (left, right):
        pose = unit.calibrated.world_from_camera
        origins.append(pose[:3, 3])
        directions.append(_rays(unit, _pixels(unit, pts)[0]) @ pose[:3, :3].T)
    (o1, o2), (d1, d2) = origins, directions
    w = o1 - o2
    a, b, c = (d1 * d1).sum(1), (d1 * d2).sum(1), (d2 * d2).sum(1)
    d, e = d1 @ w, d2 @ w
    den = a * c - b * b
    s, t = (b * e - c * d) / den, (a * e - b * d) / den
    return 0.5 * (o1 + s[:, None] * d1 + o2 + t[:, None] * d2)

"""Pinhole cameras and rigid poses (paper §III-B: the calibrated sensor heads).

Frames follow OpenCV: x right, y down, z forward. A pose is a 4×4 float64
matrix named ``a_from_b`` that maps coordinates in frame ``b`` to frame ``a``.
Pixel centres lie at integer coordinates, so an image of width ``W`` spans
``u`` in ``[-0.5, W - 0.5]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
from numba import njit, prange

import texrel.jit  # noqa: F401  (numba's threading layer)
from texrel.defaults import ROTATION_TOL
from texrel.errors import TexrelError

__all__ = [
    "Camera",
    "as_pose",
    "frozen",
    "invert_pose",
    "look_at",
    "remap",
    "transform_points",
    "undistort",
]


def frozen(a: np.ndarray) -> np.ndarray:
    """A read-only copy of ``a``: later changes to the caller's array do not leak in."""
    out = np.array(a, copy=True)
    out.setflags(write=False)
    return out


def as_pose(T, name: str = "pose") -> np.ndarray:
    """Validate a rigid transform and return it as a read-only array.

    Parameters
    ----------
    T : array_like, (4, 4)
        Homogeneous transform with a rotation block that is orthonormal with
        determinant +1 and a bottom row ``[0, 0, 0, 1]``.
    name : str
        Name used in the error message.

    Returns
    -------
    (4, 4) float64 ndarray, read-only.
    """
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        raise TexrelError(f"{name}: expected a 4x4 matrix, got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise TexrelError(f"{name}: contains non-finite values")
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=ROTATION_TOL):
        raise TexrelError(f"{name}: bottom row must be [0, 0, 0, 1], got {T[3].tolist()}")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=ROTATION_TOL):
        raise TexrelError(f"{name}: rotation is not orthonormal")
    if np.linalg.det(R) < 0:
        raise TexrelError(f"{name}: rotation has determinant -1 (a reflection)")
    return frozen(T)


def invert_pose(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform, (4, 4) float64 -> (4, 4) float64."""
    R, t = T[:3, :3], T[:3, 3]
    inv = np.eye(4)
    inv[:3, :3] = R.T
    inv[:3, 3] = -R.T @ t
    return inv


def transform_points(T: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Apply a rigid transform to points.

    Parameters
    ----------
    T : (4, 4) float64
    pts : (..., 3) float

    Returns
    -------
    (..., 3) float64
    """
    pts = np.asarray(pts, dtype=np.float64)
    return pts @ T[:3, :3].T + T[:3, 3]


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """``world_from_camera`` of an OpenCV camera at ``eye`` looking at ``target``.

    The camera's y axis (image down) points as far away from ``up`` as the
    viewing direction allows, so the image is upright.

    Parameters
    ----------
    eye, target, up : (3,) float, world frame (metres).

    Returns
    -------
    (4, 4) float64
    """
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    z = target - eye
    norm = np.linalg.norm(z)
    if norm == 0:
        raise TexrelError("look_at: eye and target coincide")
    z /= norm
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        # Looking straight along `up`: any image x axis perpendicular to z works.
        x = np.cross(z, [0.0, 1.0, 0.0] if abs(z[1]) < 0.9 else [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T


@lru_cache(maxsize=64)
def _pixel_rays(K: bytes, R: bytes, width: int, height: int, dtype: str) -> np.ndarray:
    """(H, W, 3) directions ``R @ K^-1 (u, v, 1)`` of the pixel centres (the
    one cache of pixel rays: every renderer, sensor model and back-projection
    reads it through :meth:`Camera.rays`)."""
    T = np.eye(4)
    T[:3, :3] = np.frombuffer(R).reshape(3, 3)
    cam = Camera("rays", np.frombuffer(K).reshape(3, 3), width, height, T)
    grid = cam.pixel_grid().reshape(-1, 2)
    rays = cam.lift(grid, np.ones(len(grid))).reshape(height, width, 3).astype(dtype)
    rays.setflags(write=False)
    return rays


@njit(cache=True, nogil=True, parallel=True)
def _lift_rays(origin, rays, depth):
    """(H, W, 3) points origin + rays · depth: one pass over the rows in
    parallel, none of numpy's (H, W, 3) temporaries (the same float64
    operations, so the same values)."""
    h, w = depth.shape
    out = np.empty((h, w, 3))
    for i in prange(h):
        for j in range(w):
            z = np.float64(depth[i, j])
            for k in range(3):
                out[i, j, k] = origin[k] + rays[i, j, k] * z
    return out


@lru_cache(maxsize=32)
def _undistort_maps(K: bytes, coeffs: bytes, width: int, height: int):
    K_ = np.frombuffer(K).reshape(3, 3)
    d = np.frombuffer(coeffs)
    return cv2.initUndistortRectifyMap(K_, d, None, K_, (width, height), cv2.CV_32FC1)


def remap(image: np.ndarray, map_x: np.ndarray, map_y: np.ndarray, nearest: bool) -> np.ndarray:
    """``image`` (H, W[, C]) resampled at (``map_x``, ``map_y``) with ``cv2.remap``.

    Linear interpolation, or nearest neighbour (``nearest``) for depth, masks
    and labels; samples outside the image get 0 (NaN for float images with
    ``nearest``). Same dtype and shape as ``image`` (bool and int32 too).
    """
    if image.dtype == np.bool_:
        return remap(image.view(np.uint8), map_x, map_y, True).view(np.bool_)
    mode = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
    fill = np.nan if image.dtype.kind == "f" and nearest else 0
    src = image.astype(np.float32) if image.dtype == np.int32 else image
    out = cv2.remap(src, map_x, map_y, mode, borderMode=cv2.BORDER_CONSTANT, borderValue=fill)
    return out.astype(image.dtype)


def undistort(image: np.ndarray, K: np.ndarray, coeffs, nearest: bool = False) -> np.ndarray:
    """The ideal pinhole image of ``image`` (H, W[, C]), taken through a lens
    with OpenCV's Brown–Conrady coefficients ``coeffs`` (k1, k2, p1, p2[, k3]);
    interpolation as :func:`remap`."""
    h, w = image.shape[:2]
    d = np.asarray(coeffs, np.float64)
    mx, my = _undistort_maps(np.asarray(K, np.float64).tobytes(), d.tobytes(), w, h)
    return remap(image, mx, my, nearest)


@dataclass(frozen=True, eq=False)
class Camera:
    """A calibrated pinhole camera.

    Attributes
    ----------
    name : str
        Sensor name, unique in a cell (e.g. ``cam_a``, ``front_left``).
    K : (3, 3) float64
        Intrinsics ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` in pixels.
    width, height : int
        Image size in pixels.
    world_from_camera : (4, 4) float64
        Pose of the OpenCV camera frame in the world.
    """

    name: str
    K: np.ndarray
    width: int
    height: int
    world_from_camera: np.ndarray

    def __post_init__(self):
        K = np.asarray(self.K, dtype=np.float64)
        where = f"camera {self.name!r}"
        if K.shape != (3, 3):
            raise TexrelError(f"{where}: K must be 3x3, got shape {K.shape}")
        if not np.all(np.isfinite(K)):
            raise TexrelError(f"{where}: K contains non-finite values")
        if K[0, 0] <= 0 or K[1, 1] <= 0:
            raise TexrelError(f"{where}: focal lengths must be > 0, got {K[0, 0]}, {K[1, 1]}")
        if not np.allclose(K[2], [0.0, 0.0, 1.0]) or K[1, 0] != 0:
            raise TexrelError(f"{where}: K must be upper triangular with K[2] = [0, 0, 1]")
        for label, n in (("width", self.width), ("height", self.height)):
            if isinstance(n, bool) or not isinstance(n, int | np.integer) or n <= 0:
                raise TexrelError(f"{where}: {label} must be a positive integer, got {n!r}")
        object.__setattr__(self, "K", frozen(K))
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))
        object.__setattr__(
            self,
            "world_from_camera",
            as_pose(self.world_from_camera, f"{where}: world_from_camera"),
        )

    @property
    def camera_from_world(self) -> np.ndarray:
        """(4, 4) float64, the inverse of ``world_from_camera``."""
        return invert_pose(self.world_from_camera)

    @property
    def centre(self) -> np.ndarray:
        """(3,) float64, optical centre in the world frame."""
        return self.world_from_camera[:3, 3].copy()

    @property
    def axis(self) -> np.ndarray:
        """(3,) float64, unit optical axis (camera +z) in the world frame."""
        return self.world_from_camera[:3, 2].copy()

    def project(self, points_world) -> tuple[np.ndarray, np.ndarray]:
        """Project world points into the image.

        Parameters
        ----------
        points_world : (n, 3) float
            Points in the world frame (metres).

        Returns
        -------
        uv : (n, 2) float64
            Pixel coordinates (NaN for points with z <= 0).
        z : (n,) float64
            Planar depth along the optical axis (metres).
        """
        pts = transform_points(self.camera_from_world, np.asarray(points_world).reshape(-1, 3))
        z = pts[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uvw = pts @ self.K.T
            uv = uvw[:, :2] / uvw[:, 2:3]
        uv[z <= 0] = np.nan
        return uv, z

    def in_image(self, uv: np.ndarray) -> np.ndarray:
        """(n,) bool: pixel coordinates ``uv`` (n, 2) that fall inside the image."""
        u, v = uv[:, 0], uv[:, 1]
        with np.errstate(invalid="ignore"):
            return (u >= -0.5) & (u <= self.width - 0.5) & (v >= -0.5) & (v <= self.height - 0.5)

    def lift(self, uv, z) -> np.ndarray:
        """Inverse of :meth:`project`: pixels with planar depth to world points.

        Parameters
        ----------
        uv : (n, 2) float
            Pixel coordinates.
        z : (n,) float
            Planar depth (metres).

        Returns
        -------
        (n, 3) float64 world points.
        """
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        z = np.asarray(z, dtype=np.float64).reshape(-1)
        fx, fy, cx, cy, s = self.K[0, 0], self.K[1, 1], self.K[0, 2], self.K[1, 2], self.K[0, 1]
        y = (uv[:, 1] - cy) / fy
        x = (uv[:, 0] - cx - s * y) / fx
        pts_cam = np.column_stack([x * z, y * z, z])
        return transform_points(self.world_from_camera, pts_cam)

    def pixel_grid(self) -> np.ndarray:
        """(H, W, 2) float64 coordinates (u, v) of every pixel centre."""
        u, v = np.meshgrid(np.arange(self.width, dtype=np.float64), np.arange(self.height))
        return np.stack([u, v], axis=-1)

    def backproject(self, depth) -> np.ndarray:
        """Lift a planar depth image to world points.

        Parameters
        ----------
        depth : (H, W) float
            Planar depth z in metres, NaN where invalid.

        Returns
        -------
        (H, W, 3) float64
            World coordinates of every pixel centre, NaN where depth is NaN.
        """
        depth = np.asarray(depth)
        if depth.dtype not in (np.float32, np.float64):
            depth = depth.astype(np.float64)
        if depth.shape != (self.height, self.width):
            raise TexrelError(
                f"camera {self.name!r}: depth shape {depth.shape} does not match "
                f"{(self.height, self.width)}"
            )
        return _lift_rays(self.world_from_camera[:3, 3], self.rays(), depth)

    def rays(self, frame: str = "world", dtype=np.float64) -> np.ndarray:
        """(H, W, 3) directions of the pixel centres with camera-frame z = 1 (a
        hit at ray parameter t lies at planar depth t), in the world frame or,
        with ``frame="camera"``, the camera's; cached per dtype, read-only."""
        if frame not in ("world", "camera"):
            raise TexrelError(f"rays: frame must be world or camera, got {frame!r}")
        R = self.world_from_camera[:3, :3] if frame == "world" else np.eye(3)
        key = (self.K.tobytes(), R.tobytes(), self.width, self.height, np.dtype(dtype).str)
        return _pixel_rays(*key)

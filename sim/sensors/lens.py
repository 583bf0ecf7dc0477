"""A camera's lens: Brown–Conrady distortion and natural vignetting.

Renderers image an ideal pinhole. A real lens bends rays: pixel (u, v) of the
delivered image sees the ideal pixel that OpenCV's distortion model maps onto
it, so the delivered image is the ideal one resampled at the *undistorted*
positions of its own pixels (``cv2.undistortPoints`` iterated to convergence, the inverse of
OpenCV's model to its tolerance). texrel undoes it with OpenCV's own forward
model (``cv2.initUndistortRectifyMap``) from the coefficients the dataset
records. Natural vignetting dims each pixel by cos⁴ of its ray's angle to the
optical axis (the cos⁴ law of an ideal thin lens).
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from texrel.camera import remap

__all__ = ["distort", "lens_maps", "vignetting"]


@lru_cache(maxsize=32)
def _maps(K: bytes, coeffs: bytes, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    K_ = np.frombuffer(K).reshape(3, 3)
    d = np.frombuffer(coeffs)
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    pts = np.stack([u.ravel(), v.ravel()], axis=1)[:, None, :]
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-10)
    ideal = cv2.undistortPoints(pts, K_, d, None, None, K_, criteria).reshape(height, width, 2)
    mx, my = ideal[..., 0].astype(np.float32), ideal[..., 1].astype(np.float32)
    mx.setflags(write=False)
    my.setflags(write=False)
    return mx, my


def lens_maps(K: np.ndarray, coeffs: np.ndarray, width: int, height: int):
    """For each delivered pixel, the ideal pixel it sees.

    Parameters
    ----------
    K : (3, 3) intrinsics; coeffs : (5,) k1, k2, p1, p2, k3.
    width, height : int

    Returns
    -------
    map_x, map_y : (H, W) float32, for ``cv2.remap``; None when the lens has
    no distortion.
    """
    coeffs = np.asarray(coeffs, np.float64)
    if not coeffs.any():
        return None
    return _maps(np.asarray(K, np.float64).tobytes(), coeffs.tobytes(), width, height)


def distort(image: np.ndarray, maps, nearest: bool = False) -> np.ndarray:
    """``image`` (H, W[, C]) as the lens delivers it (``maps`` from
    :func:`lens_maps`; None leaves it as it is): linear interpolation for
    radiance, nearest neighbour for depth, normals and labels
    (:func:`texrel.camera.remap`)."""
    return image if maps is None else remap(image, maps[0], maps[1], nearest)


@lru_cache(maxsize=32)
def _vignetting(K: bytes, width: int, height: int) -> np.ndarray:
    K_ = np.frombuffer(K).reshape(3, 3)
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    x, y = (u - K_[0, 2]) / K_[0, 0], (v - K_[1, 2]) / K_[1, 1]
    out = (1.0 / (1.0 + x * x + y * y) ** 2).astype(np.float32)  # cos⁴ of the ray angle
    out.setflags(write=False)
    return out


def vignetting(K: np.ndarray, width: int, height: int) -> np.ndarray:
    """(H, W) float32 cos⁴ fall-off of an ideal thin lens of intrinsics ``K``."""
    return _vignetting(np.asarray(K, np.float64).tobytes(), width, height)

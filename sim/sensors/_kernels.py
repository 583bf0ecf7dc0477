"""Per-pixel kernel of the colour response, compiled with numba."""

from __future__ import annotations

import numpy as np
from numba import njit, prange

import texrel.jit  # noqa: F401  (numba's threading layer)

__all__ = ["record"]


@njit(parallel=True, cache=True, fastmath=True)
def record(rgb, matrix, exposure, full_well, read_noise, noise, srgb_lut):
    """Linear radiance to 8-bit sRGB through a camera.

    Parameters
    ----------
    rgb : (N, 3) float32 linear radiance.
    matrix : (3, 3) float32 colour mixing with white-balance gains folded in.
    exposure : float, gain chosen by auto exposure.
    full_well, read_noise : float, electrons.
    noise : (N, 3) float32 standard normal draws.
    srgb_lut : (L,) uint8 sRGB code of signal k / (L - 1).

    Returns
    -------
    (N, 3) uint8

    Shot and read noise are one Gaussian of variance e + read² (the usual
    approximation of Poisson shot noise, exact in mean and variance).
    """
    n = len(rgb)
    top = len(srgb_lut) - 1
    out = np.empty((n, 3), np.uint8)
    for i in prange(n):
        for c in range(3):
            v = matrix[c, 0] * rgb[i, 0] + matrix[c, 1] * rgb[i, 1] + matrix[c, 2] * rgb[i, 2]
            e = min(max(v * exposure, 0.0) * full_well, full_well)
            e += np.sqrt(e + read_noise * read_noise) * noise[i, c]
            s = min(max(e / full_well, 0.0), 1.0)
            out[i, c] = srgb_lut[int(s * top + 0.5)]
    return out


@njit(parallel=True, cache=True, fastmath=True)
def surface_angle(normals, rays):
    """(H, W) angle (rad) between camera-frame normals and the rays back to the camera."""
    h, w = normals.shape[:2]
    out = np.empty((h, w), np.float32)
    for i in prange(h):
        for j in range(w):
            rx, ry, rz = rays[i, j, 0], rays[i, j, 1], rays[i, j, 2]
            c = -(normals[i, j, 0] * rx + normals[i, j, 1] * ry + normals[i, j, 2] * rz)
            c /= np.sqrt(rx * rx + ry * ry + rz * rz)
            out[i, j] = np.arccos(min(max(c, 0.0), 1.0))
    return out


@njit(parallel=True, cache=True, fastmath=True)
def kinect(
    depth,
    theta,
    valid,
    dv,
    du,
    axial,
    u,
    others,
    wrong,
    fb,
    near,
    far,
    step,
    grazing,
    loss,
    corrupt,
    corrupt_std,
):
    """Fused Kinect model per pixel (see sim.sensors.kinect for the physics).

    Parameters
    ----------
    depth, theta : (H, W) float32 clean depth (m) and surface angle (rad).
    valid : (H, W) bool, pixels the sensor can measure at all.
    dv, du, axial, wrong : (H, W) float32 standard normal draws (lateral
        offsets, axial noise, corruption error); u : (H, W) float32 uniform field.
    others : (H, W) int, other projectors lighting each pixel.
    fb : focal length × projector baseline (px·m); near, far : range (m);
    step : disparity quantum (px); grazing : steepest measurable angle (rad);
    loss, corrupt : interference probabilities; corrupt_std : px.

    Returns
    -------
    (H, W) float32 depth, NaN where none.
    """
    h, w = depth.shape
    out = np.full((h, w), np.nan, np.float32)
    root12 = np.sqrt(12.0)
    for i in prange(h):
        for j in range(w):
            t0 = min(theta[i, j], grazing)
            sl = 0.8 + 0.035 * t0 / (np.pi / 2 - t0)
            r = min(max(i + int(np.rint(dv[i, j] * sl)), 0), h - 1)
            c = min(max(j + int(np.rint(du[i, j] * sl)), 0), w - 1)
            if not valid[r, c]:
                continue
            z = depth[r, c]
            th = min(theta[r, c], grazing)
            sigma = (
                0.0012
                + 0.0019 * (z - 0.4) ** 2
                + 0.0001 / np.sqrt(z) * th * th / (np.pi / 2 - th) ** 2
            )
            quant = z * z / fb * step / root12
            sz = np.sqrt(max(sigma * sigma - quant * quant, 0.0))
            d = fb / z + axial[i, j] * sz * fb / (z * z)
            if others[r, c] > 0:
                if u[i, j] < loss:
                    continue
                if u[i, j] < loss + corrupt:
                    d += wrong[i, j] * corrupt_std
            q = np.rint(d / step) * step
            if q <= 0:
                continue
            zq = fb / q
            if near <= zq <= far:
                out[i, j] = zq
    return out


@njit(parallel=True, cache=True, fastmath=True)
def in_view(pts, n, camera_from_world, centres, K, width, height):
    """(m, k) bool: points inside each projector's field of view and facing it.

    Parameters
    ----------
    pts, n : (k, 3) float32 world points and normals.
    camera_from_world : (m, 4, 4) float64 projector poses; centres : (m, 3)
        their positions; K : (3, 3) intrinsics; width, height : field of view (px).
    """
    m, k = len(camera_from_world), len(pts)
    out = np.zeros((m, k), np.bool_)
    for q in range(m):
        T = camera_from_world[q]
        for i in prange(k):
            x = T[0, 0] * pts[i, 0] + T[0, 1] * pts[i, 1] + T[0, 2] * pts[i, 2] + T[0, 3]
            y = T[1, 0] * pts[i, 0] + T[1, 1] * pts[i, 1] + T[1, 2] * pts[i, 2] + T[1, 3]
            z = T[2, 0] * pts[i, 0] + T[2, 1] * pts[i, 1] + T[2, 2] * pts[i, 2] + T[2, 3]
            if z <= 0:
                continue
            u = (K[0, 0] * x + K[0, 1] * y) / z + K[0, 2]
            v = K[1, 1] * y / z + K[1, 2]
            if u < -0.5 or u > width - 0.5 or v < -0.5 or v > height - 0.5:
                continue
            facing = 0.0
            for c in range(3):
                facing += n[i, c] * (centres[q, c] - pts[i, c])
            out[q, i] = facing > 0
    return out

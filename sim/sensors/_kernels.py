"""Per-pixel kernels of the sensor models, compiled with numba."""

from __future__ import annotations

import numpy as np
from numba import njit, prange

import texrel.jit  # noqa: F401  (numba's threading layer)

__all__ = [
    "channel_means",
    "develop",
    "gather_columns",
    "in_view",
    "ir_mean",
    "pattern_ratio",
    "raw_signal",
    "structured_light",
    "surface_angle",
    "warp_columns",
]


@njit(parallel=True, nogil=True, cache=True, fastmath=True)
def raw_signal(rgb, mixing, electrons, gain, full_well, read_noise, noise, bayer, top):
    """Linear radiance to raw ADC codes through a sensor.

    Parameters
    ----------
    rgb : (H, W, 3) float32 linear radiance at the sensor.
    mixing : (3, 3) float32 colour crosstalk of the filters.
    electrons : float, photo-electrons per unit radiance over the exposure.
    gain : float, analogue gain applied before the ADC.
    full_well, read_noise : float, electrons.
    noise : (H, W, 3) float32 standard normal draws.
    bayer : bool, sample one channel per pixel (RGGB) instead of all three.
    top : int, the ADC's largest code.

    Returns
    -------
    (H, W, 3) uint16 codes (with ``bayer``, only each pixel's own channel is
    filled, the others are 0).

    Shot and read noise are one Gaussian of variance e + read² (the usual
    approximation of Poisson shot noise, exact in mean and variance).
    """
    h, w = rgb.shape[:2]
    out = np.zeros((h, w, 3), np.uint16)
    for i in prange(h):
        for j in range(w):
            for c in range(3):
                if bayer and c != (i % 2) + (j % 2):
                    continue
                v = mixing[c, 0] * rgb[i, j, 0] + mixing[c, 1] * rgb[i, j, 1]
                v += mixing[c, 2] * rgb[i, j, 2]
                e = min(max(v * electrons, 0.0), full_well)
                e += np.sqrt(e + read_noise * read_noise) * noise[i, j, c]
                s = min(max(gain * e / full_well, 0.0), 1.0)
                out[i, j, c] = np.uint16(s * top + 0.5)
    return out


@njit(nogil=True, cache=True)
def channel_means(rgb):
    """(3,) float64 mean of each channel of ``rgb`` (H, W, 3) float32, summed
    pixel by pixel in row-major order: numpy's
    ``rgb.reshape(-1, 3).mean(axis=0, dtype=np.float64)`` to the bit."""
    h, w = rgb.shape[:2]
    s0, s1, s2 = 0.0, 0.0, 0.0
    for i in range(h):
        for j in range(w):
            s0 += rgb[i, j, 0]
            s1 += rgb[i, j, 1]
            s2 += rgb[i, j, 2]
    n = h * w
    return np.array([s0 / n, s1 / n, s2 / n])


@njit(parallel=True, nogil=True, cache=True, fastmath=True)
def develop(raw, gains, matrix, top, srgb_lut):
    """Raw codes (H, W, 3) to 8-bit sRGB as an image processor does:
    white-balance ``gains`` (3,), the camera-to-sRGB ``matrix`` (3, 3), then
    the sRGB curve through ``srgb_lut`` (L,) uint8 of signal k / (L - 1)."""
    h, w = raw.shape[:2]
    last = len(srgb_lut) - 1
    out = np.empty((h, w, 3), np.uint8)
    for i in prange(h):
        for j in range(w):
            r = raw[i, j, 0] * gains[0] / top
            g = raw[i, j, 1] * gains[1] / top
            b = raw[i, j, 2] * gains[2] / top
            for c in range(3):
                s = matrix[c, 0] * r + matrix[c, 1] * g + matrix[c, 2] * b
                s = min(max(s, 0.0), 1.0)
                out[i, j, c] = srgb_lut[int(s * last + 0.5)]
    return out


@njit(parallel=True, nogil=True, cache=True, fastmath=True)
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


@njit(parallel=True, nogil=True, cache=True)  # no fastmath: it tests for NaN
def ir_mean(depth, normals, rays, albedo, specular, proj_x, cam_x, gain, shininess):
    """(H, W) float32 mean IR return of each pixel's dot (10-bit units).

    Landau's model: gain · albedo · cos θp / r² with r (mm) and θp from the
    projector, plus a Blinn-Phong specular lobe between projector and IR
    camera; the projector and IR camera sit at ``proj_x`` and ``cam_x`` (m)
    on the colour camera's x axis. 0 where there is no surface.
    """
    h, w = depth.shape
    out = np.zeros((h, w), np.float32)
    for i in prange(h):
        for j in range(w):
            z = depth[i, j]
            if not z > 0:
                continue
            x, y = rays[i, j, 0] * z, rays[i, j, 1] * z
            nx, ny, nz = normals[i, j, 0], normals[i, j, 1], normals[i, j, 2]
            px, py, pz = proj_x - x, -y, -z
            rp = np.sqrt(px * px + py * py + pz * pz)
            cos_p = (nx * px + ny * py + nz * pz) / rp
            if cos_p <= 0:
                continue
            lobe = 0.0
            if specular[i, j] > 0:  # (the lobe's power is most of the cost)
                cx, cy, cz = cam_x - x, -y, -z
                rc = np.sqrt(cx * cx + cy * cy + cz * cz)
                hx, hy, hz = px / rp + cx / rc, py / rp + cy / rc, pz / rp + cz / rc
                hn = np.sqrt(hx * hx + hy * hy + hz * hz)
                cos_h = max((nx * hx + ny * hy + nz * hz) / hn, 0.0)
                lobe = specular[i, j] * (shininess + 8.0) / 8.0 * cos_h**shininess
            r_mm = rp * 1000.0
            out[i, j] = gain * cos_p / (r_mm * r_mm) * (albedo[i, j] + lobe)
    return out


@njit(parallel=True, nogil=True, cache=True)  # no fastmath: it tests for NaN
def warp_columns(depth, k, jump):
    """Forward warp along rows between two cameras offset along x.

    A pixel (i, u) at depth z lands at column u + k / z; each source pixel
    covers the span up to where its right neighbour lands when both lie on
    one surface (depths within ``jump`` relative), else one pixel; the
    nearest surface wins. Returns (H, W) int32: the source column of each
    target pixel, -1 where none lands.
    """
    h, w = depth.shape
    src = np.full((h, w), -1, np.int32)
    for i in prange(h):
        zbuf = np.full(w, np.inf, np.float32)
        for u in range(w):
            z = depth[i, u]
            if not z > 0:
                continue
            x0 = u + k / z
            x1 = x0 + 1.0
            if u + 1 < w:
                zn = depth[i, u + 1]
                if zn > 0 and abs(zn - z) < jump * z:
                    x1 = u + 1 + k / zn
            lo = int(np.ceil(x0 - 0.5))
            hi = max(int(np.ceil(x1 - 0.5)) - 1, lo)
            for t in range(max(lo, 0), min(hi, w - 1) + 1):
                if z < zbuf[t]:
                    zbuf[t] = z
                    src[i, t] = u
    return src


@njit(parallel=True, nogil=True, cache=True)
def gather_columns(field, src, fill):
    """(H, W) field[i, src[i, j]], ``fill`` where src < 0."""
    h, w = src.shape
    out = np.empty((h, w), field.dtype)
    for i in prange(h):
        for j in range(w):
            out[i, j] = field[i, src[i, j]] if src[i, j] >= 0 else fill
    return out


@njit(parallel=True, nogil=True, cache=True, fastmath=True)
def row_stats(depth, ok, weight, fb, half):
    """(H, W, 4) float64: over the ``2 half + 1`` pixels of each pixel's row
    around it (clipped to the image), the smallest and largest disparity
    ``fb / depth`` of the detected pixels (``ok``; +inf and -inf where there
    are none), the sum of their ``weight`` and of their weighted disparity."""
    h, w = depth.shape
    row = np.empty((h, w, 4))
    for i in prange(h):
        for j in range(w):
            lo, hi, sw, sd = np.inf, -np.inf, 0.0, 0.0
            for t in range(max(j - half, 0), min(j + half, w - 1) + 1):
                if ok[i, t]:
                    d = fb / depth[i, t]
                    lo, hi = min(lo, d), max(hi, d)
                    sw += weight[i, t]
                    sd += weight[i, t] * fb / depth[i, t]
            row[i, j, 0], row[i, j, 1], row[i, j, 2], row[i, j, 3] = lo, hi, sw, sd
    return row


@njit(cache=True, fastmath=True, inline="always")
def window_stats(row, r, c, half):
    """The statistics of :func:`row_stats` over the whole window of half side
    ``half`` around pixel (r, c) (clipped to the image): four float64."""
    lo, hi, sw, sd = np.inf, -np.inf, 0.0, 0.0
    for t in range(max(r - half, 0), min(r + half, len(row) - 1) + 1):
        lo, hi = min(lo, row[t, c, 0]), max(hi, row[t, c, 1])
        sw += row[t, c, 2]
        sd += row[t, c, 3]
    return lo, hi, sw, sd


@njit(parallel=True, nogil=True, cache=True, fastmath=True)
def structured_light(
    depth,
    theta,
    ok,
    weight,
    ratio,
    field,
    dv,
    du,
    u,
    wrong,
    distortion,
    scale,
    offset,
    half,
    fb,
    near,
    far,
    step,
    grazing,
    edge,
    jump,
    axial,
    loss,
    corrupt,
    corrupt_std,
    out_step,
):
    """Kinect depth from a correlation window, per pixel of the IR camera.

    Parameters
    ----------
    depth, theta : (H, W) float32 clean depth (m) and surface angle (rad).
    ok : (H, W) bool, pixels whose dot the camera detects on a measurable surface.
    weight : (H, W) float32, each dot's IR intensity (its weight in the match).
    ratio : (H, W) float32, the other projectors' brightness over the own one.
    field : (H, W) float32 unit-variance disparity noise (correlated over the
        window, or i.i.d.); dv, du, wrong : (H, W) float32 standard normal
        draws (lateral offsets, corruption error); u : (H, W) float32 uniform field.
    distortion : (H, W) float32 disparity distortion (px); scale, offset: the
        unit's depth-scale and offset errors.
    half : int, half the window side (0: the pixel alone).
    fb : focal length × projector baseline (px·m); near, far : range (m);
    step : disparity quantum (px); grazing : steepest measurable angle (rad);
    edge : disparity split (px) beyond which a window holds two surfaces;
    jump : relative depth step between neighbours that ends a surface;
    axial : the axial deviation over depth squared (σz = axial·z², m⁻¹);
    loss, corrupt : interference probabilities at equal brightness;
    corrupt_std : px; out_step : depth output step (m).

    Returns
    -------
    (H, W) float32 depth, NaN where none.

    The window's disparity is the intensity-weighted mean of its detected
    dots (exact on a plane, whose disparity is affine in the image); where
    its dots split into two groups more than ``edge`` apart, the match locks
    onto the group holding more of the light, so edges are ragged, not mixed.
    """
    h, w = depth.shape
    out = np.full((h, w), np.nan, np.float32)
    root12 = np.sqrt(12.0)
    row = row_stats(depth, ok, weight, fb, half)
    for i in prange(h):
        for j in range(w):
            t0 = min(theta[i, j], grazing)
            sl = 0.8 + 0.035 * t0 / (np.pi / 2 - t0)
            oi, oj = int(np.rint(dv[i, j] * sl)), int(np.rint(du[i, j] * sl))
            r, c = min(max(i + oi, 0), h - 1), min(max(j + oj, 0), w - 1)
            # the offset moves edges only: on one continuous surface the
            # window's shift is a disparity error, which ``field`` holds
            if ok[i, j] and ok[r, c] and abs(depth[r, c] - depth[i, j]) < jump * depth[i, j]:
                oi, oj = 0, 0
            r, c = min(max(i + oi, 0), h - 1), min(max(j + oj, 0), w - 1)
            if not ok[r, c]:
                continue
            lo, hi, sw, sd = window_stats(row, r, c, half)
            d = sd / sw
            # the two groups' means lie within the window's disparity range:
            # only a wider range can split them by more than ``edge``
            if half > 0 and hi - lo > edge - 1e-6:
                wl, dl, wh, dh = 0.0, 0.0, 0.0, 0.0
                for a in range(max(r - half, 0), min(r + half, h - 1) + 1):
                    for b in range(max(c - half, 0), min(c + half, w - 1) + 1):
                        if ok[a, b]:
                            dk = fb / depth[a, b]
                            if dk < d:
                                wl += weight[a, b]
                                dl += weight[a, b] * dk
                            else:
                                wh += weight[a, b]
                                dh += weight[a, b] * dk
                if wl > 0 and wh > 0 and dh / wh - dl / wl > edge:
                    d = dl / wl if wl > wh else dh / wh
            z = fb / d
            sigma = axial * z * z
            quant = z * z / fb * step / root12
            sz = np.sqrt(max(sigma * sigma - quant * quant, 0.0))
            d += field[r, c] * sz * fb / (z * z) + distortion[r, c]
            p = ratio[r, c]
            if p > 0:
                if u[i, j] < loss * p:
                    continue
                if u[i, j] < (loss + corrupt) * p:
                    d += wrong[i, j] * corrupt_std
            q = np.rint(d / step) * step
            if q <= 0:
                continue
            zq = fb / q * (1.0 + scale) + offset
            zq = np.rint(zq / out_step) * out_step
            if near <= zq <= far:
                out[i, j] = zq
    return out


@njit(parallel=True, nogil=True, cache=True, fastmath=True)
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


@njit(parallel=True, nogil=True, cache=True)
def pattern_ratio(rays, depth, normals, world_from_camera, reach, centres, own):
    """(H, W) float32: the other projectors' cos θ / r² at each pixel's surface
    point over the own projector's; 0 where the own one gives none or
    nothing is hit.

    Parameters
    ----------
    rays : (H, W, 3) float32 camera-frame pixel rays (z = 1).
    depth : (H, W) float32 planar depth, NaN where nothing is hit.
    normals : (H, W, 3) float32 camera-frame normals.
    world_from_camera : (4, 4) float64 camera pose.
    reach : (m, H, W) bool, which projectors light each pixel's point.
    centres : (m, 3) float64 projector positions, world; own : int, the unit's own.
    """
    h, w = depth.shape
    R, t = world_from_camera[:3, :3], world_from_camera[:3, 3]
    out = np.zeros((h, w), np.float32)
    for i in prange(h):
        for j in range(w):
            d = depth[i, j]
            if not np.isfinite(d):
                continue
            lx = np.float32(rays[i, j, 0] * d)
            ly = np.float32(rays[i, j, 1] * d)
            lz = np.float32(rays[i, j, 2] * d)
            nx, ny, nz = normals[i, j, 0], normals[i, j, 1], normals[i, j, 2]
            px = R[0, 0] * lx + R[0, 1] * ly + R[0, 2] * lz + t[0]
            py = R[1, 0] * lx + R[1, 1] * ly + R[1, 2] * lz + t[1]
            pz = R[2, 0] * lx + R[2, 1] * ly + R[2, 2] * lz + t[2]
            wx = R[0, 0] * nx + R[0, 1] * ny + R[0, 2] * nz
            wy = R[1, 0] * nx + R[1, 1] * ny + R[1, 2] * nz
            wz = R[2, 0] * nx + R[2, 1] * ny + R[2, 2] * nz
            mine, total = 0.0, 0.0
            for q in range(len(centres)):
                if not reach[q, i, j]:
                    continue
                tx, ty, tz = centres[q, 0] - px, centres[q, 1] - py, centres[q, 2] - pz
                r2 = tx * tx + ty * ty + tz * tz
                bright = max(tx * wx + ty * wy + tz * wz, 0.0) / (r2 * np.sqrt(r2))
                total += bright
                if q == own:
                    mine = bright
            if mine > 0:
                out[i, j] = (total - mine) / mine
    return out

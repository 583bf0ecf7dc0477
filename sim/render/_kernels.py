"""Fused per-pixel kernels of the raycast backend, compiled with numba.

Shading a 640×480 view in plain numpy takes dozens of full-image temporaries;
these loops do the same arithmetic in one pass per pixel on all cores.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

import texrel.jit  # noqa: F401  (numba's threading layer)

__all__ = ["may_be_shadowed", "scatter", "shade", "shadow_rays", "surface", "table_hits"]


@njit(parallel=True, cache=True, fastmath=True)
def surface(centre, dirs, table_px, t_table, table_id, rest_px, t_rest, gid_rest, n_rest):
    """Gather the hits of a view: points, camera-facing normals, view vectors.

    Parameters
    ----------
    centre : (3,) float32 camera centre; dirs : (N, 3) float32 ray directions.
    table_px : (a,) int64 pixels on the open table top, at ``t_table`` (N,)
        float32; table_id : part id of the table.
    rest_px : (b,) int64 pixels hit by the general cast, with hit parameters
        ``t_rest`` (b,), part ids ``gid_rest`` (b,) and normals ``n_rest`` (b, 3).

    Returns
    -------
    pts, n, view : (a + b, 3) float32 (view: from the surface to the camera)
    part : (a + b,) int64; t : (a + b,) float32; pixel : (a + b,) int64
    """
    a, b = len(table_px), len(rest_px)
    pts = np.empty((a + b, 3), np.float32)
    n = np.empty((a + b, 3), np.float32)
    view = np.empty((a + b, 3), np.float32)
    part = np.empty(a + b, np.int64)
    t = np.empty(a + b, np.float32)
    pixel = np.empty(a + b, np.int64)
    for i in prange(a + b):
        if i < a:
            r = table_px[i]
            ti, g, nx, ny, nz = t_table[r], table_id, 0.0, 0.0, 1.0
        else:
            j = i - a
            r = rest_px[j]
            ti, g, nx, ny, nz = t_rest[j], gid_rest[j], n_rest[j, 0], n_rest[j, 1], n_rest[j, 2]
        pixel[i], part[i], t[i] = r, g, ti
        vx, vy, vz = -dirs[r, 0] * ti, -dirs[r, 1] * ti, -dirs[r, 2] * ti
        view[i, 0], view[i, 1], view[i, 2] = vx, vy, vz
        pts[i, 0], pts[i, 1], pts[i, 2] = centre[0] - vx, centre[1] - vy, centre[2] - vz
        s = 1.0 if nx * vx + ny * vy + nz * vz >= 0 else -1.0
        n[i, 0], n[i, 1], n[i, 2] = s * nx, s * ny, s * nz
    return pts, n, view, part, t, pixel


@njit(parallel=True, cache=True, fastmath=True)
def scatter(size, hit, rgb, t, n, part, camera_from_world, instance_of):
    """Full images from per-hit values.

    Parameters
    ----------
    size : int, pixels in the image.
    hit : (k,) int64 pixel of each hit; rgb, n : (k, 3) float32; t : (k,) float32.
    part : (k,) int64; camera_from_world : (3, 3) float32 rotation.
    instance_of : (parts,) int32 instance index of each part.

    Returns
    -------
    image (size, 3) float32, depth (size,) float32, normals (size, 3) float32,
    instances (size,) int32.
    """
    image = np.zeros((size, 3), np.float32)
    depth = np.full(size, np.nan, np.float32)
    normals = np.zeros((size, 3), np.float32)
    instances = np.zeros(size, np.int32)
    R = camera_from_world
    for i in prange(len(hit)):
        p = hit[i]
        depth[p] = t[i]
        instances[p] = instance_of[part[i]]
        for c in range(3):
            image[p, c] = rgb[i, c]
            normals[p, c] = R[c, 0] * n[i, 0] + R[c, 1] * n[i, 1] + R[c, 2] * n[i, 2]
    return image, depth, normals, instances


@njit(parallel=True, cache=True, fastmath=True)
def shadow_rays(pts, n, which, light, offset):
    """(len(which), 6) float32 rays from just above points ``pts[which]`` to a
    light, reaching it at t = 1."""
    rays = np.empty((len(which), 6), np.float32)
    for i in prange(len(which)):
        w = which[i]
        for c in range(3):
            start = pts[w, c] + offset * n[w, c]
            rays[i, c] = start
            rays[i, 3 + c] = light[c] - start
    return rays


@njit(parallel=True, cache=True, fastmath=True)
def shade(
    pts, n, view, resp, white, spec, shine, lpos, lpower, lspec, lnorm, visible, ambient, aspec
):
    """Ambient + Lambertian + normalised Blinn-Phong signal in a camera's channels.

    Parameters
    ----------
    pts, n, view : (k, 3) float32
    resp : (k, S, 3) float32, what each point's albedo gives in each channel
        under a unit light of each spectrum.
    white : (S, 3) float32, the same for a perfect white (the specular colour).
    spec, shine : (k,) float32 specular weight and exponent.
    lpos, lnorm : (m, 3) float32 light positions and emitter normals (zero
        for point lights).
    lpower : (m,) float32 radiant intensities (W/sr); lspec : (m,) int64
        their spectra.
    visible : (m, k) bool, each light's visibility from each point.
    ambient : float32 ambient radiance; aspec : int64 its spectrum.

    Returns
    -------
    (k, 3) float32 linear signal.
    """
    k, m = len(pts), len(lpos)
    out = np.empty((k, 3), np.float32)
    inv_pi = np.float32(1.0 / np.pi)
    for i in prange(k):
        vx, vy, vz = view[i, 0], view[i, 1], view[i, 2]
        vn = 1.0 / np.sqrt(vx * vx + vy * vy + vz * vz)
        vx, vy, vz = vx * vn, vy * vn, vz * vn
        r = resp[i, aspec, 0] * ambient
        g = resp[i, aspec, 1] * ambient
        b = resp[i, aspec, 2] * ambient
        for j in range(m):
            if not visible[j, i]:
                continue
            lx, ly, lz = lpos[j, 0] - pts[i, 0], lpos[j, 1] - pts[i, 1], lpos[j, 2] - pts[i, 2]
            d2 = lx * lx + ly * ly + lz * lz
            inv = 1.0 / np.sqrt(d2)
            lx, ly, lz = lx * inv, ly * inv, lz * inv
            cos = n[i, 0] * lx + n[i, 1] * ly + n[i, 2] * lz
            if cos <= 0:
                continue
            emit = lnorm[j, 0] * lx + lnorm[j, 1] * ly + lnorm[j, 2] * lz
            if emit != 0:
                if emit >= 0:
                    continue  # behind an area light
                cos *= -emit
            e = cos / d2 * lpower[j]
            s = lspec[j]
            blinn = 0.0
            if spec[i] > 0:
                hx, hy, hz = lx + vx, ly + vy, lz + vz
                hn = 1.0 / np.sqrt(hx * hx + hy * hy + hz * hz)
                nh = (n[i, 0] * hx + n[i, 1] * hy + n[i, 2] * hz) * hn
                if nh > 0:
                    blinn = spec[i] * (shine[i] + 8) / (8 * np.pi) * nh ** shine[i]
            r += (resp[i, s, 0] * inv_pi + blinn * white[s, 0]) * e
            g += (resp[i, s, 1] * inv_pi + blinn * white[s, 1]) * e
            b += (resp[i, s, 2] * inv_pi + blinn * white[s, 2]) * e
        out[i, 0], out[i, 1], out[i, 2] = r, g, b
    return out


@njit(parallel=True, cache=True, fastmath=True)
def may_be_shadowed(pts, lights, centres, radii):
    """(m, k) bool: whether the segment from each point to each light meets an
    occluder's bounding sphere, or starts below the table top (z < 0).

    Only these segments can be blocked, so only they need a shadow ray.
    """
    k, m, s = len(pts), len(lights), len(radii)
    out = np.zeros((m, k), np.bool_)
    for i in prange(k):
        below = pts[i, 2] < 0
        for j in range(m):
            if below:
                out[j, i] = True
                continue
            dx, dy, dz = (
                lights[j, 0] - pts[i, 0],
                lights[j, 1] - pts[i, 1],
                lights[j, 2] - pts[i, 2],
            )
            dd = dx * dx + dy * dy + dz * dz
            for q in range(s):
                cx, cy, cz = (
                    centres[q, 0] - pts[i, 0],
                    centres[q, 1] - pts[i, 1],
                    centres[q, 2] - pts[i, 2],
                )
                t = min(max((cx * dx + cy * dy + cz * dz) / dd, 0.0), 1.0)
                ex, ey, ez = cx - t * dx, cy - t * dy, cz - t * dz
                if ex * ex + ey * ey + ez * ez <= radii[q] * radii[q]:
                    out[j, i] = True
                    break
    return out


@njit(parallel=True, cache=True, fastmath=True)
def table_hits(centre, dirs, half_x, half_y, thickness, centres, radii):
    """Rays settled without the general cast.

    Returns (N,) float32: the hit parameter of rays that surely end on the
    table top (they reach z = 0 inside the table without meeting any
    occluder's bounding sphere), -1 for rays that surely hit nothing (they
    miss the table's box and every sphere), NaN for the rest.
    """
    n, s = len(dirs), len(radii)
    out = np.full(n, np.nan, np.float32)
    for i in prange(n):
        dx, dy, dz = dirs[i, 0], dirs[i, 1], dirs[i, 2]
        dd = dx * dx + dy * dy + dz * dz
        t = -centre[2] / dz if dz < 0 else np.inf
        top = (
            np.isfinite(t)
            and abs(centre[0] + t * dx) <= half_x
            and abs(centre[1] + t * dy) <= half_y
        )
        blocked = False
        for q in range(s):
            cx, cy, cz = (
                centres[q, 0] - centre[0],
                centres[q, 1] - centre[1],
                centres[q, 2] - centre[2],
            )
            u = max((cx * dx + cy * dy + cz * dz) / dd, 0.0)
            if top:
                u = min(u, t)
            ex, ey, ez = cx - u * dx, cy - u * dy, cz - u * dz
            if ex * ex + ey * ey + ez * ez <= radii[q] * radii[q]:
                blocked = True
                break
        if blocked:
            continue
        if top:
            out[i] = t
            continue
        # slab test against the table's box
        lo, hi = 0.0, np.inf
        for o, d, a, b in (
            (centre[0], dx, -half_x, half_x),
            (centre[1], dy, -half_y, half_y),
            (centre[2], dz, -thickness, 0.0),
        ):
            if d == 0:
                if o < a or o > b:
                    hi = -1.0
            else:
                t0, t1 = (a - o) / d, (b - o) / d
                lo, hi = max(lo, min(t0, t1)), min(hi, max(t0, t1))
        if lo > hi:
            out[i] = -1.0
    return out

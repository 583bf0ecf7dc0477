"""Fused per-pixel kernels of the raycast backend, compiled with numba.

Shading a 640×480 view in plain numpy takes dozens of full-image temporaries;
these loops do the same arithmetic in one pass per pixel on all cores.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

import texrel.jit  # noqa: F401  (numba's threading layer)

__all__ = ["scatter", "shade", "shadow_candidates", "shadow_rays", "surface", "table_hits"]


@njit(parallel=True, nogil=True, cache=True, fastmath=True)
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


@njit(parallel=True, nogil=True, cache=True, fastmath=True)
def scatter(size, hit, rgb, t, n, part, camera_from_world, instance_of, ir_of, specular_of):
    """Full images from per-hit values.

    Parameters
    ----------
    size : int, pixels in the image.
    hit : (k,) int64 pixel of each hit; rgb, n : (k, 3) float32; t : (k,) float32.
    part : (k,) int64; camera_from_world : (3, 3) float32 rotation.
    instance_of : (parts,) int32 instance index of each part; ir_of,
        specular_of : (parts,) float32 its IR reflectance and specular weight.

    Returns
    -------
    image (size, 3) float32, depth (size,) float32, normals (size, 3) float32,
    instances (size,) int32, IR reflectance and specular weight (size,)
    float32 (0 where nothing is hit).
    """
    # np.empty and two loops: each np.zeros or np.full would be a parallel
    # region of its own, and a region waits for the slowest thread on a busy host
    image = np.empty((size, 3), np.float32)
    depth = np.empty(size, np.float32)
    normals = np.empty((size, 3), np.float32)
    instances = np.empty(size, np.int32)
    ir, specular = np.empty(size, np.float32), np.empty(size, np.float32)
    for p in prange(size):
        depth[p], instances[p], ir[p], specular[p] = np.nan, 0, 0.0, 0.0
        for c in range(3):
            image[p, c], normals[p, c] = 0.0, 0.0
    R = camera_from_world
    for i in prange(len(hit)):
        p = hit[i]
        depth[p] = t[i]
        instances[p] = instance_of[part[i]]
        ir[p], specular[p] = ir_of[part[i]], specular_of[part[i]]
        for c in range(3):
            image[p, c] = rgb[i, c]
            normals[p, c] = R[c, 0] * n[i, 0] + R[c, 1] * n[i, 1] + R[c, 2] * n[i, 2]
    return image, depth, normals, instances, ir, specular


@njit(parallel=True, nogil=True, cache=True, fastmath=True)
def shadow_rays(pts, n, which, lights, offset):
    """Shadow rays of (light, point) pairs.

    Parameters
    ----------
    pts, n : (k, 3) float32 points and normals; lights : (m, 3) float32.
    which : (r,) int64 flat indices into (m, k): pair j * k + i is light j
        and point i.
    offset : float32, how far along its normal a point's ray starts.

    Returns
    -------
    (r, 6) float32 rays, origin and direction, reaching the light at t = 1.
    """
    k = len(pts)
    rays = np.empty((len(which), 6), np.float32)
    for r in prange(len(which)):
        j, i = which[r] // k, which[r] % k
        for c in range(3):
            start = pts[i, c] + offset * n[i, c]
            rays[r, c] = start
            rays[r, 3 + c] = lights[j, c] - start
    return rays


@njit(cache=True, fastmath=True, inline="always")
def _response(i, p, s, varies, point_albedo, const, factor, maps):
    """What point ``i`` of part ``p`` gives in each channel under a unit
    light of spectrum ``s`` (see :func:`shade`): three float32."""
    if varies[p]:
        a0, a1, a2 = point_albedo[i, 0], point_albedo[i, 1], point_albedo[i, 2]
        return (
            a0 * maps[s, 0, 0] + a1 * maps[s, 1, 0] + a2 * maps[s, 2, 0],
            a0 * maps[s, 0, 1] + a1 * maps[s, 1, 1] + a2 * maps[s, 2, 1],
            a0 * maps[s, 0, 2] + a1 * maps[s, 1, 2] + a2 * maps[s, 2, 2],
        )
    f = factor[i]
    return const[p, s, 0] * f, const[p, s, 1] * f, const[p, s, 2] * f


@njit(parallel=True, nogil=True, cache=True, fastmath=True)
def shade(
    pts,
    n,
    view,
    part,
    const,
    albedo,
    varies,
    point_albedo,
    factor,
    maps,
    spec,
    shine,
    lpos,
    lpower,
    lspec,
    lnorm,
    visible,
    ambient,
    aspec,
):
    """Ambient + Lambertian + normalised Blinn-Phong signal in a camera's channels.

    A point's response to each light spectrum is its part's (``const``),
    scaled by the point's ``factor`` (a table's finish), or, on a part
    coloured on the surface, its own albedo through ``maps``.

    Parameters
    ----------
    pts, n, view : (k, 3) float32
    part : (k,) int64 part of each point.
    const : (P, S, 3) float32, what each part gives in each channel under a
        unit light of each spectrum; albedo : (P, 3) float32 the parts' albedo.
    varies : (P,) bool, parts coloured on the surface (they use ``point_albedo``).
    point_albedo : (k, 3) float32, the albedo of points on such parts
        (others are not read).
    factor : (k,) float32, scales ``const`` and ``albedo`` of the other points.
    maps : (S, 3, 3) float32, albedo channel to camera channel per spectrum;
        a perfect white (the specular colour) gives their sums over albedo channels.
    spec, shine : (P,) float32 specular weight and exponent per part.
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
    k, m, S = len(pts), len(lpos), len(maps)
    out = np.empty((k, 3), np.float32)
    white = np.zeros((S, 3), np.float32)
    for s in range(S):
        for j in range(3):
            for c in range(3):
                white[s, c] += maps[s, j, c]
    inv_pi = np.float32(1.0 / np.pi)
    for i in prange(k):
        p = part[i]
        vx, vy, vz = view[i, 0], view[i, 1], view[i, 2]
        vn = 1.0 / np.sqrt(vx * vx + vy * vy + vz * vz)
        vx, vy, vz = vx * vn, vy * vn, vz * vn
        r, g, b = _response(i, p, aspec, varies, point_albedo, const, factor, maps)
        r, g, b = r * ambient, g * ambient, b * ambient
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
            if spec[p] > 0:
                hx, hy, hz = lx + vx, ly + vy, lz + vz
                hn = 1.0 / np.sqrt(hx * hx + hy * hy + hz * hz)
                nh = (n[i, 0] * hx + n[i, 1] * hy + n[i, 2] * hz) * hn
                if nh > 0:
                    blinn = spec[p] * (shine[p] + 8) / (8 * np.pi) * nh ** shine[p]
            dr, dg, db = _response(i, p, s, varies, point_albedo, const, factor, maps)
            r += (dr * inv_pi + blinn * white[s, 0]) * e
            g += (dg * inv_pi + blinn * white[s, 1]) * e
            b += (db * inv_pi + blinn * white[s, 2]) * e
        out[i, 0], out[i, 1], out[i, 2] = r, g, b
    return out


# Hit parameters beyond every box of a scene (m per unit of ray direction).
FAR = 1e9
# A direction component this small counts as parallel to a box's faces.
PARALLEL = 1e-12
# Consecutive points (pixels) culled together before one by one.
GROUP = 32
# A culled set's reach grows by this much (m) against rounding.
MARGIN = 1e-6
_EXACT = (0.0, 0.0, 0.0)  # a single segment's reach


@njit(nogil=True, cache=True, fastmath=True)
def _meets(box, grow, ox, oy, oz, ex, ey, ez, reach):
    """Whether the segment o + t·e, 0 <= t <= reach, meets a box grown on
    each side by ``grow`` along each of its axes (slab test; o and e in the
    box's frame).

    Parameters
    ----------
    box : (5, 3) float64, see :func:`shadow_candidates`.
    grow : three float64
    ox, oy, oz, ex, ey, ez, reach : float64
    """
    lo, hi = 0.0, reach
    for o, e, h in (
        (ox, ex, box[4, 0] + grow[0]),
        (oy, ey, box[4, 1] + grow[1]),
        (oz, ez, box[4, 2] + grow[2]),
    ):
        if abs(e) <= PARALLEL:
            if abs(o) > h:
                return False
        else:
            t0, t1 = (-h - o) / e, (h - o) / e
            lo, hi = max(lo, min(t0, t1)), min(hi, max(t0, t1))
            if lo > hi:
                return False
    return True


@njit(nogil=True, cache=True, fastmath=True)
def _in_box(box, x, y, z):
    """The point (x, y, z) in the frame of ``box``, three float64."""
    x, y, z = x - box[0, 0], y - box[0, 1], z - box[0, 2]
    return (
        box[1, 0] * x + box[1, 1] * y + box[1, 2] * z,
        box[2, 0] * x + box[2, 1] * y + box[2, 2] * z,
        box[3, 0] * x + box[3, 1] * y + box[3, 2] * z,
    )


@njit(nogil=True, cache=True, fastmath=True)
def _bounds(ends):
    """The bounding box of points: its centre and half sizes, six float64.
    ends : (g, 3) float64, g >= 1."""
    lo0, lo1, lo2 = ends[0, 0], ends[0, 1], ends[0, 2]
    hi0, hi1, hi2 = lo0, lo1, lo2
    for i in range(1, len(ends)):
        lo0, hi0 = min(lo0, ends[i, 0]), max(hi0, ends[i, 0])
        lo1, hi1 = min(lo1, ends[i, 1]), max(hi1, ends[i, 1])
        lo2, hi2 = min(lo2, ends[i, 2]), max(hi2, ends[i, 2])
    return (
        (lo0 + hi0) / 2,
        (lo1 + hi1) / 2,
        (lo2 + hi2) / 2,
        (hi0 - lo0) / 2,
        (hi1 - lo1) / 2,
        (hi2 - lo2) / 2,
    )


@njit(nogil=True, cache=True, fastmath=True)
def _spread(box, hx, hy, hz):
    """How far a bounding box of half sizes (hx, hy, hz) reaches from its
    centre along each of ``box``'s axes, with :data:`MARGIN` against
    rounding: three float64."""
    return (
        abs(box[1, 0]) * hx + abs(box[1, 1]) * hy + abs(box[1, 2]) * hz + MARGIN,
        abs(box[2, 0]) * hx + abs(box[2, 1]) * hy + abs(box[2, 2]) * hz + MARGIN,
        abs(box[3, 0]) * hx + abs(box[3, 1]) * hy + abs(box[3, 2]) * hz + MARGIN,
    )


@njit(parallel=True, nogil=True, cache=True, fastmath=True)
def shadow_candidates(pts, n, lights, offset, boxes, among):
    """Which segments from points to lights may be blocked.

    A point's segment starts ``offset`` along its normal, where its shadow
    ray starts, and ends at the light; only a segment that meets an
    occluder's box can be blocked, and only a point that faces a light
    (n · (light − point) > 0) is lit by it. Each ``GROUP`` consecutive
    points are first tested together: their segments lie within the
    bounding box of their starts swept along the segment from its centre,
    which misses a box if that segment misses the box grown on each side by
    how far the bounding box reaches along that side's axis. (A point on a
    face, the table top, sweeps nothing across it.)

    Parameters
    ----------
    pts, n : (k, 3) float32 points and normals; lights : (m, 3) float32.
    offset : float32
    boxes : (s, 5, 3) float64 oriented boxes: per box its centre, its three
        unit axes (rows) and its half extents along them.
    among : (m, k) bool, the pairs asked about; the others are neither.

    Returns
    -------
    clear : (m, k) bool, the point faces the light and its segment meets no box.
    test : (m, k) bool, it faces the light and its segment meets a box.
    """
    k, m, s = len(pts), len(lights), len(boxes)
    lit = np.empty((s, m, 3))  # the lights in each box's frame
    for q in range(s):
        for j in range(m):
            lit[q, j, 0], lit[q, j, 1], lit[q, j, 2] = _in_box(
                boxes[q], lights[j, 0], lights[j, 1], lights[j, 2]
            )
    clear = np.empty((m, k), np.bool_)  # np.empty: see scatter
    test = np.empty((m, k), np.bool_)
    for g in prange((k + GROUP - 1) // GROUP):
        i0, i1 = g * GROUP, min(k, (g + 1) * GROUP)
        starts = np.empty((i1 - i0, 3))
        for i in range(i0, i1):
            for c in range(3):
                starts[i - i0, c] = pts[i, c] + offset * n[i, c]
            for j in range(m):
                facing = 0.0
                for c in range(3):
                    facing += n[i, c] * (lights[j, c] - pts[i, c])
                clear[j, i], test[j, i] = facing > 0 and among[j, i], False
        cx, cy, cz, hx, hy, hz = _bounds(starts)
        for q in range(s):
            box = boxes[q]
            gx, gy, gz = _in_box(box, cx, cy, cz)
            grow = _spread(box, hx, hy, hz)
            for j in range(m):
                lx, ly, lz = lit[q, j, 0], lit[q, j, 1], lit[q, j, 2]
                if not _meets(box, grow, gx, gy, gz, lx - gx, ly - gy, lz - gz, 1.0):
                    continue
                for i in range(i0, i1):
                    if not clear[j, i]:
                        continue
                    x, y, z = starts[i - i0, 0], starts[i - i0, 1], starts[i - i0, 2]
                    ox, oy, oz = _in_box(box, x, y, z)
                    if _meets(box, _EXACT, ox, oy, oz, lx - ox, ly - oy, lz - oz, 1.0):
                        clear[j, i], test[j, i] = False, True
    return clear, test


@njit(parallel=True, nogil=True, cache=True, fastmath=True)
def table_hits(centre, dirs, half_x, half_y, thickness, boxes):
    """Rays settled without the general cast.

    Each ray is followed to the table top where it reaches z = 0 over the
    table, else to where it leaves the bounding box of all ``boxes``; each
    ``GROUP`` consecutive rays are first tested together (as in
    :func:`shadow_candidates`, with the bounding box of their ends).

    Parameters
    ----------
    centre : (3,) float32 ray origin; dirs : (N, 3) float32 directions.
    half_x, half_y : float, half sizes of the table top (centred on the
        origin, at z = 0); thickness : float, the table's.
    boxes : (s, 5, 3) float64 boxes around everything but the table, see
        :func:`shadow_candidates`.

    Returns
    -------
    (N,) float32: the hit parameter of rays that surely end on the table top
    (they reach z = 0 inside the table without meeting any box), -1 for rays
    that surely hit nothing (they miss the table's box and every box), NaN
    for the rest.
    """
    n, s = len(dirs), len(boxes)
    eye = np.empty((s, 3))  # the ray origin in each box's frame
    for q in range(s):
        eye[q, 0], eye[q, 1], eye[q, 2] = _in_box(boxes[q], centre[0], centre[1], centre[2])
    lo, hi = np.empty(3), np.empty(3)  # the bounding box of all boxes (np.empty: see scatter)
    for c in range(3):
        lo[c], hi[c] = FAR, -FAR  # empty without boxes
        for q in range(s):
            extent = 0.0
            for a in range(3):
                extent += abs(boxes[q, 1 + a, c]) * boxes[q, 4, a]
            lo[c], hi[c] = min(lo[c], boxes[q, 0, c] - extent), max(hi[c], boxes[q, 0, c] + extent)
    out = np.empty(n, np.float32)
    for g in prange((n + GROUP - 1) // GROUP):
        i0, i1 = g * GROUP, min(n, (g + 1) * GROUP)
        reach = np.empty(i1 - i0)
        ends = np.empty((i1 - i0, 3))
        top = np.zeros(i1 - i0, np.bool_)
        blocked = np.zeros(i1 - i0, np.bool_)
        for i in range(i0, i1):
            d = dirs[i]
            t = -centre[2] / d[2] if d[2] < 0 else 0.0
            top[i - i0] = (
                d[2] < 0
                and abs(centre[0] + t * d[0]) <= half_x
                and abs(centre[1] + t * d[1]) <= half_y
            )
            if top[i - i0]:
                reach[i - i0] = t
            else:  # where the ray leaves the bounding box of the boxes (0: it misses it)
                enter, leave = 0.0, FAR
                for c in range(3):
                    if abs(d[c]) <= PARALLEL:
                        if centre[c] < lo[c] or centre[c] > hi[c]:
                            leave = -1.0
                    else:
                        t0, t1 = (lo[c] - centre[c]) / d[c], (hi[c] - centre[c]) / d[c]
                        enter, leave = max(enter, min(t0, t1)), min(leave, max(t0, t1))
                reach[i - i0] = leave if enter <= leave else 0.0
            for c in range(3):
                ends[i - i0, c] = centre[c] + reach[i - i0] * d[c]
        cx, cy, cz, hx, hy, hz = _bounds(ends)
        for q in range(s):
            box = boxes[q]
            ex, ey, ez = _in_box(box, cx, cy, cz)
            ox, oy, oz = eye[q, 0], eye[q, 1], eye[q, 2]
            grow = _spread(box, hx, hy, hz)
            if not _meets(box, grow, ox, oy, oz, ex - ox, ey - oy, ez - oz, 1.0):
                continue
            for i in range(i0, i1):
                if blocked[i - i0]:
                    continue
                dx, dy, dz = dirs[i, 0], dirs[i, 1], dirs[i, 2]
                e0 = box[1, 0] * dx + box[1, 1] * dy + box[1, 2] * dz
                e1 = box[2, 0] * dx + box[2, 1] * dy + box[2, 2] * dz
                e2 = box[3, 0] * dx + box[3, 1] * dy + box[3, 2] * dz
                blocked[i - i0] = _meets(box, _EXACT, ox, oy, oz, e0, e1, e2, reach[i - i0])
        for i in range(i0, i1):
            out[i] = np.nan
            if blocked[i - i0]:
                continue
            if top[i - i0]:
                out[i] = -centre[2] / dirs[i, 2]
                continue
            # slab test against the table's box
            enter, leave = 0.0, FAR
            for o, d, a, b in (
                (centre[0], dirs[i, 0], -half_x, half_x),
                (centre[1], dirs[i, 1], -half_y, half_y),
                (centre[2], dirs[i, 2], -thickness, 0.0),
            ):
                if d == 0:
                    if o < a or o > b:
                        leave = -1.0
                else:
                    t0, t1 = (a - o) / d, (b - o) / d
                    enter, leave = max(enter, min(t0, t1)), min(leave, max(t0, t1))
            if enter > leave:
                out[i] = -1.0
    return out

"""Pairwise texlet relations binned into histograms (paper §III-E, F).

For every pair of texlets i ≠ j:

- ``angle``: the angle between the normals, 0–180°;
- ``distance``: |p_i − p_j| in mm;
- ``normal_distance``: min((p_j − p_i)·n_i, (p_i − p_j)·n_j) in mm, positive
  when the surfaces face each other (inward), negative when they face away;
- ``L``, ``a``, ``b`` (CIELAB) and ``H``, ``S``, ``V`` (HSV): the pair's mean
  of that channel (the circular mean for hue).

Every relation is symmetric in i and j, so each unordered pair is counted
once; the ordered pairs of the paper give the same normalised histograms.
Pairs are binned on the fly by a compiled kernel, never stored.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

import texrel.jit  # noqa: F401  (numba's threading layer)
from texrel.defaults import RELATION_RANGES

__all__ = ["COLOUR_RELATIONS", "RELATIONS", "relation_histograms", "relation_values"]

RELATIONS = tuple(RELATION_RANGES)  # angle, distance, normal_distance, L, a, b, H, S, V
COLOUR_RELATIONS = frozenset("LabHSV")  # the rest are shape relations
_ANGLE, _DIST, _NDIST, _L, _A, _B, _H, _S, _V = range(9)


@njit(cache=True, fastmath=True, inline="always")
def _acos_degrees(c):
    """arccos in degrees by Abramowitz & Stegun 4.4.46 (|error| <= 2e-8 rad),
    several times faster than the library call that dominated the kernel."""
    x = min(abs(c), 1.0)
    p = -0.0012624911
    for a in (
        0.0066700901,
        -0.0170881256,
        0.0308918810,
        -0.0501743046,
        0.0889789874,
        -0.2145988016,
        1.5707963050,
    ):
        p = p * x + a
    r = np.sqrt(1.0 - x) * p
    return np.degrees(r if c >= 0 else np.pi - r)


@njit(cache=True, fastmath=True, inline="always")
def _relation(code, pi, ni, ci, pj, nj, cj):
    if code == _ANGLE:
        return _acos_degrees(ni[0] * nj[0] + ni[1] * nj[1] + ni[2] * nj[2])
    dx, dy, dz = pj[0] - pi[0], pj[1] - pi[1], pj[2] - pi[2]
    if code == _DIST:
        return 1000.0 * np.sqrt(dx * dx + dy * dy + dz * dz)
    if code == _NDIST:
        a = dx * ni[0] + dy * ni[1] + dz * ni[2]
        b = -(dx * nj[0] + dy * nj[1] + dz * nj[2])
        return 1000.0 * min(a, b)
    if code == _H:  # circular mean of two hues (degrees) from their unit vectors
        return np.degrees(np.arctan2(ci[7] + cj[7], ci[6] + cj[6])) % 360.0
    k = code - _L
    return 0.5 * (ci[k] + cj[k])


@njit(parallel=True, cache=True, fastmath=True)
def _histograms(
    pts, normals, colours, axis_codes, axis_bins, axes, dims, lows, highs, offsets, total, chunks
):
    """Pair counts of every histogram; an axis is a (relation, bins) pair that
    is binned once per pair and shared by the histograms using it."""
    n, m, count = len(pts), len(dims), len(axis_codes)
    needed = np.zeros(9, np.bool_)
    factor = np.zeros(count)  # bins per unit of each axis
    for a in range(count):
        r = axis_codes[a]
        needed[r] = True
        factor[a] = axis_bins[a] / (highs[r] - lows[r])
    out = np.zeros((chunks, total), np.float64)
    for chunk in prange(chunks):
        vals = np.empty(9)
        cell = np.empty(count, np.int64)
        for i in range(chunk, n, chunks):
            pi, ni, ci = pts[i], normals[i], colours[i]
            for j in range(i + 1, n):
                pj, nj, cj = pts[j], normals[j], colours[j]
                for r in range(9):
                    if needed[r]:
                        vals[r] = _relation(r, pi, ni, ci, pj, nj, cj)
                for a in range(count):
                    r, b = axis_codes[a], axis_bins[a]
                    k = int(np.floor((vals[r] - lows[r]) * factor[a]))
                    if k == b and vals[r] == highs[r]:
                        k -= 1  # the top edge belongs to the last bin
                    cell[a] = k if 0 <= k < b else -1
                for h in range(m):
                    index, inside = 0, True
                    for d in range(dims[h]):
                        k = cell[axes[h, d]]
                        if k < 0:
                            inside = False
                            break
                        index = index * axis_bins[axes[h, d]] + k
                    if inside:
                        out[chunk, offsets[h] + index] += 1.0
    return out.sum(axis=0)


def _colours(rgb: np.ndarray) -> np.ndarray:
    from texrel.colour import srgb_to_hsv, srgb_to_lab

    return np.hstack([srgb_to_lab(rgb), srgb_to_hsv(rgb)])


def relation_histograms(pts, normals, rgb, groups, threads: int | None = None) -> list[np.ndarray]:
    """Counts of texlet pairs per histogram bin.

    Parameters
    ----------
    pts : (n, 3) float, texlet positions (m).
    normals : (n, 3) float, unit normals.
    rgb : (n, 3) float, sRGB colours in [0, 1].
    groups : sequence of (relations, bins)
        Each a tuple of relation names (1 to 3, see :data:`RELATIONS`) and the
        bins per dimension.
    threads : int, optional
        Chunks to split the pairs into (default: numba's thread count × 4).

    Returns
    -------
    list of float64 arrays, one (bins,) * D array of pair counts per group.
    Relations outside their range (:data:`texrel.defaults.RELATION_RANGES`)
    are not counted.
    """
    import numba

    pts = np.ascontiguousarray(pts, np.float64)
    normals = np.ascontiguousarray(normals, np.float64)
    colours = _colours(np.asarray(rgb, np.float64))
    hue = np.radians(colours[:, 3])
    colours = np.ascontiguousarray(np.column_stack([colours, np.cos(hue), np.sin(hue)]))
    dims = np.array([len(rel) for rel, _ in groups], np.int64)
    axis_list = list(dict.fromkeys((RELATIONS.index(r), b) for rel, b in groups for r in rel))
    axes = np.zeros((len(groups), 3), np.int64)
    for h, (rel, b) in enumerate(groups):
        axes[h, : len(rel)] = [axis_list.index((RELATIONS.index(r), b)) for r in rel]
    bins = np.array([b for _, b in groups], np.int64)
    sizes = bins**dims
    offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    lows = np.array([RELATION_RANGES[r][0] for r in RELATIONS], np.float64)
    highs = np.array([RELATION_RANGES[r][1] for r in RELATIONS], np.float64)
    chunks = threads or numba.get_num_threads() * 4
    flat = _histograms(
        pts,
        normals,
        colours,
        np.array([c for c, _ in axis_list], np.int64),
        np.array([b for _, b in axis_list], np.int64),
        axes,
        dims,
        lows,
        highs,
        offsets,
        int(sizes.sum()),
        max(1, min(chunks, len(pts))),
    )
    return [
        flat[o : o + s].reshape((b,) * d)
        for o, s, b, d in zip(offsets, sizes, bins, dims, strict=True)
    ]


def relation_values(name: str, pts, normals, rgb) -> np.ndarray:
    """All unordered-pair values of one relation, for inspection and tests.

    Returns
    -------
    (n (n - 1) / 2,) float64, pairs (i, j) with i < j in row order.
    """
    pts, normals = np.asarray(pts, np.float64), np.asarray(normals, np.float64)
    colours = _colours(np.asarray(rgb, np.float64))
    i, j = np.triu_indices(len(pts), 1)
    if name == "angle":
        return np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", normals[i], normals[j]), -1, 1)))
    d = pts[j] - pts[i]
    if name == "distance":
        return 1000.0 * np.linalg.norm(d, axis=1)
    if name == "normal_distance":
        a = np.einsum("ij,ij->i", d, normals[i])
        b = -np.einsum("ij,ij->i", d, normals[j])
        return 1000.0 * np.minimum(a, b)
    k = RELATIONS.index(name) - _L
    if name == "H":
        h = np.radians(colours[:, 3])
        return (
            np.degrees(np.arctan2(np.sin(h[i]) + np.sin(h[j]), np.cos(h[i]) + np.cos(h[j]))) % 360
        )
    return 0.5 * (colours[i, k] + colours[j, k])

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
Pairs are binned on the fly by a compiled kernel, never stored. A 1-D
histogram of a colour relation needs no pair at all: a pair's mean lies
below an edge e exactly when c_j < 2e - c_i, so counting, for every texlet,
the sorted values below each such bound gives its counts in O(n) per edge
(one pointer per edge sweeps the sorted values once; for the hue, the arc
of hues whose shorter-arc midpoint with it falls in each bin, the same on
the circle). Pairs whose mean lies on an edge to rounding are binned by the
kernel's own arithmetic, so the counts are the pairwise kernel's to the
pair (tested against it, on 8-bit colours whose means often lie on edges).
"""

from __future__ import annotations

from functools import lru_cache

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


@njit(cache=True, inline="always")
def _hue_mean(hi, hj):
    """Circular mean of two hues (degrees): the midpoint of the shorter arc,
    and of two opposite hues the point 90 degrees past the smaller."""
    lo, delta = min(hi, hj), abs(hi - hj)
    mean = lo + 0.5 * delta + (180.0 if delta > 180.0 else 0.0)
    return mean - 360.0 if mean >= 360.0 else mean


@njit(cache=True, fastmath=True, inline="always")
def _values(code, i, P, N, C, row):
    """``row[t]`` = relation ``code`` of texlets i and j = i + 1 + t, for every
    j > i (positions ``P``, normals ``N``: (3, n); colours ``C``: (6, n)).
    The loops run over t from 0, so that numba sees every index is not
    negative and compiles them vectorised (an index it cannot bound below
    gets a wraparound test, which keeps the loop scalar: 3-4x slower)."""
    n = P.shape[1]
    s = i + 1
    if code == _ANGLE:
        a, b, c = N[0, i], N[1, i], N[2, i]
        for t in range(n - s):
            j = s + t
            row[t] = _acos_degrees(a * N[0, j] + b * N[1, j] + c * N[2, j])
    elif code == _DIST:
        x, y, z = P[0, i], P[1, i], P[2, i]
        for t in range(n - s):
            j = s + t
            dx, dy, dz = P[0, j] - x, P[1, j] - y, P[2, j] - z
            row[t] = 1000.0 * np.sqrt(dx * dx + dy * dy + dz * dz)
    elif code == _NDIST:
        x, y, z = P[0, i], P[1, i], P[2, i]
        a, b, c = N[0, i], N[1, i], N[2, i]
        for t in range(n - s):
            j = s + t
            dx, dy, dz = P[0, j] - x, P[1, j] - y, P[2, j] - z
            inward_i = dx * a + dy * b + dz * c
            inward_j = -(dx * N[0, j] + dy * N[1, j] + dz * N[2, j])
            row[t] = 1000.0 * min(inward_i, inward_j)
    elif code == _H:
        h = C[3, i]
        for t in range(n - s):
            j = s + t
            row[t] = _hue_mean(h, C[3, j])
    else:
        k = code - _L
        v = C[k, i]
        for t in range(n - s):
            j = s + t
            row[t] = 0.5 * (v + C[k, j])


_OUTSIDE = -(1 << 40)  # an axis cell outside its range: any bin index it enters stays < 0


@njit(cache=True, inline="always")
def _bin(v, lo, hi, f, bins):
    """The bin of value ``v`` on ``bins`` bins over [lo, hi] (f = bins / (hi -
    lo)), the top edge in the last: below 0 or from ``bins`` on where ``v`` is
    outside. The one binning of every histogram, so that the sorted colour
    counts decide a value on an edge as the kernel does."""
    k = np.int64(np.floor((v - lo) * f))
    return bins - 1 if (k == bins and v == hi) else k


@njit(parallel=True, cache=True, fastmath=True)
def _histograms(
    P, N, C, codes, axis_codes, axis_bins, axes, dims, lows, highs, offsets, total, chunks
):
    """Pair counts of every histogram. For each texlet i, the relations
    ``codes`` to every j > i are computed into rows, binned once per axis (a
    (relation, bins) pair shared by the histograms using it), combined into
    each histogram's bin index, each a branch-free loop over the row, and
    only then counted."""
    n, m, count = P.shape[1], len(dims), len(axis_codes)
    factor = np.zeros(count)  # bins per unit of each axis
    for a in range(count):
        r = axis_codes[a]
        factor[a] = axis_bins[a] / (highs[r] - lows[r])
    out = np.zeros((chunks, total), np.int64)
    for chunk in prange(chunks):
        vals = np.empty((9, n))
        cell = np.empty((count, n), np.int64)
        index = np.empty(n, np.int64)
        for i in range(n):  # not range(chunk, n, chunks): i must be seen >= 0 (_values)
            if i % chunks != chunk:
                continue
            w = n - i - 1
            for r in codes:
                _values(r, i, P, N, C, vals[r])
            for a in range(count):
                r, b, f = axis_codes[a], axis_bins[a], factor[a]
                lo, hi, row, cells = lows[r], highs[r], vals[r], cell[a]
                for t in range(w):
                    k = _bin(row[t], lo, hi, f, b)
                    cells[t] = k if (k >= 0 and k < b) else _OUTSIDE
            for h in range(m):
                first = cell[axes[h, 0]]
                for t in range(w):
                    index[t] = first[t]
                for d in range(1, dims[h]):
                    b, cells = axis_bins[axes[h, d]], cell[axes[h, d]]
                    for t in range(w):
                        index[t] = index[t] * b + cells[t]
                o = offsets[h]
                for t in range(w):
                    if index[t] >= 0:
                        out[chunk, o + index[t]] += 1
    return out.sum(axis=0).astype(np.float64)


@njit(cache=True)
def _edges(lo, hi, bins):
    return lo + (hi - lo) * np.arange(bins + 1) / bins


_TIE = 1e-9  # of a range's magnitude: a pair this near an edge is binned as the kernel bins it


@njit(cache=True, inline="always")
def _mean_bin(vi, vj, lo, hi, f, bins):
    """The bin :func:`_histograms` gives the mean of ``vi`` and ``vj``
    (:func:`_bin`)."""
    return _bin(0.5 * (vi + vj), lo, hi, f, bins)


@njit(cache=True)
def _mean_counts(v, lo, hi, bins):
    """Unordered pairs i < j per bin of the mean (v_i + v_j) / 2 of the sorted
    values ``v`` over [lo, hi] (the top edge in the last bin, means outside
    not counted).

    For each edge e, the ordered pairs (self pairs included) with a mean below
    it are those with v_j < 2e - v_i; over the sorted values that bound only
    falls as i rises, so one pointer sweeps down once per edge. Values within
    :data:`_TIE` of the bound are binned as the pairwise kernel bins them, one
    run of equal values at a time, so the counts are the kernel's to the pair.

    Parameters
    ----------
    v : (n,) float64, ascending
    lo, hi : float
    bins : int

    Returns
    -------
    (bins,) float64
    """
    n, edges, f = len(v), _edges(lo, hi, bins), bins / (hi - lo)
    tie = _TIE * max(abs(lo), abs(hi))
    own = np.empty(n, np.int64)  # the bin of each texlet's pair with itself
    for i in range(n):
        own[i] = _mean_bin(v[i], v[i], lo, hi, f, bins)
    pairs = np.empty(bins + 1)
    for e in range(bins + 1):
        two = 2.0 * edges[e]
        if n == 0 or two < 2.0 * (v[0] - tie):  # every mean above the edge, none near it
            below = 0
        elif two > 2.0 * (v[-1] + tie):  # every mean below it
            below = n * n
        else:
            below = _ordered_below(v, two, tie, e, lo, hi, f, bins)
        pairs[e] = (below - np.sum(own < e)) / 2  # ordered pairs i != j, each unordered one twice
    return np.diff(pairs)


@njit(cache=True)
def _ordered_below(v, two, tie, e, lo, hi, f, bins):
    """Ordered pairs (self pairs included) of the sorted ``v`` whose mean the
    kernel bins below edge ``e`` (at ``two`` / 2): one pointer sweeping down
    for v_j < two - v_i, the pairs within ``tie`` of it binned one by one."""
    n = len(v)
    below, j = 0, n
    for i in range(n):
        bound = two - v[i]
        while j > 0 and v[j - 1] >= bound - tie:
            j -= 1
        below += j
        t = j
        while t < n and v[t] < bound + tie:
            run = np.searchsorted(v, v[t], side="right") - t
            below += run * (_mean_bin(v[i], v[t], lo, hi, f, bins) < e)
            t += run
    return below


@njit(cache=True, inline="always")
def _seek(line, p, x):
    """How many members of the sorted ``line`` lie below ``x``, walked to
    from ``p``, that count for a nearby x."""
    while p > 0 and line[p - 1] >= x:
        p -= 1
    while p < len(line) and line[p] < x:
        p += 1
    return p


@njit(cache=True)
def _hue_ties(line, h, hi, first, limit, f, counts):
    """Bin as the pairwise kernel does the pairs of ``hi`` with the members
    of ``line`` (the sorted hues ``h`` unwrapped over turns) from the
    ``first`` on, below ``limit``, one run of equal hues at a time; returns
    the index after them."""
    u = first
    while line[u] < limit:
        k = u % len(h)  # its hue: hues a rounding apart may meet once unwrapped
        run = np.searchsorted(h, h[k], side="right") - k
        b = _bin(_hue_mean(hi, h[k]), 0.0, 360.0, f, len(counts))
        if 0 <= b < len(counts):
            counts[b] += run
        u += run
    return u


@njit(cache=True)
def _hue_mean_counts(h, bins):
    """Unordered pairs per bin of the circular mean of two of the sorted hues
    ``h`` (degrees, :func:`_hue_mean`): ``h_i + d / 2`` with d = h_j - h_i
    wrapped into (-180, 180), and for opposite hues the smaller plus 90.

    Seen from texlet i, the hues h_j of the arc (h_i - 180, h_i + 180) have
    their means on (h_i - 90, h_i + 90), and the mean crosses the bin edge
    E_k exactly where h_j crosses 2 E_k - h_i: the arc splits at those points
    into one run of hues per bin, counted by position on the sorted hues,
    three turns of them laid end to end. The run from the split of edge k - 1
    to that of edge k falls in bin k - 1, so a split inside an arc adds its
    position to one bin and takes it from the next; these are summed edge by
    edge, where, as h_i rises, the split falls and one pointer sweeps down the
    hues. The runs at the arc's ends are counted texlet by texlet. Hues within
    :data:`_TIE` of a split or of the arc's ends (the opposite hue) are binned
    as the pairwise kernel bins them, so the counts are the kernel's to the
    pair. Every pair is seen from both of its texlets.

    Parameters
    ----------
    h : (n,) float64, degrees in [0, 360), ascending
    bins : int, over [0, 360)

    Returns
    -------
    (bins,) float64
    """
    n, f, tie = len(h), bins / 360.0, 360.0 * _TIE
    counts = np.zeros(bins)
    if n == 0:
        return counts
    line = np.concatenate((h - 360.0, h, h + 360.0, np.array([np.inf])))
    lowest = np.int64(np.floor(-90.0 * f)) - 1  # the lowest edge a split can come from
    twice = 2.0 * (360.0 * np.arange(lowest, np.int64(np.ceil(450.0 * f)) + 2) / bins)  # 2 E_k
    first, last = np.empty(n, np.int64), np.empty(n, np.int64)  # each arc's inner splits
    low, high = n, 2 * n  # the arc's ends
    for i in range(n):
        hi = h[i]
        # runs counted by position lie on [start, end); the rest of the circle,
        # [end, start + 360) about the opposite hue, and the tie zones about the
        # splits x(k) = 2 E_k - h_i between them are binned hue by hue
        start, end = hi - 180.0 + tie, hi + 180.0 - tie
        k = np.int64(np.floor((hi - 90.0) * f))
        while twice[k - lowest] - hi - tie < start:  # splits at the arc's start
            start = max(start, twice[k - lowest] - hi + tie)
            k += 1
        first[i] = k
        while twice[k - lowest] - hi + tie <= end:  # splits inside the arc
            k += 1
        last[i] = k
        end = min(end, twice[k - lowest] - hi - tie)
        low, high = _seek(line, low, start), _seek(line, high, end)
        counts[(first[i] - 1) % bins] -= low  # the run from the arc's start
        counts[(k - 1) % bins] += high  # the run to its end
        _hue_ties(line, h, hi, high, start + 360.0, f, counts)
        own = _bin(_hue_mean(hi, hi), 0.0, 360.0, f, bins)  # the pair of i with itself
        if 0 <= own < bins:
            counts[own] -= 1
    a = b = 0  # split k lies inside the arcs of texlets a to b - 1
    for k in range(first[0], last[-1]):
        while last[a] <= k:
            a += 1
        while b < n and first[b] <= k:
            b += 1
        if a >= b:
            continue
        two = twice[k - lowest]
        p = np.searchsorted(line, two - h[a] - tie)
        up = down = 0
        for i in range(a, b):
            x = two - h[i]
            while p > 0 and line[p - 1] >= x - tie:
                p -= 1
            up += p
            if line[p] < x + tie:  # hues at the split
                down += _hue_ties(line, h, h[i], p, x + tie, f, counts) - p
        counts[(k - 1) % bins] += up  # the runs up to the split
        counts[k % bins] -= up + down  # and those from after it
    return counts / 2


@njit(cache=True)
def _colour_counts(rows, channels, lows, highs, bins, offsets, total):
    """The 1-D histograms of colour means, one per entry of ``channels`` (of
    L, a, b, H, S, V; ``rows`` holds each one's values sorted, a row each), by
    :func:`_mean_counts` and :func:`_hue_mean_counts`, concatenated at
    ``offsets``."""
    out = np.empty(total)
    for t in range(len(channels)):
        c, b, o = channels[t], bins[t], offsets[t]
        if c == _H - _L:
            out[o : o + b] = _hue_mean_counts(rows[t], b)
        else:
            out[o : o + b] = _mean_counts(rows[t], lows[t], highs[t], b)
    return out


def _colours(rgb: np.ndarray) -> np.ndarray:
    """(6, n) float64 rows L, a, b, H, S, V of (n, 3) sRGB colours, hues in
    [0, 360) (:func:`texrel.colour.srgb_to_hsv`)."""
    from texrel.colour import srgb_to_hsv, srgb_to_lab

    out = np.empty((6, len(rgb)))
    out[:3] = srgb_to_lab(rgb).T
    out[3:] = srgb_to_hsv(rgb).T
    return out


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
    colours = _colours(np.asarray(rgb, np.float64))
    groups = tuple((tuple(rel), int(b)) for rel, b in groups)
    single, channels, lows, highs, bins, offsets, total = _colour_layout(groups)
    out = {}
    if single:  # needs no pair (module notes)
        rows = colours[channels]
        rows.sort(axis=1)  # numpy's sort: several times numba's
        flat = _colour_counts(rows, channels, lows, highs, bins, offsets, total)
        out = {h: flat[o : o + b] for h, o, b in zip(single, offsets, bins, strict=True)}
    paired = [h for h in range(len(groups)) if h not in out]
    if paired:
        counts = _pairwise(pts, normals, colours, [groups[h] for h in paired], threads)
        out.update(zip(paired, counts, strict=True))
    return [out[h] for h in range(len(groups))]


@lru_cache(maxsize=32)
def _colour_layout(groups: tuple) -> tuple:
    """The 1-D colour histograms of ``groups`` that :func:`_colour_counts`
    counts: their positions in ``groups``, channels (rows of the colours),
    ranges, bins and offsets into the flat counts, and the counts' length."""
    single = [
        h for h, (rel, _) in enumerate(groups) if len(rel) == 1 and rel[0] in COLOUR_RELATIONS
    ]
    names = [groups[h][0][0] for h in single]
    bins = np.array([groups[h][1] for h in single], np.int64)
    arrays = (
        np.array(["LabHSV".index(r) for r in names], np.int64),
        np.array([RELATION_RANGES[r][0] for r in names], np.float64),
        np.array([RELATION_RANGES[r][1] for r in names], np.float64),
        bins,
        np.concatenate([[0], np.cumsum(bins)[:-1]]).astype(np.int64),
    )
    for a in arrays:
        a.setflags(write=False)
    return (tuple(single), *arrays, int(bins.sum()))


@lru_cache(maxsize=32)
def _layout(groups: tuple) -> tuple:
    """The kernel's arguments that depend on the histograms only (read-only
    arrays): relation codes, the (relation, bins) axes and each histogram's
    axes, dimensions and offset into the flat counts."""
    dims = np.array([len(rel) for rel, _ in groups], np.int64)
    axis_list = list(dict.fromkeys((RELATIONS.index(r), b) for rel, b in groups for r in rel))
    axes = np.zeros((len(groups), 3), np.int64)
    for h, (rel, b) in enumerate(groups):
        axes[h, : len(rel)] = [axis_list.index((RELATIONS.index(r), b)) for r in rel]
    bins = np.array([b for _, b in groups], np.int64)
    sizes = bins**dims
    offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    arrays = (
        np.array(sorted({c for c, _ in axis_list}), np.int64),
        np.array([c for c, _ in axis_list], np.int64),
        np.array([b for _, b in axis_list], np.int64),
        axes,
        dims,
        np.array([RELATION_RANGES[r][0] for r in RELATIONS], np.float64),
        np.array([RELATION_RANGES[r][1] for r in RELATIONS], np.float64),
        offsets,
    )
    for a in arrays:
        a.setflags(write=False)
    return arrays, int(sizes.sum()), bins.tolist(), dims.tolist(), sizes.tolist()


def _pairwise(pts, normals, colours, groups, threads):
    """The pair counts of ``groups`` by the compiled kernel over every pair
    (``colours``: :func:`_colours`)."""
    import numba

    P = np.ascontiguousarray(np.asarray(pts, np.float64).T)
    N = np.ascontiguousarray(np.asarray(normals, np.float64).T)
    C = np.ascontiguousarray(colours, np.float64)
    arrays, total, bins, dims, sizes = _layout(tuple((tuple(rel), int(b)) for rel, b in groups))
    chunks = threads or numba.get_num_threads() * 4
    flat = _histograms(P, N, C, *arrays, total, max(1, min(chunks, P.shape[1])))
    offsets = arrays[-1]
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
    if name == "H":  # from the unit vectors; of opposite hues, 90 past the smaller
        hue = colours[3]
        h = np.radians(hue)
        mean = np.degrees(np.arctan2(np.sin(h[i]) + np.sin(h[j]), np.cos(h[i]) + np.cos(h[j])))
        opposite = np.abs(hue[i] - hue[j]) == 180.0
        low = np.minimum(hue[i], hue[j])
        return np.where(opposite, low + 90.0, mean % 360)
    return 0.5 * (colours[k, i] + colours[k, j])

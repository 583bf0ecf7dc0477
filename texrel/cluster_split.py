"""Euclidean clusters split into parts (paper §III-A, beyond it).

Two ways to part the touching objects that Euclidean clustering joins, both
on voxels of the fused cloud: into regions of one colour
(:func:`split_labels`) and where the surface folds inwards
(:func:`convex_labels`, after LCCP, on the normals of :func:`view_normals`);
small parts then join a neighbour in both.
"""

from __future__ import annotations

from functools import partial

import numpy as np

from texrel.colour import srgb_to_lab
from texrel.defaults import (
    CONVEX_FLAT_DEG,
    CONVEX_MARGIN,
    CONVEX_SMOOTHING,
    NORMAL_JUMP,
    NORMAL_STEP,
    SPLIT_ADJACENT,
    SPLIT_COLOUR,
    SPLIT_LIGHTNESS,
    SPLIT_MIN_VOXELS,
    SPLIT_SMOOTHING,
    SPLIT_VOXEL,
)

__all__ = ["convex_labels", "split_labels", "view_normals"]


def _voxels(pts: np.ndarray, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Voxel of each point, voxels never shared by two labels.

    Returns
    -------
    (n,) int voxel index of each point, (m,) int label of each voxel.
    """
    keys = np.column_stack([np.floor(pts / SPLIT_VOXEL).astype(np.int64), labels])
    _, first, voxel = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    return voxel.ravel(), labels[first]


def _voxel_edges(centres: np.ndarray, cluster: np.ndarray) -> np.ndarray:
    """(e, 2) voxel pairs closer than ``SPLIT_ADJACENT``, within one cluster."""
    from scipy.spatial import cKDTree

    edges = cKDTree(centres).query_pairs(SPLIT_ADJACENT, output_type="ndarray").reshape(-1, 2)
    return edges[cluster[edges[:, 0]] == cluster[edges[:, 1]]]


def _means(voxel: np.ndarray, values: np.ndarray, m: int) -> np.ndarray:
    """(m, d) mean of (n, d) values per voxel."""
    count = np.bincount(voxel, minlength=m)[:, None]
    return np.column_stack([np.bincount(voxel, v, m) for v in values.T]) / count


def _components(m: int, edges: np.ndarray) -> np.ndarray:
    """(m,) component of each of m nodes joined by (e, 2) edges."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(m, m))
    return connected_components(graph, directed=False)[1]


def _smoothed(values: np.ndarray, edges: np.ndarray, times: int) -> np.ndarray:
    """(m, d) values averaged ``times`` over each node and its neighbours
    along (e, 2) edges."""
    from scipy.sparse import coo_matrix, diags

    m = len(values)
    i, j = np.concatenate([edges.T, edges[:, ::-1].T, np.tile(np.arange(m), (2, 1))], axis=1)
    graph = coo_matrix((np.ones(len(i)), (i, j)), shape=(m, m)).tocsr()
    graph = diags(1.0 / np.asarray(graph.sum(axis=1)).ravel()) @ graph
    for _ in range(times):
        values = graph @ values
    return values


def _local(edges: np.ndarray, members: np.ndarray, m: int) -> np.ndarray:
    """The (e', 2) edges among ``members`` of m nodes, renumbered 0..len(members)."""
    index = np.full(m, -1)
    index[members] = np.arange(len(members))
    local = index[edges]
    return local[(local >= 0).all(axis=1)]


def _colour_regions(colours: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Connected regions of one colour: average-linkage agglomeration of
    (k, 3) node colours along (e, 2) edges, stopped at ``SPLIT_COLOUR``.

    Returns
    -------
    (k,) int region of each node.
    """
    from scipy.sparse import coo_matrix
    from sklearn.cluster import AgglomerativeClustering

    k = len(colours)
    if k < 2:
        return np.zeros(k, np.int64)
    graph = coo_matrix((np.ones(len(edges)), tuple(edges.T)), shape=(k, k))
    cut = AgglomerativeClustering(
        n_clusters=None,
        distance_threshold=SPLIT_COLOUR,
        linkage="average",
        connectivity=graph,
    )
    return cut.fit_predict(colours)


def _absorb_small(part: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Parts of fewer than ``SPLIT_MIN_VOXELS`` voxels join the larger part
    they share most edges with, until none can.

    Parameters
    ----------
    part : (m,) int part of each voxel
    edges : (e, 2) int voxel pairs that are neighbours

    Returns
    -------
    (m,) int
    """
    while True:
        size = np.bincount(part)
        a, b = part[edges[:, 0]], part[edges[:, 1]]
        across = a != b
        a, b = np.concatenate([a[across], b[across]]), np.concatenate([b[across], a[across]])
        # a small part may join a larger one (ties by index): no cycles
        ok = (size[a] < SPLIT_MIN_VOXELS) & ((size[b] > size[a]) | ((size[b] == size[a]) & (b > a)))
        if not ok.any():
            return part
        pairs, count = np.unique(np.column_stack([a[ok], b[ok]]), axis=0, return_counts=True)
        order = np.lexsort((-count, pairs[:, 0]))
        pairs = pairs[order]
        first = np.r_[True, pairs[1:, 0] != pairs[:-1, 0]]
        target = np.arange(len(size))
        target[pairs[first, 0]] = pairs[first, 1]
        part = target[part]


def split_labels(pts: np.ndarray, rgb: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Euclidean clusters split into regions of one colour.

    The points are binned in voxels of ``SPLIT_VOXEL`` (never shared by two
    clusters); voxels closer than ``SPLIT_ADJACENT`` are neighbours. Each
    voxel's CIELAB colour (lightness weighted by ``SPLIT_LIGHTNESS``, so
    that shading counts less than hue) is averaged with its neighbours'
    ``SPLIT_SMOOTHING`` times, which blurs sensor noise and fine prints.
    Within each connected set of voxels, neighbouring regions are merged by
    average linkage while their colours differ by less than ``SPLIT_COLOUR``
    (region merging on the voxel graph); regions smaller than ``SPLIT_MIN_VOXELS`` then join the
    neighbour they share most edges with or, touching none, the cluster's
    largest region. Two touching objects of different colours come apart
    where Euclidean clustering joins them; touching objects of one colour
    stay joined.

    Parameters
    ----------
    pts : (n, 3) float, world.
    rgb : (n, 3) uint8 sRGB colour of each point.
    labels : (n,) int Euclidean cluster of each point, -1 for noise.

    Returns
    -------
    (n,) int labels, -1 for noise (where ``labels`` is -1).
    """
    return _split(pts, labels, partial(_colour_parts, rgb))


def _colour_parts(rgb, keep, voxel, centres, edges) -> np.ndarray:
    """(m,) colour regions of the voxels (:func:`split_labels`)."""
    m = len(centres)
    lab = srgb_to_lab(_means(voxel, rgb[keep] / 255.0, m)) * [SPLIT_LIGHTNESS, 1.0, 1.0]
    smooth = _smoothed(lab, edges, SPLIT_SMOOTHING)
    part = np.empty(m, np.int64)
    connected = _components(m, edges)
    for c in np.unique(connected):
        members = np.flatnonzero(connected == c)
        part[members] = _colour_regions(smooth[members], _local(edges, members, m)) + m * c
    return part


def _split(pts: np.ndarray, labels: np.ndarray, parts) -> np.ndarray:
    """(n,) labels, -1 for noise: each cluster of ``labels`` (>= 0) as a
    graph of voxels, cut by ``parts(keep, voxel, centres, edges)`` into (m,)
    parts of its m voxels (``keep`` the points' indices, ``voxel`` each
    point's voxel, ``centres`` (m, 3), ``edges`` the adjacent pairs), the
    small parts then merged (:func:`_merged_small`)."""
    out = np.full(len(pts), -1)
    keep = np.flatnonzero(labels >= 0)
    if not len(keep):
        return out
    voxel, cluster = _voxels(pts[keep], labels[keep])
    centres = _means(voxel, pts[keep], len(cluster))
    edges = _voxel_edges(centres, cluster)
    out[keep] = _merged_small(parts(keep, voxel, centres, edges), edges, cluster)[voxel]
    return out


def _merged_small(part: np.ndarray, edges: np.ndarray, cluster: np.ndarray) -> np.ndarray:
    """(m,) parts of m voxels with the small ones absorbed (:func:`_absorb_small`);
    what is still small touches no larger part and joins its cluster's largest."""
    part = _absorb_small(np.unique(part, return_inverse=True)[1], edges)
    size = np.bincount(part)[part]
    order = np.lexsort((-size, cluster))
    first = order[np.r_[True, cluster[order][1:] != cluster[order][:-1]]]
    largest = np.zeros(cluster.max() + 1, np.int64)
    largest[cluster[first]] = part[first]
    small = size < SPLIT_MIN_VOXELS
    part[small] = largest[cluster[small]]
    return part


def view_normals(grid: np.ndarray, camera) -> np.ndarray:
    """Unit normals of an organised cloud, facing the camera.

    The cross product of the differences between the points
    :data:`~texrel.defaults.NORMAL_STEP` pixels either side along rows and
    along columns; none where those points lie farther apart than
    :data:`~texrel.defaults.NORMAL_JUMP` times their spacing on a surface
    facing the camera (a depth edge, and the Kinect's flying pixels there).

    Parameters
    ----------
    grid : (H, W, 3) float, world points (NaN where there is no depth).
    camera : Camera

    Returns
    -------
    (H, W, 3) float64, NaN where a neighbour has no depth or lies across an edge.
    """
    s = NORMAL_STEP
    g = np.asarray(grid, np.float64)
    du = np.full_like(g, np.nan)
    dv = np.full_like(g, np.nan)
    du[:, s:-s] = g[:, 2 * s :] - g[:, : -2 * s]
    dv[s:-s] = g[2 * s :] - g[: -2 * s]
    n = np.cross(du, dv)
    eye = g - camera.centre
    with np.errstate(invalid="ignore", divide="ignore"):
        reach = NORMAL_JUMP * np.linalg.norm(eye, axis=-1) * 2 * s / camera.K[0, 0]
        jump = (np.linalg.norm(du, axis=-1) > reach) | (np.linalg.norm(dv, axis=-1) > reach)
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        flip = np.einsum("hwc,hwc->hw", n, eye) > 0
    n[flip] *= -1.0
    n[jump] = np.nan
    return n


def convex_labels(pts: np.ndarray, normals: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Euclidean clusters split where their surface folds inwards (after
    LCCP, Stein et al. 2014, on voxels instead of supervoxels).

    The points are binned in voxels of ``SPLIT_VOXEL`` (never shared by two
    clusters), voxels closer than ``SPLIT_ADJACENT`` are neighbours; each
    voxel's normal is its points' mean, averaged ``CONVEX_SMOOTHING`` times
    with its neighbours'. Neighbours whose normals lie within
    ``CONVEX_FLAT_DEG`` form patches of one smooth surface; two patches join
    where the mean convexity of the connections along their boundary,
    ``(n1 − n2) · (x1 − x2) / |x1 − x2|``, is at least ``CONVEX_MARGIN``: a
    box standing on another meets it in a concave crease, a box's own edges
    and a cylinder's side are convex, and a print does not matter. Voxels of
    depth-edge points only (no normal, :func:`view_normals`) join nothing;
    parts smaller than ``SPLIT_MIN_VOXELS`` join a neighbour as in
    :func:`split_labels`, whose parameters and labels these are, with
    ``normals`` ((n, 3) float unit normals facing the cameras, NaN where
    unknown) in place of the colours.
    """
    return _split(pts, labels, partial(_convex_parts, normals))


def _convex_parts(normals, keep, voxel, centres, edges) -> np.ndarray:
    """(m,) convex parts of the voxels (:func:`convex_labels`)."""
    m = len(centres)
    known = np.isfinite(normals[keep]).all(axis=1)
    sums = np.column_stack(
        [np.bincount(voxel[known], normals[keep][known, c], m) for c in range(3)]
    )
    surface = np.bincount(voxel[known], minlength=m) > 0  # voxels off every depth edge
    nrm = _smoothed(sums, edges, CONVEX_SMOOTHING)
    with np.errstate(invalid="ignore", divide="ignore"):
        nrm = nrm / np.linalg.norm(nrm, axis=1, keepdims=True)
    i, j = edges.T
    d = centres[i] - centres[j]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    convexity = np.einsum("ec,ec->e", nrm[i] - nrm[j], d)
    flat = np.einsum("ec,ec->e", nrm[i], nrm[j]) >= np.cos(np.radians(CONVEX_FLAT_DEG))
    ok = surface[i] & surface[j] & np.isfinite(convexity)
    # patches: voxels of one smooth surface (neighbours' normals within CONVEX_FLAT_DEG)
    patch = _components(m, edges[ok & flat])
    # patches join where their whole boundary is convex on average (a crease
    # between two objects is concave along its length; noise is not)
    a, b = patch[i[ok]], patch[j[ok]]
    across = a != b
    pairs = np.sort(np.column_stack([a[across], b[across]]), axis=1)
    keys, inverse = np.unique(pairs, axis=0, return_inverse=True)
    mean = np.bincount(inverse.ravel(), convexity[ok][across], len(keys)) / np.bincount(
        inverse.ravel(), minlength=len(keys)
    )
    joined = keys[mean >= CONVEX_MARGIN]
    part = _components(patch.max() + 1, joined)[patch] if len(joined) else patch
    return part

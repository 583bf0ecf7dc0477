"""Table removal and object clustering (paper §III-A).

The views' depth is lifted to world points; a RANSAC plane fit finds the
table in each view (so that a few millimetres of calibration error between
units leaves no strip of one unit's table standing above another's), and
the points of every view more than a few millimetres above its table, over
the workspace (the table that every RGBD camera sees, §III-B: the cell's
robots and frame stand outside it), off the colour checker lying on it and
inside an optional crop box, are fused and clustered by Euclidean distance
(Open3D's DBSCAN on every few points of the dense cloud, the rest taking the
label of their nearest clustered neighbour). Clusters with too few points
are noise. Each cluster is
returned as one pixel mask per view, so texlets can be taken from the images.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

import texrel.jit  # noqa: F401  (numba's threading layer)
from texrel.camera import invert_pose
from texrel.capture import Capture
from texrel.colour import srgb_to_lab
from texrel.defaults import (
    CLUSTER_CORE_POINTS,
    CLUSTER_EPS,
    CLUSTER_MIN_POINTS,
    CLUSTER_STRIDE,
    CONVEX_FLAT_DEG,
    CONVEX_MARGIN,
    CONVEX_SMOOTHING,
    NORMAL_JUMP,
    NORMAL_STEP,
    PLANE_DISTANCE,
    PLANE_ITERATIONS,
    PLANE_SCORE_POINTS,
    SEGMENT_SHARE,
    SEGMENT_STRIDE,
    SEGMENTATION,
    SEGMENTATIONS,
    SPLIT_ADJACENT,
    SPLIT_COLOUR,
    SPLIT_LIGHTNESS,
    SPLIT_MIN_VOXELS,
    SPLIT_SMOOTHING,
    SPLIT_VOXEL,
    TABLE_CLEARANCE,
)
from texrel.errors import TexrelError
from texrel.workspace import sees

__all__ = [
    "Cluster",
    "check_segmentation",
    "cluster_labels",
    "convex_labels",
    "fit_plane",
    "over_workspace",
    "segment",
    "segmentation_scores",
    "segmented_instances",
    "split_labels",
    "view_normals",
]


@dataclass(frozen=True, eq=False)
class Cluster:
    """One object candidate: per view name, an (H, W) bool mask of its pixels."""

    masks: dict
    centroid: np.ndarray
    size: int


@njit(cache=True, fastmath=True)
def _plane_inliers(probe, normals, offsets, limit):
    """(k,) int64: for each plane ``normals[h] · p + offsets[h] = 0``, how many
    of the points ``probe`` (3, n) lie within ``limit`` of it (one pass per
    plane, no (n, k) table of distances)."""
    counts = np.zeros(len(normals), np.int64)
    x, y, z = probe[0], probe[1], probe[2]
    for h in range(len(normals)):
        a, b, c, d = normals[h, 0], normals[h, 1], normals[h, 2], offsets[h]
        k = 0
        for i in range(len(x)):
            k += abs(x[i] * a + y[i] * b + z[i] * c + d) <= limit
        counts[h] = k
    return counts


@njit(cache=True)  # no fastmath: NaN (no depth) must compare False
def _above(cloud, normal, d, clearance):
    """Indices of the points of ``cloud`` (n, 3) farther than ``clearance``
    above the plane ``normal · p + d = 0``, in one pass."""
    out = np.empty(len(cloud), np.int64)
    k = 0
    a, b, c = normal[0], normal[1], normal[2]
    for i in range(len(cloud)):
        if cloud[i, 0] * a + cloud[i, 1] * b + cloud[i, 2] * c + d > clearance:
            out[k] = i
            k += 1
    return out[:k]


def fit_plane(pts: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """The dominant plane of a point set by RANSAC, refined by least squares.

    ``PLANE_ITERATIONS`` triples are scored on a fixed subsample of at most
    ``PLANE_SCORE_POINTS`` points; the best plane's inliers (within
    ``PLANE_DISTANCE``) among all points are then fitted by SVD. The result
    depends only on the points and ``rng`` (Open3D's multi-threaded RANSAC
    does not repeat exactly).

    Parameters
    ----------
    pts : (n, 3) float, n >= 3
    rng : numpy Generator

    Returns
    -------
    unit normal (3,) and offset d with normal · p + d = 0 on the plane.
    """
    probe = pts[rng.choice(len(pts), min(len(pts), PLANE_SCORE_POINTS), replace=False)]
    a, b, c = (pts[rng.integers(0, len(pts), PLANE_ITERATIONS)] for _ in range(3))
    normals = np.cross(b - a, c - a)
    length = np.linalg.norm(normals, axis=1)
    ok = length > 1e-12
    normals, a = normals[ok] / length[ok, None], a[ok]
    offsets = -np.einsum("ij,ij->i", normals, a)
    inliers = _plane_inliers(np.ascontiguousarray(probe.T), normals, offsets, PLANE_DISTANCE)
    best = int(np.argmax(inliers))
    near = np.abs(pts @ normals[best] + offsets[best]) <= PLANE_DISTANCE
    centre = pts[near].mean(axis=0)
    normal = np.linalg.svd(pts[near] - centre, full_matrices=False)[2][2]
    return normal, float(-normal @ centre)


def cluster_labels(pts: np.ndarray) -> np.ndarray:
    """Euclidean clusters of a dense cloud.

    DBSCAN (ε = ``CLUSTER_EPS``) runs on every ``CLUSTER_STRIDE``-th point;
    every point then takes the label of its nearest clustered point within ε.

    Parameters
    ----------
    pts : (n, 3) float

    Returns
    -------
    (n,) int labels, -1 for noise.
    """
    import open3d as o3d
    from scipy.spatial import cKDTree

    sub = pts[::CLUSTER_STRIDE]
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(sub))
    sub_labels = np.asarray(cloud.cluster_dbscan(CLUSTER_EPS, CLUSTER_CORE_POINTS))
    labels = np.full(len(pts), -1)
    core = sub_labels >= 0
    if core.any():
        dist, nearest = cKDTree(sub[core]).query(pts, distance_upper_bound=CLUSTER_EPS)
        near = np.isfinite(dist)
        labels[near] = sub_labels[core][nearest[near]]
    return labels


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
    out = np.full(len(pts), -1)
    keep = np.flatnonzero(labels >= 0)
    if not len(keep):
        return out
    voxel, cluster = _voxels(pts[keep], labels[keep])
    m = len(cluster)
    centres = _means(voxel, pts[keep], m)
    lab = srgb_to_lab(_means(voxel, rgb[keep] / 255.0, m)) * [SPLIT_LIGHTNESS, 1.0, 1.0]
    edges = _voxel_edges(centres, cluster)
    smooth = _smoothed(lab, edges, SPLIT_SMOOTHING)
    part = np.empty(m, np.int64)
    connected = _components(m, edges)
    for c in np.unique(connected):
        members = np.flatnonzero(connected == c)
        part[members] = _colour_regions(smooth[members], _local(edges, members, m)) + m * c
    out[keep] = _merged_small(part, edges, cluster)[voxel]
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
    :func:`split_labels`.

    Parameters
    ----------
    pts : (n, 3) float, world.
    normals : (n, 3) float unit normals facing the cameras (NaN: unknown).
    labels : (n,) int Euclidean cluster of each point, -1 for noise.

    Returns
    -------
    (n,) int labels, -1 for noise (where ``labels`` is -1).
    """
    out = np.full(len(pts), -1)
    keep = np.flatnonzero(labels >= 0)
    if not len(keep):
        return out
    voxel, cluster = _voxels(pts[keep], labels[keep])
    m = len(cluster)
    centres = _means(voxel, pts[keep], m)
    known = np.isfinite(normals[keep]).all(axis=1)
    sums = np.column_stack(
        [np.bincount(voxel[known], normals[keep][known, c], m) for c in range(3)]
    )
    surface = np.bincount(voxel[known], minlength=m) > 0  # voxels off every depth edge
    edges = _voxel_edges(centres, cluster)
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
    out[keep] = _merged_small(part, edges, cluster)[voxel]
    return out


def _on_checker(cloud: np.ndarray, checker) -> np.ndarray:
    """(n,) bool: points over the colour checker's board (a clearance around
    it) and within the table clearance of its face."""
    T = invert_pose(checker.world_from_checker)
    local = cloud @ T[:3, :3].T + T[:3, 3]
    half = np.asarray(checker.board_size) / 2 + TABLE_CLEARANCE
    with np.errstate(invalid="ignore"):
        return (
            (np.abs(local[:, 0]) <= half[0])
            & (np.abs(local[:, 1]) <= half[1])
            & (local[:, 2] <= TABLE_CLEARANCE)
        )


def over_workspace(capture: Capture, pts: np.ndarray) -> np.ndarray:
    """Which points stand over table seen by every camera of the capture's
    workspace (its RGBD cameras unless it names others, ``Capture.workspace``).

    This is the paper's workspace (§III-B) without the robot's reach, which
    a dataset does not record.

    Parameters
    ----------
    capture : Capture
    pts : (n, 3) float, world.

    Returns
    -------
    (n,) bool
    """
    foot = np.column_stack([pts[:, :2], np.zeros(len(pts))])
    inside = np.ones(len(pts), bool)
    cameras = capture.workspace
    if cameras is None:
        cameras = [v.camera for v in capture.rgbd_views]
    for camera in cameras:
        inside &= sees(camera, foot, (0.0, np.inf))
    return inside


def check_segmentation(method: str) -> None:
    """Raise a TexrelError naming ``method`` unless it is one of ``SEGMENTATIONS``."""
    if method not in SEGMENTATIONS:
        raise TexrelError(f"segmentation must be one of {', '.join(SEGMENTATIONS)}, got {method!r}")


def segment(
    capture: Capture,
    views=None,
    crop=None,
    seed: int = 0,
    points=None,
    method: str = SEGMENTATION,
) -> list[Cluster]:
    """Find the objects standing on the table.

    Parameters
    ----------
    capture : Capture
    views : sequence of str, optional
        Names of the RGBD views to use (default: all of them).
    crop : (xmin, xmax, ymin, ymax, zmax) in metres, optional
        World box that objects lie in.
    seed : int
        Seeds the RANSAC plane fit.
    points : dict view name -> (H, W, 3) world points, optional
        The views' back-projected depth, when the caller has it already.
    method : {"euclidean", "regions", "convex"}
        The paper's Euclidean clustering, its clusters split into regions of
        one colour (:func:`split_labels`), or split where their surface
        folds inwards (:func:`convex_labels`).

    Returns
    -------
    list of Cluster, largest first; empty when nothing stands on the table.
    """
    check_segmentation(method)
    chosen = [v for v in capture.rgbd_views if views is None or v.name in views]
    if not chosen:
        raise TexrelError(f"capture has no RGBD views named {list(views or [])}")
    clouds = [(points[v.name] if points is not None else v.points()).reshape(-1, 3) for v in chosen]
    pts, owner, pixel, normals = [], [], [], []
    for k, cloud in enumerate(clouds):
        # each view's own table plane, fitted to every k-th point (the table
        # dominates any view): a unit whose calibration is a few mm off sees
        # the table a few mm off, and its table must not stand above the plane
        sample = cloud[::SEGMENT_STRIDE]
        sample = sample[np.isfinite(sample[:, 0])]
        if len(sample) < 3:
            continue
        normal, d = fit_plane(sample, np.random.default_rng([seed, k]))
        if normal[2] < 0:  # the table's normal points up, towards the cameras
            normal, d = -normal, -d
        index = _above(cloud, normal, d, TABLE_CLEARANCE)
        if capture.checker is not None:  # the chart lies on the table: not an object
            index = index[~_on_checker(cloud[index], capture.checker)]
        if crop is not None:
            x0, x1, y0, y1, z1 = crop
            x, y, z = cloud[index].T
            index = index[(x >= x0) & (x <= x1) & (y >= y0) & (y <= y1) & (z <= z1)]
        index = index[over_workspace(capture, cloud[index])]
        pts.append(cloud[index])
        owner.append(np.full(len(index), k))
        pixel.append(index)
        if method == "convex":
            grid = cloud.reshape(*chosen[k].depth.shape, 3)
            normals.append(view_normals(grid, chosen[k].camera).reshape(-1, 3)[index])
    if not pts:
        return []
    pts, owner, pixel = np.vstack(pts), np.concatenate(owner), np.concatenate(pixel)
    if len(pts) < CLUSTER_MIN_POINTS:
        return []
    labels = cluster_labels(pts)
    if method == "regions":
        rgb = np.empty((len(pts), 3), np.uint8)
        for k, view in enumerate(chosen):
            rgb[owner == k] = view.rgb.reshape(-1, 3)[pixel[owner == k]]
        labels = split_labels(pts, rgb, labels)
    elif method == "convex":
        labels = convex_labels(pts, np.vstack(normals), labels)
    clusters = []
    for label in range(labels.max() + 1):
        members = np.flatnonzero(labels == label)
        if len(members) < CLUSTER_MIN_POINTS:
            continue
        masks = {}
        for k, view in enumerate(chosen):
            mask = np.zeros(view.depth.size, bool)
            mask[pixel[members[owner[members] == k]]] = True
            masks[view.name] = mask.reshape(view.depth.shape)
        clusters.append(Cluster(masks, pts[members].mean(axis=0), len(members)))
    return sorted(clusters, key=lambda c: -c.size)


def segmented_instances(
    overlap: np.ndarray, cluster_px: np.ndarray, instance_px: np.ndarray
) -> np.ndarray:
    """(K,) bool: instances held by one cluster, more than half of the
    cluster's pixels and of the instance's (arguments as
    :func:`segmentation_scores`; their number is its ``correct``)."""
    overlap = np.asarray(overlap, np.int64).reshape(len(cluster_px), len(instance_px))
    cluster_px, instance_px = np.asarray(cluster_px), np.asarray(instance_px)
    with np.errstate(divide="ignore", invalid="ignore"):
        of_cluster = overlap / cluster_px[:, None]
        of_instance = np.where(instance_px > 0, overlap / instance_px, 0.0)
    return ((of_cluster > 0.5) & (of_instance > 0.5)).any(axis=0)


def segmentation_scores(
    overlap: np.ndarray, cluster_px: np.ndarray, instance_px: np.ndarray, share=SEGMENT_SHARE
) -> dict:
    """Clusters scored against the ground-truth instances of one capture.

    Parameters
    ----------
    overlap : (C, K) int
        Pixels of cluster c on the visible mask of instance k, over the views.
    cluster_px : (C,) int
        Pixels of each cluster.
    instance_px : (K,) int
        Visible pixels of each instance that have a depth reading.
    share : float
        What part of an instance a cluster must hold to count for it in
        ``merged`` and ``split``.

    Returns
    -------
    dict of int
        ``clusters``, ``instances``; ``correct``: clusters on which one
        instance owns more than half the pixels and which hold more than half
        of that instance's (one to one by construction); ``merged``: clusters
        holding ``share`` or more of two or more instances; ``split``:
        instances of which two or more clusters each hold ``share`` or more.
    """
    overlap = np.asarray(overlap, np.int64).reshape(len(cluster_px), len(instance_px))
    cluster_px, instance_px = np.asarray(cluster_px), np.asarray(instance_px)
    with np.errstate(divide="ignore", invalid="ignore"):
        of_cluster = overlap / cluster_px[:, None]
        of_instance = np.where(instance_px > 0, overlap / instance_px, 0.0)
    holds = of_instance >= share
    return {
        "clusters": len(cluster_px),
        "instances": len(instance_px),
        "correct": int(((of_cluster > 0.5) & (of_instance > 0.5)).any(axis=1).sum()),
        "merged": int((holds.sum(axis=1) >= 2).sum()),
        "split": int((holds.sum(axis=0) >= 2).sum()),
    }

"""Table removal and object clustering (paper §III-A).

The views' depth is lifted to world points; a RANSAC plane fit
(:mod:`texrel.table`) finds the table in each view (so that a few
millimetres of calibration error between units leaves no strip of one
unit's table standing above another's), and the points of every view more
than a few millimetres above its table, over the workspace (the table that
every RGBD camera sees, §III-B: the cell's robots and frame stand outside
it), off the colour checker lying on it and inside an optional crop box,
are fused and clustered by Euclidean distance (Open3D's DBSCAN on every few
points of the dense cloud, the rest taking the label of their nearest
clustered neighbour). Clusters with too few points are noise; the
``regions`` and ``convex`` methods split the rest further
(:mod:`texrel.cluster_split`). Each cluster is returned as one pixel mask
per view, so texlets can be taken from the images, and scored against the
ground truth (:func:`segmentation_scores`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from texrel.capture import Capture
from texrel.cluster_split import convex_labels, split_labels, view_normals
from texrel.defaults import (
    CLUSTER_CORE_POINTS,
    CLUSTER_EPS,
    CLUSTER_MIN_POINTS,
    CLUSTER_STRIDE,
    SEGMENT_SHARE,
    SEGMENT_STRIDE,
    SEGMENTATION,
    SEGMENTATIONS,
    TABLE_CLEARANCE,
)
from texrel.errors import TexrelError
from texrel.table import above_plane, fit_plane, on_checker, over_workspace

__all__ = [
    "Cluster",
    "check_segmentation",
    "cluster_labels",
    "segment",
    "segmentation_scores",
    "segmented_instances",
]


@dataclass(frozen=True, eq=False)
class Cluster:
    """One object candidate: per view name, an (H, W) bool mask of its pixels."""

    masks: dict
    centroid: np.ndarray
    size: int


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
        one colour (:func:`~texrel.cluster_split.split_labels`), or split
        where their surface folds inwards
        (:func:`~texrel.cluster_split.convex_labels`).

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
        index = above_plane(cloud, normal, d, TABLE_CLEARANCE)
        if capture.checker is not None:  # the chart lies on the table: not an object
            index = index[~on_checker(cloud[index], capture.checker)]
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

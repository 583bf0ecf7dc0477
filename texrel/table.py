"""The table under the objects (paper §III-A, §III-B).

A RANSAC plane fit finds the table in a view's world points (one per view,
so that a few millimetres of calibration error between units leaves no
strip of one unit's table standing above another's); the points more than
a few millimetres above it, off the colour checker lying on it and over the
workspace (the table that every RGBD camera sees, §III-B: the cell's robots
and frame stand outside it) are what :func:`texrel.segmentation.segment`
clusters.
"""

from __future__ import annotations

import numpy as np
from numba import njit

import texrel.jit  # noqa: F401  (numba's threading layer)
from texrel.camera import invert_pose
from texrel.capture import Capture
from texrel.defaults import PLANE_DISTANCE, PLANE_ITERATIONS, PLANE_SCORE_POINTS, TABLE_CLEARANCE
from texrel.workspace import sees

__all__ = ["above_plane", "fit_plane", "on_checker", "over_workspace"]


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
def above_plane(cloud, normal, d, clearance):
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


def on_checker(cloud: np.ndarray, checker) -> np.ndarray:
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

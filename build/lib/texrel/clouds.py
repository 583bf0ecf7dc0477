"""Oriented, coloured object point clouds for alignment (paper §V).

An object's cloud is its pixels' 3D points from every view, colour-corrected,
thinned to one point per ``POSE_VOXEL`` cube, with normals fitted to each
view's points and turned towards that view's camera; the views are then
fused and thinned again. Clouds use the :class:`~texrel.texlets.Texlets`
container (points, unit normals, sRGB in [0, 1]).

:class:`References` keeps the training set for pose estimation: each
training sample's signature and its cloud in the object's own frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from texrel.capture import View
from texrel.colour import correct_colours
from texrel.defaults import POSE_NORMAL_NEIGHBOURS, POSE_VOXEL, TOP_PERCENTILE
from texrel.errors import TexrelError
from texrel.texlets import Texlets, fuse

__all__ = ["References", "fuse_clouds", "to_open3d", "top", "view_cloud"]


def to_open3d(cloud: Texlets):
    """An Open3D point cloud with the cloud's points, normals and colours."""
    import open3d as o3d

    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud.pts))
    pc.normals = o3d.utility.Vector3dVector(cloud.normals)
    pc.colors = o3d.utility.Vector3dVector(np.clip(cloud.rgb, 0.0, 1.0))
    return pc


def _texlets(pc) -> Texlets:
    normals = np.asarray(pc.normals)
    normals = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    return Texlets(np.asarray(pc.points).copy(), normals, np.asarray(pc.colors).copy())


def view_cloud(
    view: View, mask: np.ndarray, points: np.ndarray, calibration=None, voxel: float = POSE_VOXEL
) -> Texlets:
    """The object's cloud as one view sees it.

    Parameters
    ----------
    view : View
    mask : (H, W) bool
        The object's pixels.
    points : (H, W, 3) float
        The view's back-projected depth, world frame.
    calibration : Calibration, optional
        Colour correction of the view.
    voxel : float
        Metres per thinning cube.

    Returns
    -------
    Texlets (world frame); empty when the view has no point of the object.
    """
    import open3d as o3d

    keep = mask & np.isfinite(points[..., 0])
    pts = points[keep]
    if len(pts) < POSE_NORMAL_NEIGHBOURS:
        return Texlets(np.empty((0, 3)), np.empty((0, 3)), np.empty((0, 3)))
    rgb = view.rgb[keep] / 255.0
    if calibration is not None:
        rgb = correct_colours(rgb, calibration)
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    pc.colors = o3d.utility.Vector3dVector(rgb)
    pc = pc.voxel_down_sample(voxel)
    pc.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(POSE_NORMAL_NEIGHBOURS))
    pc.orient_normals_towards_camera_location(view.camera.centre)
    return _texlets(pc)


def top(cloud: Texlets) -> float:
    """The ``TOP_PERCENTILE`` of a world-frame cloud's heights (m)."""
    return float(np.percentile(cloud.pts[:, 2], TOP_PERCENTILE))


def fuse_clouds(parts, voxel: float = POSE_VOXEL) -> Texlets:
    """One cloud from the views' clouds, thinned again where they overlap."""
    cloud = fuse(parts)
    if not len(cloud):
        return cloud
    return _texlets(to_open3d(cloud).voxel_down_sample(voxel))


@dataclass(frozen=True, eq=False)
class References:
    """The training set kept for pose estimation (§V, steps 3 and 4).

    ``X`` (n, f) float32 signatures, ``obj_ids`` (n,) int64, ``poses`` (n,
    4, 4) float64 the samples' world_from_object (how the object rested),
    ``offsets`` (n + 1,) int64: sample k's cloud, in its object's frame, is
    rows ``offsets[k]:offsets[k + 1]`` of ``pts`` (N, 3) float32 m,
    ``normals`` (N, 3) float16 and ``rgb`` (N, 3) uint8.
    """

    X: np.ndarray
    obj_ids: np.ndarray
    poses: np.ndarray
    offsets: np.ndarray
    pts: np.ndarray
    normals: np.ndarray
    rgb: np.ndarray

    def __post_init__(self):
        n = len(self.obj_ids)
        shapes = (self.X.shape[:1], self.poses.shape, self.offsets.shape)
        if self.X.ndim != 2 or shapes != ((n,), (n, 4, 4), (n + 1,)):
            raise TexrelError(f"references: X, poses and offsets disagree on {n} samples")
        total = int(self.offsets[-1])
        if any(a.shape != (total, 3) for a in (self.pts, self.normals, self.rgb)):
            raise TexrelError(f"references: pts, normals and rgb must be ({total}, 3)")

    @staticmethod
    def build(X, obj_ids, poses, clouds) -> References:
        """From signatures (n, f), obj ids (n,), poses (n, 4, 4) and n object-frame clouds."""
        clouds = list(clouds)
        offsets = np.concatenate([[0], np.cumsum([len(c) for c in clouds])]).astype(np.int64)
        cat = lambda k: np.vstack([getattr(c, k) for c in clouds] or [np.empty((0, 3))])  # noqa: E731
        return References(
            np.asarray(X, np.float32),
            np.asarray(obj_ids, np.int64),
            np.asarray(poses, np.float64).reshape(-1, 4, 4),
            offsets,
            cat("pts").astype(np.float32),
            cat("normals").astype(np.float16),
            np.clip(np.rint(cat("rgb") * 255.0), 0, 255).astype(np.uint8),
        )

    def arrays(self) -> dict:
        """The fields as a dict of arrays (for saving)."""
        keys = ("X", "obj_ids", "poses", "offsets", "pts", "normals", "rgb")
        return {k: getattr(self, k) for k in keys}

    def cloud(self, k: int) -> Texlets:
        """Sample k's cloud in its object's frame."""
        rows = slice(self.offsets[k], self.offsets[k + 1])
        normals = self.normals[rows].astype(np.float64)
        normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
        return Texlets(self.pts[rows].astype(np.float64), normals, self.rgb[rows] / 255.0)

    @cached_property
    def tops(self) -> np.ndarray:
        """(n,) float: each sample's top, the ``TOP_PERCENTILE`` of its
        points' heights over the table as it rested (world z, m); NaN for a
        sample without points."""
        out = np.full(len(self.obj_ids), np.nan)
        for k in range(len(out)):
            rows = slice(self.offsets[k], self.offsets[k + 1])
            if rows.stop > rows.start:
                z = self.pts[rows].astype(np.float64) @ self.poses[k, 2, :3] + self.poses[k, 2, 3]
                out[k] = np.percentile(z, TOP_PERCENTILE)
        return out

    def distance(self, x: np.ndarray, obj_id: int) -> float:
        """L1 distance from a signature (f,) to the nearest training signature
        of ``obj_id``; inf when the object has no training sample."""
        _, dist = self._distances(obj_id, x)
        return float(dist.min()) if len(dist) else float("inf")

    def nearest(self, obj_id: int, x: np.ndarray, count: int = 1) -> np.ndarray:
        """The ``count`` training samples of ``obj_id`` whose signatures are
        nearest to ``x`` in L1 distance (twice the total variation between
        the normalised histograms), nearest first; empty when the object has
        no training sample."""
        rows, dist = self._distances(obj_id, x)
        return rows[np.argsort(dist, kind="stable")[:count]]

    def _distances(self, obj_id: int, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``obj_id``'s sample rows (k,) and their L1 distances (k,) to ``x``."""
        rows = np.flatnonzero(self.obj_ids == obj_id)
        return rows, np.abs(self.X[rows].astype(np.float64) - x).sum(axis=1)

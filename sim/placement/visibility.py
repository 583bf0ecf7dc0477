"""How much of an object a camera sees past the others (the ``occluding`` layout).

Rays of the object's silhouette's pixels are cast at its mesh and at the
occluders' (Open3D); :func:`visible_fraction` counts those that meet the
object first.
"""

from __future__ import annotations

import numpy as np

from sim.placement.geometry import solid
from texrel.camera import Camera, invert_pose, transform_points

__all__ = ["visible_fraction"]


def visible_fraction(camera: Camera, seen: tuple, occluders: list[tuple]) -> float:
    """Share of an object's silhouette in ``camera`` that other objects leave visible.

    Parameters
    ----------
    camera : Camera
    seen : (ObjectSpec, (4, 4) world_from_object)
    occluders : list of (ObjectSpec, (4, 4) world_from_object)

    Returns
    -------
    float, 0 when the object is out of view.
    """
    import open3d as o3d

    spec, pose = seen
    pts, _ = solid(spec)
    uv, z = camera.project(transform_points(pose, pts))
    ok = np.isfinite(uv).all(axis=1) & (z > 0)
    if not ok.any():
        return 0.0
    lo = np.clip(np.floor(uv[ok].min(axis=0)).astype(int), 0, [camera.width - 1, camera.height - 1])
    hi = np.clip(np.ceil(uv[ok].max(axis=0)).astype(int), 0, [camera.width - 1, camera.height - 1])
    dirs = camera.rays()[lo[1] : hi[1] + 1, lo[0] : hi[0] + 1].reshape(-1, 3)

    def hits(spec, pose) -> np.ndarray:
        T = invert_pose(pose)  # rays into the object's frame: t is unchanged
        origin = np.broadcast_to(transform_points(T, camera.centre[None]), dirs.shape)
        rays = np.hstack([origin, dirs @ T[:3, :3].T]).astype(np.float32)
        return solid(spec)[1].cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()

    t = hits(spec, pose)
    front = np.full(len(dirs), np.inf)
    for other in occluders:
        front = np.minimum(front, hits(*other))
    whole = np.isfinite(t)
    return float((whole & (t < front)).sum() / max(whole.sum(), 1))

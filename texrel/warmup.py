"""Compile texrel's numba kernels once into numba's cache beside their source:
``python -m texrel.warmup`` (``make setup`` runs it).

Each kernel compiles on its first call (``cache=True``) in every process
that finds no cached copy. Here one capture, three RGBD views of a box on a
table cast with Open3D's ray caster, is segmented, described and voted on by
a two-sample forest, which calls every kernel with the types the pipeline
gives them (colour calibration has none: the capture has no checker).
"""

from __future__ import annotations

import numpy as np

from texrel.camera import Camera, look_at
from texrel.capture import Capture, View
from texrel.front_end import Settings, describe
from texrel.training import train

__all__ = ["main", "warm_capture"]

_K = np.array([[580.0, 0.0, 319.5], [0.0, 580.0, 239.5], [0.0, 0.0, 1.0]])
_W, _H = 640, 480


def warm_capture() -> Capture:
    """Three RGBD views (640 × 480) of a red 90 × 50 × 40 mm box on a grey table."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    for size, centre in (((1.2, 1.2, 0.02), (0.0, 0.0, -0.01)), ((0.09, 0.05, 0.04), (0, 0, 0.02))):
        box = o3d.geometry.TriangleMesh.create_box(*size)
        box.translate(np.asarray(centre) - np.asarray(size) / 2)
        scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(box))
    albedo = np.array([[140, 140, 135], [200, 40, 30]], np.uint8)
    views = []
    for k in range(3):
        a = np.radians(90 + 120 * k)
        world_from_camera = look_at([0.7 * np.cos(a), 0.7 * np.sin(a), 0.6], [0.0, 0.0, 0.0])
        camera = Camera(f"kinect{k + 1}", _K, _W, _H, world_from_camera)
        rays = camera.rays("world", np.float32).reshape(-1, 3)
        origins = np.broadcast_to(camera.centre.astype(np.float32), rays.shape)
        hit = scene.cast_rays(o3d.core.Tensor(np.hstack([origins, rays])))
        depth = hit["t_hit"].numpy().reshape(_H, _W).astype(np.float32)
        ids = hit["geometry_ids"].numpy().reshape(_H, _W).clip(0, 1)
        ok = np.isfinite(depth)
        rgb = np.where(ok[..., None], albedo[ids], 0).astype(np.uint8)
        views.append(View(camera, rgb, np.where(ok, depth, np.nan).astype(np.float32)))
    return Capture(tuple(views), "standard")


def main() -> None:
    settings = Settings(calibrate=False)  # no checker in view; calibration compiles nothing
    x = describe(warm_capture(), settings)
    X = np.stack([x, x[::-1]])
    train(X, np.array([1, 2]), settings).votes(X)


if __name__ == "__main__":
    main()

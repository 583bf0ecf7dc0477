"""The default backend: Open3D's RaycastingScene (Embree) with numpy shading.

Primary rays give depth, normals and instances; colour is ambient plus, per
light sample, Lambertian diffuse and a normalised Blinn-Phong specular term,
masked by shadow rays (hard shadows by default, soft with ``soft_shadows``
samples per side of an area light). Albedo comes from each surface's
material, including printed textures. In the spectral colour model each
(surface, light spectrum, camera channel) product is integrated over
wavelength once (:func:`sim.render.scene.part_responses`), so direct light
is exact per channel without rendering wavelength by wavelength. The same
scene answers visibility queries (:meth:`RaycastRenderer.visible_from`),
which the sensor models use for projector shadows and interference.
Embree gets only the rays that may meet a part: a tight oriented box
around each part culls the rest (conservatively; see ``_box``), and
primary rays that surely end on the open table top are intersected
analytically.
"""

from __future__ import annotations

import os

import numba
import numpy as np
import open3d as o3d
from scipy.spatial import ConvexHull

from sim.defaults import BOX_MARGIN, SHADOW_OFFSET, TABLE_THICKNESS
from sim.lighting import light_samples
from sim.render import RenderOutput, RenderScene
from sim.render import _kernels as K
from sim.render.scene import Part, albedo_at, finish_at, part_responses, scene_parts
from texrel.camera import Camera
from texrel.workers import tbb_threads

__all__ = ["RaycastRenderer"]


class RaycastRenderer:
    """Raycasting renderer.

    Parameters
    ----------
    shadows : bool
        Cast shadow rays (off: every light reaches every surface).
    soft_shadows : int
        Samples per side of each area light; 1 gives hard shadows.
    threads : int or None
        Embree threads; None: Open3D's TBB limit in force at each cast
        (:func:`texrel.workers.tbb_threads`: the library threads, and a
        capture's task threads while its cameras run at once), else numba's.
        Embree's own default follows the host, not this process's CPU
        affinity, and oversubscribes a small container (4x slower here).

    After :meth:`prepare`, renders of that scene only read the renderer's
    state, so several cameras may render at once from threads
    (``concurrent``); Open3D keeps the GIL while it casts, the compiled
    shading releases it.
    """

    name = "raycast"
    concurrent = True

    def __init__(self, shadows: bool = True, soft_shadows: int = 1, threads: int | None = None):
        self.shadows, self.soft_shadows = shadows, int(soft_shadows)
        self.threads = threads
        self._scene: RenderScene | None = None
        self._parts: list[Part] = []
        self._rays: o3d.t.geometry.RaycastingScene | None = None

    def _casting(self) -> int:
        """Embree's threads for a cast (see ``threads``)."""
        limit = tbb_threads() or numba.get_num_threads()
        return int(self.threads or min(limit, len(os.sched_getaffinity(0))))

    def prepare(self, scene: RenderScene) -> None:
        """Build the ray-tracing structure of ``scene`` (done once per scene)."""
        if scene is self._scene:
            return
        self._parts = scene_parts(scene)
        self._rays = o3d.t.geometry.RaycastingScene()
        for part in self._parts:
            self._rays.add_triangles(
                o3d.core.Tensor(part.vertices.astype(np.float32)),
                o3d.core.Tensor(part.faces.astype(np.uint32)),
            )
        self._instances = np.array([p.instance for p in self._parts], np.int32)
        self._table = next(k for k, p in enumerate(self._parts) if p.name == "table")
        self._albedo = np.array([p.mean_albedo for p in self._parts], np.float32)
        self._specular = np.array([p.specular for p in self._parts], np.float32)
        self._ir = np.array([p.ir for p in self._parts], np.float32)
        self._shininess = np.array([p.shininess for p in self._parts], np.float32)
        self._patterned = np.array([p.albedo is None for p in self._parts])
        self._varying = [
            k for k, p in enumerate(self._parts) if p.albedo is None or p.finish is not None
        ]
        # A box around each part that can block a ray (the checker's patches
        # in one), the table's first: primary rays meet all but the table's.
        table = self._parts[self._table]
        others = [p for p in self._parts if p is not table and not p.name.startswith("patch_")]
        boxes = [_box(p.vertices, p.world_from_object) for p in [table, *others]]
        patches = [p.vertices for p in self._parts if p.name.startswith("patch_")]
        boxes += [_box(np.concatenate(patches))] if patches else []
        self._boxes = np.array(boxes)
        self._scene = scene

    def visible_from(
        self, sources: np.ndarray, pts: np.ndarray, n: np.ndarray, among=None
    ) -> np.ndarray:
        """Which surface points each source point sees (lights, projectors).

        Parameters
        ----------
        sources : (m, 3) float, world.
        pts, n : (k, 3) float32 surface points and their normals, world.
        among : (m, k) bool, optional
            The pairs to test (default all); the others are False.

        Returns
        -------
        (m, k) bool; a point facing away from a source (n · (source − point)
        <= 0) does not see it.
        """
        sources = np.asarray(sources, np.float32).reshape(-1, 3)
        pts, n = np.asarray(pts, np.float32), np.asarray(n, np.float32)
        offset = np.float32(SHADOW_OFFSET)
        if among is None:
            among = np.ones((len(sources), len(pts)), bool)
        visible, candidates = K.shadow_candidates(pts, n, sources, offset, self._boxes, among)
        test = np.flatnonzero(candidates)  # all sources' rays in one cast
        rays = K.shadow_rays(pts, n, test, sources, offset)
        hits = self._rays.test_occlusions(o3d.core.Tensor(rays), 0.0, 1.0, self._casting())
        visible.reshape(-1)[test] = ~hits.numpy().astype(bool)
        return visible

    def render(self, scene: RenderScene, camera: Camera) -> RenderOutput:
        """Render ``scene`` as ``camera`` sees it."""
        self.prepare(scene)
        h, w = camera.height, camera.width
        centre = camera.centre.astype(np.float32)
        # world directions with camera-frame z = 1: the hit parameter is planar depth
        dirs = camera.rays(dtype=np.float32).reshape(-1, 3)
        # Rays that surely end on the open table top are intersected analytically,
        # rays that surely miss everything are dropped; Embree takes the rest.
        half = self._scene.cell.table_size
        t_table = K.table_hits(
            centre,
            dirs,
            half[0] / 2,
            half[1] / 2,
            TABLE_THICKNESS,
            self._boxes[1:],  # all but the table's
        )
        on_table = t_table > 0
        rest = np.flatnonzero(np.isnan(t_table))
        hits = self._rays.cast_rays(
            _rays(centre, dirs.take(rest, axis=0)), nthreads=self._casting()
        )
        gid = hits["geometry_ids"].numpy()
        found = gid != o3d.t.geometry.RaycastingScene.INVALID_ID
        pts, n, view, part, t, hit = K.surface(
            centre,
            dirs,
            np.flatnonzero(on_table),
            t_table,
            self._table,
            rest[found],
            hits["t_hit"].numpy()[found],
            gid[found],
            hits["primitive_normals"].numpy()[found],
        )
        rgb = self._shade(pts, n, view, part, camera.name)
        R = camera.camera_from_world[:3, :3].astype(np.float32)
        image, depth, normals, instances, ir, specular = K.scatter(
            h * w, hit, rgb, t, n, part, R, self._instances, self._ir, self._specular
        )
        return RenderOutput(
            image.reshape(h, w, 3),
            depth.reshape(h, w),
            normals.reshape(h, w, 3),
            instances.reshape(h, w),
            ir.reshape(h, w),
            specular.reshape(h, w),
        )

    def _shade(self, pts, n, view, part, camera: str) -> np.ndarray:
        """(k, 3) float32 linear signal of camera ``camera`` at hit points
        ``pts`` with normals ``n``."""
        lights = light_samples(self._scene.lighting, self.soft_shadows)
        const, maps = part_responses(self._parts, self._scene.cell, lights.spectra, camera)
        # surfaces whose colour varies: objects coloured on the surface (their
        # albedo per point), a finished table (its reflectance scaled per point)
        point_albedo = np.empty((len(pts), 3), np.float32)
        factor = np.ones(len(pts), np.float32)
        for q in self._varying:
            sel = np.flatnonzero(part == q)
            p = self._parts[q]
            if p.albedo is None:  # (take: a row gather several times faster than indexing)
                point_albedo[sel] = albedo_at(p, pts.take(sel, axis=0), n.take(sel, axis=0))
            else:
                factor[sel] = finish_at(p, pts.take(sel, axis=0))
        visible = np.ones((len(lights.positions), len(pts)), bool)
        if self.shadows:
            visible = self.visible_from(lights.positions, pts, n)
        return K.shade(
            pts,
            n,
            view,
            part,
            const.astype(np.float32),
            self._albedo,
            self._patterned,
            point_albedo,
            factor,
            maps.astype(np.float32),
            self._specular,
            self._shininess,
            lights.positions.astype(np.float32),
            lights.power.astype(np.float32),
            lights.spectrum,
            lights.normals.astype(np.float32),
            visible,
            np.float32(lights.ambient),
            lights.ambient_spectrum,
        )


def _box(points: np.ndarray, pose: np.ndarray | None = None) -> np.ndarray:
    """A tight oriented box around points, grown by ``BOX_MARGIN``.

    The least of the boxes that have one of the points' principal axes, or
    one axis of ``pose``, as an axis and, across it, the rectangle of least
    area around their projection (it has a side along an edge of the
    projection's convex hull). Extents are the points' own projections on
    the axes, so a box holds every point whatever its axes.

    Parameters
    ----------
    points : (n, 3) float
    pose : (4, 4) float or None
        The points' own frame (an object's ``world_from_object``): principal
        axes are arbitrary where variances are nearly equal.

    Returns
    -------
    (5, 3) float64: the centre, the three unit axes (rows), the half extents.
    """
    bases = [np.linalg.eigh(np.cov(points.T))[1].T]
    bases += [pose[:3, :3].T] if pose is not None else []
    boxes = [_box_along(points, b[a], np.delete(b, a, axis=0)) for b in bases for a in range(3)]
    return min(boxes, key=lambda box: np.prod(box[4]))


def _box_along(points: np.ndarray, axis: np.ndarray, across: np.ndarray) -> np.ndarray:
    """:func:`_box` with ``axis`` (3,) as an axis; ``across`` (2, 3): unit
    vectors orthogonal to it and to each other."""
    flat = points @ across.T
    ring = flat[ConvexHull(flat, qhull_options="QJ").vertices]  # joggled: flat sets too
    edge = np.roll(ring, -1, axis=0) - ring
    angle = np.arctan2(edge[:, 1], edge[:, 0])
    c, s = np.cos(angle), np.sin(angle)
    area = np.ptp(ring @ np.stack([c, s]), axis=0) * np.ptp(ring @ np.stack([-s, c]), axis=0)
    best = np.argmin(area)
    axes = np.stack([axis, [c[best], s[best]] @ across, [-s[best], c[best]] @ across])
    local = points @ axes.T
    lo, hi = local.min(axis=0), local.max(axis=0)
    return np.vstack([(lo + hi) / 2 @ axes, axes, (hi - lo) / 2 + BOX_MARGIN])


def _rays(origins: np.ndarray, directions: np.ndarray) -> o3d.core.Tensor:
    rays = np.empty((len(directions), 6), np.float32)
    rays[:, :3], rays[:, 3:] = origins, directions
    return o3d.core.Tensor(rays)

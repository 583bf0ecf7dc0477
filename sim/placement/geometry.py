"""The geometry of posed objects: footprints on the table and distances between surfaces.

A footprint is the convex polygon an object covers on the table
(:func:`footprint`, :func:`polygon_distance`); surface distances are measured
from dense points on one mesh to the other's (Open3D), so that an object
slid towards another (:func:`footprints_meet`, then :func:`close_in`) comes
within a millimetre of it without the two ever crossing.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import trimesh
from shapely.geometry import Polygon

from sim import defaults as D
from sim.objects import ObjectSpec, build_mesh
from texrel.camera import invert_pose, transform_points

__all__ = [
    "MM",
    "close_in",
    "footprint",
    "footprints_meet",
    "polygon_distance",
    "resting_distance",
    "solid",
    "surface_distance",
]

MM = 1e-3  # m per mm


def footprint(hull_world: np.ndarray) -> np.ndarray:
    """(k, 2) float64 counter-clockwise convex polygon of points' (x, y)."""
    from scipy.spatial import ConvexHull

    xy = hull_world[:, :2]
    return xy[ConvexHull(xy).vertices]


def polygon_distance(P: np.ndarray, Q: np.ndarray) -> float:
    """Least distance between two polygons (shapely), 0 when they overlap.

    Parameters
    ----------
    P, Q : (n, 2), (m, 2) float, polygons' vertices in order.
    """
    return float(Polygon(P).distance(Polygon(Q)))


@lru_cache(maxsize=256)
def solid(spec: ObjectSpec):
    """An object's mesh for ray and distance queries, object frame (m):
    (n, 3) float32 vertices and an Open3D RaycastingScene."""
    import open3d as o3d

    mesh = build_mesh(spec)
    verts = (np.asarray(mesh.vertices) * MM).astype(np.float32)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(verts), o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)))
    return verts, scene


@lru_cache(maxsize=256)
def _dense(spec: ObjectSpec) -> np.ndarray:
    """(n, 3) float32 vertices of the object's mesh subdivided until no edge is
    longer than ``CONTACT_EDGE`` (object frame, m): every surface point lies
    within ``CONTACT_EDGE`` of one."""
    mesh = build_mesh(spec)
    dense, _ = trimesh.remesh.subdivide_to_size(
        np.asarray(mesh.vertices) * MM, np.asarray(mesh.faces), D.CONTACT_EDGE
    )
    return dense.astype(np.float32)


def surface_distance(a: ObjectSpec, pose_a, b: ObjectSpec, pose_b) -> float:
    """Distance (m) between two posed objects' surfaces, measured from each
    one's dense points to the other's mesh: at least the true distance and
    at most ``CONTACT_EDGE`` more (0 where they cross)."""
    import open3d as o3d

    b_in_a = transform_points(invert_pose(pose_a) @ pose_b, _dense(b)).astype(np.float32)
    a_in_b = transform_points(invert_pose(pose_b) @ pose_a, _dense(a)).astype(np.float32)
    da = solid(a)[1].compute_distance(o3d.core.Tensor(b_in_a)).numpy().min()
    db = solid(b)[1].compute_distance(o3d.core.Tensor(a_in_b)).numpy().min()
    return float(min(da, db))


@lru_cache(maxsize=256)
def _sampled(spec: ObjectSpec) -> np.ndarray:
    """(n, 3) float32 vertices of the object's mesh and ``PILE_SAMPLES`` points
    drawn on its surface (seeded), object frame (m)."""
    mesh = build_mesh(spec)
    drawn, _ = trimesh.sample.sample_surface(mesh, D.PILE_SAMPLES, seed=0)
    return (np.vstack([mesh.vertices, drawn]) * MM).astype(np.float32)


def resting_distance(a: ObjectSpec, pose_a, b: ObjectSpec, pose_b) -> float:
    """Distance (m) between two posed objects' surfaces measured from each
    one's :func:`_sampled` points to the other's mesh: a quick upper bound,
    close where the surfaces curve away slowly from the contact."""
    import open3d as o3d

    b_in_a = transform_points(invert_pose(pose_a) @ pose_b, _sampled(b)).astype(np.float32)
    a_in_b = transform_points(invert_pose(pose_b) @ pose_a, _sampled(a)).astype(np.float32)
    da = solid(a)[1].compute_distance(o3d.core.Tensor(b_in_a)).numpy().min()
    db = solid(b)[1].compute_distance(o3d.core.Tensor(a_in_b)).numpy().min()
    return float(min(da, db))


def _shifted(pose: np.ndarray, xy) -> np.ndarray:
    out = pose.copy()
    out[:2, 3] += xy
    return out


def footprints_meet(pose_a, hull_a, pose_b, hull_b, direction, clearance=0.0) -> np.ndarray:
    """``pose_b`` moved along the table in ``direction`` (unit (2,), towards
    ``a``) to where the footprints first come within ``clearance`` (m), by
    bisection: they are convex, so their distance is convex in the travel.
    The solids cannot cross before the footprints touch."""
    poly_a = Polygon(footprint(transform_points(pose_a, hull_a)))
    poly_b = footprint(transform_points(pose_b, hull_b))
    lo, hi = 0.0, float(np.linalg.norm(poly_b.mean(axis=0) - np.asarray(poly_a.centroid.coords[0])))
    while hi - lo > D.CONTACT_TOLERANCE:
        mid = (lo + hi) / 2
        if poly_a.distance(Polygon(poly_b + mid * direction)) > clearance:
            lo = mid
        else:
            hi = mid
    return _shifted(pose_b, lo * direction)


def close_in(a, pose_a, b, pose_b, direction) -> np.ndarray:
    """``pose_b`` moved on in ``direction`` until its surface is within
    ``CONTACT_GAP`` + ``CONTACT_EDGE`` of ``a``'s, each step the measured
    distance less that margin, so that the surfaces never cross."""
    travelled, stop = 0.0, D.CONTACT_GAP + D.CONTACT_EDGE
    for _ in range(D.CONTACT_STEPS):
        pose = _shifted(pose_b, travelled * direction)
        gap = surface_distance(a, pose_a, b, pose) - stop
        if gap < D.CONTACT_TOLERANCE:
            break
        travelled += gap
    return pose

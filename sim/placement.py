"""Physics placement of objects on the table (paper §IV-A random poses, §V tables).

An object is released from a random orientation just above the table and
simulated with pybullet until it rests; the resting pose is then turned about
z and moved on the table to a random spot where its footprint lies inside the
workspace. On a flat table this is the same as dropping it there: the rest
state does not depend on where, or at which yaw, the object lands. Tables of
several objects are composed from single rests. Layouts:

- ``separated``: footprints (convex polygons) keep a least gap, so that no
  two objects touch (§V assumes separable clusters);
- ``touching``: objects in pairs, the second of each pair slid along the
  table against the first until their surfaces are within a millimetre
  (sphere tracing on the point-to-mesh distance of densely subdivided
  surfaces, so they never interpenetrate): two resting objects in contact,
  as a feeder leaves them;
- ``occluding``: the shortest object set behind the tallest as one Kinect
  sees it, close enough that less than ``OCCLUDED_VISIBLE`` of its
  silhouette stays visible from that Kinect; the others separated;
- ``pile``: the objects dropped one by one, largest first, each a little off
  the one before and each as it would rest alone, the physics run after each
  drop until everything rests (:meth:`Placer.pile`): some land on others,
  some slide or roll off. A pile that leaves none up on another, or one
  lying on the convex hull of another's hollow rather than on its surface
  (see below), is dropped again, every other time in a random order (a ball
  is no base).

Collision shapes: Bullet primitives for boxes, spheres, cylinders and
capsules, the convex hull otherwise. An object resting on a plane touches
it only on its convex hull, so the rest pose is exact for any shape; in a
pile an object cannot enter another's hollows (a mug's inside, a tube's
bore), as if each were wrapped tight in film.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from itertools import pairwise

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation
from shapely.geometry import Polygon

from sim import defaults as D
from sim.objects import ObjectSpec, build_mesh
from texrel.camera import Camera, invert_pose, transform_points
from texrel.errors import TexrelError
from texrel.workspace import Workspace

__all__ = [
    "LAYOUTS",
    "Placer",
    "Rest",
    "footprint",
    "place_object",
    "place_table",
    "polygon_distance",
    "random_rotation",
    "surface_distance",
    "visible_fraction",
]

MM = 1e-3  # m per mm

LAYOUTS = ("separated", "touching", "occluding", "pile")  # how a table's objects lie


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """(3, 3) float64 rotation drawn uniformly from SO(3) (scipy's ``Rotation.random``)."""
    return Rotation.random(random_state=rng).as_matrix()


@dataclass(frozen=True)
class _Body:
    """Physics description of one object, SI units, in its centre-of-mass frame."""

    kind: str  # box | sphere | cylinder | capsule | hull
    size: tuple[float, ...]
    hull: np.ndarray  # (k, 3) convex hull vertices, object frame (m)
    com_from_object: np.ndarray  # (4, 4)
    mass: float
    inertia: tuple[float, float, float]


def _body(spec: ObjectSpec) -> _Body:
    mesh = build_mesh(spec)
    hull = mesh.convex_hull
    solid = mesh if mesh.is_watertight else hull
    d = dict(spec.dims)
    primitives = {
        "box": lambda: (d["x"] / 2, d["y"] / 2, d["z"] / 2),
        "sphere": lambda: (d["radius"],),
        "cylinder": lambda: (d["radius"], d["height"]),
        "capsule": lambda: (d["radius"], d["length"]),
    }
    mass = D.DENSITY * solid.volume * MM**3
    if spec.family in primitives:
        # Centred and aligned with their principal axes by construction.
        kind, size, com_from_object = spec.family, primitives[spec.family](), np.eye(4)
        inertia = np.diag(solid.moment_inertia)
    else:
        kind, size = "hull", ()
        com_from_object = solid.principal_inertia_transform.copy()
        com_from_object[:3, 3] *= MM
        inertia = solid.principal_inertia_components
    inertia = tuple(float(v) * D.DENSITY * MM**5 for v in inertia)
    return _Body(
        kind, tuple(v * MM for v in size), hull.vertices * MM, com_from_object, float(mass), inertia
    )


@dataclass(frozen=True)
class Rest:
    """An object at rest on the table, its footprint centred near the origin.

    Attributes
    ----------
    world_from_object : (4, 4) float64
    settled : bool
        False when the time limit came before rest.
    sim_time : float
        Simulated seconds.
    contact_gap : float
        Height (m) of the lowest hull point: > 0 hovers, < 0 penetrates.
    trajectory : (k, 2) float64
        (time, centre-of-mass height) per step when recorded, else empty.
    """

    world_from_object: np.ndarray
    settled: bool
    sim_time: float
    contact_gap: float
    trajectory: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))


class Placer:
    """A pybullet physics client (DIRECT, no window) that settles objects.

    Each call starts from a reset world, so a result depends only on its
    arguments. Use as a context manager, or call :meth:`close`.
    """

    def __init__(self):
        import pybullet

        self._pb = pybullet
        self._client = pybullet.connect(pybullet.DIRECT)
        self._bodies: dict[ObjectSpec, _Body] = {}

    def close(self) -> None:
        """Disconnect the physics client."""
        if self._client is not None:
            self._pb.disconnect(self._client)
            self._client = None

    def __enter__(self) -> Placer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _shape(self, body: _Body) -> int:
        pb, cid = self._pb, self._client
        if body.kind == "box":
            return pb.createCollisionShape(pb.GEOM_BOX, halfExtents=body.size, physicsClientId=cid)
        if body.kind == "sphere":
            return pb.createCollisionShape(pb.GEOM_SPHERE, radius=body.size[0], physicsClientId=cid)
        if body.kind in ("cylinder", "capsule"):
            geom = pb.GEOM_CYLINDER if body.kind == "cylinder" else pb.GEOM_CAPSULE
            return pb.createCollisionShape(
                geom, radius=body.size[0], height=body.size[1], physicsClientId=cid
            )
        pts = transform_points(body.com_from_object, body.hull)
        return pb.createCollisionShape(pb.GEOM_MESH, vertices=pts.tolist(), physicsClientId=cid)

    def _reset(self) -> int:
        """An empty world with gravity and the table plane; returns the plane's id."""
        pb, cid = self._pb, self._client
        pb.resetSimulation(physicsClientId=cid)
        pb.setGravity(0, 0, -D.GRAVITY, physicsClientId=cid)
        pb.setTimeStep(D.TIME_STEP, physicsClientId=cid)
        plane = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=cid)
        table = pb.createMultiBody(0, plane, physicsClientId=cid)
        self._material(table)
        return table

    def _material(self, uid: int) -> None:
        self._pb.changeDynamics(
            uid,
            -1,
            lateralFriction=D.FRICTION,
            rollingFriction=D.ROLLING_FRICTION,
            spinningFriction=D.ROLLING_FRICTION,
            restitution=0.0,
            linearDamping=0.0,
            angularDamping=D.ANGULAR_DAMPING,
            collisionMargin=D.COLLISION_MARGIN,
            physicsClientId=self._client,
        )

    def _spawn(self, body: _Body, world_from_object: np.ndarray) -> int:
        """A dynamic body of ``body`` at rest at ``world_from_object``; its id."""
        pb, cid = self._pb, self._client
        world_from_com = world_from_object @ np.linalg.inv(body.com_from_object)
        quat = trimesh.transformations.quaternion_from_matrix(world_from_com)  # w, x, y, z
        uid = pb.createMultiBody(
            body.mass,
            self._shape(body),
            basePosition=world_from_com[:3, 3].tolist(),
            baseOrientation=[quat[1], quat[2], quat[3], quat[0]],
            physicsClientId=cid,
        )
        pb.changeDynamics(uid, -1, localInertiaDiagonal=body.inertia, physicsClientId=cid)
        self._material(uid)
        return uid

    def _pose(self, uid: int, body: _Body) -> np.ndarray:
        """(4, 4) world_from_object of a body now."""
        pos, q = self._pb.getBasePositionAndOrientation(uid, physicsClientId=self._client)
        world_from_com = trimesh.transformations.quaternion_matrix([q[3], q[0], q[1], q[2]])
        world_from_com[:3, 3] = pos
        return world_from_com @ body.com_from_object

    def _run(self, uids, max_time: float, track=None) -> tuple[bool, int]:
        """Step until every body in ``uids`` is calm for ``REST_STEPS`` steps
        (after ``MIN_SETTLE_TIME``) or ``max_time`` passes: (settled, steps).
        ``track``, a list, gets (time, first body's height) per step."""
        pb, cid = self._pb, self._client
        still, steps = 0, 0
        max_steps = round(max_time / D.TIME_STEP)
        min_steps = round(D.MIN_SETTLE_TIME / D.TIME_STEP)
        while steps < max_steps:
            pb.stepSimulation(physicsClientId=cid)
            steps += 1
            if track is not None:
                pos, _ = pb.getBasePositionAndOrientation(uids[0], physicsClientId=cid)
                track.append((steps * D.TIME_STEP, pos[2]))
            calm = True
            for uid in uids:
                lin, ang = pb.getBaseVelocity(uid, physicsClientId=cid)
                if np.linalg.norm(lin) >= D.LINEAR_REST or np.linalg.norm(ang) >= D.ANGULAR_REST:
                    calm = False
                    break
            still = still + 1 if calm else 0
            if still >= D.REST_STEPS and steps >= min_steps:
                return True, steps
        return False, steps

    def settle(
        self,
        spec: ObjectSpec,
        rotation: np.ndarray,
        drop_height: float = D.DROP_HEIGHT,
        record: bool = False,
    ) -> Rest:
        """Release an object above the origin and simulate until it rests.

        Parameters
        ----------
        spec : ObjectSpec
        rotation : (3, 3) float
            Orientation at release.
        drop_height : float
            Gap (m) between its lowest point and the table at release.
        record : bool
            Keep the centre-of-mass height of every step.

        Returns
        -------
        Rest
        """
        body = self._body(spec)
        self._reset()
        start = np.eye(4)
        start[:3, :3] = rotation
        start[2, 3] = drop_height - (body.hull @ np.asarray(rotation).T)[:, 2].min()
        obj = self._spawn(body, start)
        track = [] if record else None
        settled, steps = self._run([obj], D.MAX_SETTLE_TIME, track)
        pose = self._pose(obj, body)
        # Put the footprint's centre at the origin: where it lands does not matter.
        hull_w = transform_points(pose, body.hull)
        pose[:2, 3] -= hull_w[:, :2].mean(axis=0)
        return Rest(
            world_from_object=pose,
            settled=settled,
            sim_time=steps * D.TIME_STEP,
            contact_gap=float(hull_w[:, 2].min()),
            trajectory=np.array(track) if record else np.empty((0, 2)),
        )

    def pile(
        self, specs: Sequence[ObjectSpec], rotations, offsets, gap: float = D.DROP_HEIGHT
    ) -> list[Rest]:
        """Drop objects one by one onto the ones before, each time simulating
        until everything rests.

        Object ``k`` is released at orientation ``rotations[k]`` with its
        lowest point ``gap`` above the pile's highest point and the centre of
        its hull's (x, y) box ``offsets[k]`` from that of object ``k - 1`` as
        it then lies (the first: from the origin).

        Parameters
        ----------
        specs : sequence of ObjectSpec
        rotations : sequence of (3, 3) float
        offsets : (n, 2) float, metres.
        gap : float
            Drop height (m) above the pile.

        Returns
        -------
        list of Rest, in ``specs`` order; the centre of the pile's footprint is
        at the origin, ``settled`` is False for every object when one drop ran
        out of time, ``sim_time`` is the whole pile's and ``contact_gap`` each
        object's lowest point above the table.
        """
        self._reset()
        bodies = [self._body(spec) for spec in specs]
        uids, settled, steps = [], True, 0
        for body, R, xy in zip(bodies, rotations, np.asarray(offsets, float), strict=True):
            hulls = [
                transform_points(self._pose(u, b), b.hull)
                for u, b in zip(uids, bodies[: len(uids)], strict=True)
            ]
            below = hulls[-1][:, :2] if hulls else np.zeros((1, 2))
            top = max((h[:, 2].max() for h in hulls), default=0.0)
            pts = body.hull @ np.asarray(R).T
            start = np.eye(4)
            start[:3, :3] = R
            centre = (below.min(axis=0) + below.max(axis=0)) / 2 + xy
            start[:2, 3] = centre - (pts[:, :2].min(axis=0) + pts[:, :2].max(axis=0)) / 2
            start[2, 3] = top + gap - pts[:, 2].min()
            uids.append(self._spawn(body, start))
            calm, n = self._run(uids, D.MAX_SETTLE_TIME)
            settled, steps = settled and calm, steps + n
        poses = [self._pose(u, b) for u, b in zip(uids, bodies, strict=True)]
        hulls = [transform_points(p, b.hull) for p, b in zip(poses, bodies, strict=True)]
        centre = footprint(np.vstack(hulls)).mean(axis=0)
        for pose in poses:
            pose[:2, 3] -= centre
        return [
            Rest(pose, settled, steps * D.TIME_STEP, float(h[:, 2].min()))
            for pose, h in zip(poses, hulls, strict=True)
        ]

    def hull(self, spec: ObjectSpec) -> np.ndarray:
        """(k, 3) float64 convex hull vertices of the object in its frame (m)."""
        return self._body(spec).hull

    def _body(self, spec: ObjectSpec) -> _Body:
        if spec not in self._bodies:
            self._bodies[spec] = _body(spec)
        return self._bodies[spec]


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


def _moved(pose: np.ndarray, yaw: float, xy) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    turn = np.array([[c, -s, 0, xy[0]], [s, c, 0, xy[1]], [0, 0, 1, 0], [0, 0, 0, 1.0]])
    return turn @ pose


def _spots(ws: Workspace, rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 2) points drawn uniformly over the workspace."""
    i, j = np.nonzero(ws.mask)
    if len(i) == 0:
        raise TexrelError("the workspace is empty: nothing can be placed")
    k = rng.integers(len(i), size=n)
    return np.column_stack([ws.xs[j[k]], ws.ys[i[k]]]) + rng.uniform(-0.5, 0.5, (n, 2)) * ws.step


@lru_cache(maxsize=256)
def _solid(spec: ObjectSpec):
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
    da = _solid(a)[1].compute_distance(o3d.core.Tensor(b_in_a)).numpy().min()
    db = _solid(b)[1].compute_distance(o3d.core.Tensor(a_in_b)).numpy().min()
    return float(min(da, db))


@lru_cache(maxsize=256)
def _sampled(spec: ObjectSpec) -> np.ndarray:
    """(n, 3) float32 vertices of the object's mesh and ``PILE_SAMPLES`` points
    drawn on its surface (seeded), object frame (m)."""
    mesh = build_mesh(spec)
    drawn, _ = trimesh.sample.sample_surface(mesh, D.PILE_SAMPLES, seed=0)
    return (np.vstack([mesh.vertices, drawn]) * MM).astype(np.float32)


def _resting_distance(a: ObjectSpec, pose_a, b: ObjectSpec, pose_b) -> float:
    """Distance (m) between two posed objects' surfaces measured from each
    one's :func:`_sampled` points to the other's mesh: a quick upper bound,
    close where the surfaces curve away slowly from the contact."""
    import open3d as o3d

    b_in_a = transform_points(invert_pose(pose_a) @ pose_b, _sampled(b)).astype(np.float32)
    a_in_b = transform_points(invert_pose(pose_b) @ pose_a, _sampled(a)).astype(np.float32)
    da = _solid(a)[1].compute_distance(o3d.core.Tensor(b_in_a)).numpy().min()
    db = _solid(b)[1].compute_distance(o3d.core.Tensor(a_in_b)).numpy().min()
    return float(min(da, db))


def _shifted(pose: np.ndarray, xy) -> np.ndarray:
    out = pose.copy()
    out[:2, 3] += xy
    return out


def _footprints_meet(pose_a, hull_a, pose_b, hull_b, direction, clearance=0.0) -> np.ndarray:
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


def _close_in(a, pose_a, b, pose_b, direction) -> np.ndarray:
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
    pts, _ = _solid(spec)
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
        return _solid(spec)[1].cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()

    t = hits(spec, pose)
    front = np.full(len(dirs), np.inf)
    for other in occluders:
        front = np.minimum(front, hits(*other))
    whole = np.isfinite(t)
    return float((whole & (t < front)).sum() / max(whole.sum(), 1))


def _pairs(specs, rests, hulls, layout) -> dict[int, int]:
    """Second of each pair -> first: in order for ``touching``; for
    ``occluding`` the shortest object behind the tallest."""
    if layout == "separated":
        return {}
    if layout == "occluding":
        tops = [
            transform_points(r.world_from_object, h)[:, 2].max()
            for r, h in zip(rests, hulls, strict=True)
        ]
        return {int(np.argmin(tops)): int(np.argmax(tops))} if len(specs) > 1 else {}
    return {2 * i + 1: 2 * i for i in range(len(specs) // 2)}


def _candidates(k, partner, placed, specs, rests, hulls, ws, rng, layout, cameras):
    """Poses to try for object ``k``: random spots, or next to its partner;
    each with the direction it still has to slide in to touch it (or None)."""
    if partner is None:
        yaws = rng.uniform(0, 2 * np.pi, D.PLACEMENT_ATTEMPTS)
        for yaw, xy in zip(yaws, _spots(ws, rng, D.PLACEMENT_ATTEMPTS), strict=True):
            yield _moved(rests[k].world_from_object, yaw, xy), None
        return
    anchor, _ = placed[partner]
    centre = transform_points(anchor, hulls[partner])[:, :2].mean(axis=0)
    reach = np.ptp(hulls[partner][:, :2], axis=0).max() + np.ptp(hulls[k][:, :2], axis=0).max()
    for _ in range(D.PLACEMENT_ATTEMPTS):
        yaw = rng.uniform(0, 2 * np.pi)
        if layout == "touching":  # from a random side until the footprints meet
            angle = rng.uniform(0, 2 * np.pi)
            direction = np.array([np.cos(angle), np.sin(angle)])
            start = _moved(rests[k].world_from_object, yaw, centre + reach * direction)
            yield _footprints_meet(anchor, hulls[partner], start, hulls[k], -direction), -direction
        else:  # occluding: from behind the partner, as one camera sees it, up to it
            camera = cameras[rng.integers(len(cameras))]
            away = centre - camera.centre[:2]
            angle = np.arctan2(away[1], away[0]) + np.radians(
                rng.uniform(-1, 1) * D.OCCLUDING_SPREAD
            )
            direction = np.array([np.cos(angle), np.sin(angle)])
            start = _moved(rests[k].world_from_object, yaw, centre + reach * direction)
            pose = _footprints_meet(
                anchor, hulls[partner], start, hulls[k], -direction, D.OCCLUDING_GAP
            )
            visible = visible_fraction(camera, (specs[k], pose), [(specs[partner], anchor)])
            if visible < D.OCCLUDED_VISIBLE:
                yield pose, None


def _arrange(specs, rests, hulls, ws, rng, gap, fixed, layout, cameras) -> list[np.ndarray] | None:
    """One attempt at spots for the resting objects not in ``fixed`` (index ->
    (pose, footprint)), largest first, each second of a pair after its
    partner; None if stuck."""
    pairs = _pairs(specs, rests, hulls, layout)
    free = [k for k in range(len(rests)) if k not in fixed]
    size = {k: np.ptp(hulls[k][:, :2], axis=0).max() for k in free}
    order = sorted((k for k in free if k not in pairs), key=lambda k: -size[k])
    order += [k for k in free if k in pairs]
    placed: dict[int, tuple[np.ndarray, np.ndarray]] = dict(fixed)

    def fits(k, pose, partner) -> np.ndarray | None:
        """Object ``k``'s footprint at ``pose`` if it may lie there, else None."""
        poly = footprint(transform_points(pose, hulls[k]))
        if not ws.contains(poly).all():
            return None
        near = {j: polygon_distance(poly, other) for j, (_, other) in placed.items()}
        if partner is not None and layout == "occluding" and near[partner] < D.OCCLUDING_GAP:
            return None
        return poly if all(d >= gap for j, d in near.items() if j != partner) else None

    for k in order:
        partner = pairs.get(k)
        tries = _candidates(k, partner, placed, specs, rests, hulls, ws, rng, layout, cameras)
        for pose, slide in tries:
            poly = fits(k, pose, partner)
            if poly is not None and slide is not None:  # checked first where it is cheap
                pose = _close_in(specs[partner], placed[partner][0], specs[k], pose, slide)
                poly = fits(k, pose, partner)
            if poly is not None:
                placed[k] = (pose, poly)
                break
        else:
            return None
    return [placed[k][0] for k in range(len(rests))]


def _fixed(specs, rests, hulls, ws, gap, at) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """The objects given a spot: index -> (pose, footprint), each checked to
    lie in the workspace and ``gap`` from the others given one."""
    fixed: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for k, spot in enumerate(at):
        if spot is None:
            continue
        x, y, yaw = spot
        pose = _moved(rests[k].world_from_object, yaw, (x, y))
        poly = footprint(transform_points(pose, hulls[k]))
        name = f"object {specs[k].id} ({specs[k].name}) at ({x:+.3f}, {y:+.3f}) m"
        if not ws.contains(poly).all():
            raise TexrelError(f"{name}: its footprint leaves the workspace")
        for j, (_, other) in fixed.items():
            if polygon_distance(poly, other) < gap:
                raise TexrelError(
                    f"{name}: closer than {gap * 1000:.0f} mm to object {specs[j].id} "
                    f"({specs[j].name})"
                )
        fixed[k] = (pose, poly)
    return fixed


def _rest(placer: Placer, spec: ObjectSpec, rng: np.random.Generator) -> Rest:
    """A settled rest from a random release; a drop that never settles is retried."""
    for _ in range(D.SETTLE_ATTEMPTS):
        rest = placer.settle(spec, random_rotation(rng))
        if rest.settled:
            return rest
    raise TexrelError(
        f"object {spec.id} ({spec.name}) did not come to rest in {D.SETTLE_ATTEMPTS} drops of "
        f"{D.MAX_SETTLE_TIME:g} s"
    )


def _release(placer: Placer, specs, rng: np.random.Generator, shuffle: bool = False):
    """The drop order (largest first, or random with ``shuffle``),
    orientations and offsets for :meth:`Placer.pile`. Each object is dropped
    as it comes to rest alone on the table (:func:`_rest`), turned about the
    vertical at random, so that it lands flat rather than tumbling off; each
    next one over a random point within ``PILE_SPREAD`` of the smaller extent
    of it and the one dropped before."""
    rotations = []
    for spec in specs:
        turn = _moved(np.eye(4), rng.uniform(0, 2 * np.pi), (0.0, 0.0))[:3, :3]
        rotations.append(turn @ _rest(placer, spec, rng).world_from_object[:3, :3])
    extents = [
        float(np.ptp((placer.hull(s) @ R.T)[:, :2], axis=0).max())
        for s, R in zip(specs, rotations, strict=True)
    ]
    order = sorted(range(len(specs)), key=lambda k: -extents[k])
    if shuffle:
        order = [int(k) for k in rng.permutation(len(specs))]
    offsets = np.zeros((len(specs), 2))
    for below, k in pairwise(order):
        r = D.PILE_SPREAD * min(extents[below], extents[k]) * np.sqrt(rng.uniform())
        angle = rng.uniform(0, 2 * np.pi)
        offsets[k] = r * np.array([np.cos(angle), np.sin(angle)])
    return order, [rotations[k] for k in order], offsets[order]


def _supported(specs, poses, rests) -> bool:
    """Whether a settled pile is one: some object lies more than ``PILE_LIFT``
    above the table, and every such object's surface is within
    ``PILE_CONTACT`` of another's (it rests on it, not on the convex hull of
    another's hollow)."""
    lifted = [k for k, r in enumerate(rests) if r.contact_gap > D.PILE_LIFT]
    return bool(lifted) and all(
        min(
            _resting_distance(specs[k], poses[k], specs[j], poses[j])
            for j in range(len(specs))
            if j != k
        )
        <= D.PILE_CONTACT
        for k in lifted
    )


def _pile(placer: Placer, specs, ws: Workspace, rng: np.random.Generator):
    """A ``pile`` table: the objects dropped onto each other, then the pile
    turned and moved as a whole to a random spot where every footprint lies in
    the workspace (the table is flat: where it falls does not matter)."""
    for attempt in range(D.PILE_ATTEMPTS):  # largest first, then in a random order
        order, rotations, offsets = _release(placer, specs, rng, shuffle=attempt % 2 == 1)
        stacked = [specs[k] for k in order]
        rests = placer.pile(stacked, rotations, offsets)
        if not rests[0].settled:
            continue
        poses = [r.world_from_object for r in rests]
        if len(specs) > 1 and not _supported(stacked, poses, rests):
            continue
        hulls = [transform_points(p, placer.hull(s)) for p, s in zip(poses, stacked, strict=True)]
        whole = footprint(np.vstack(hulls))
        whole = np.column_stack([whole, np.zeros(len(whole))])
        yaws = rng.uniform(0, 2 * np.pi, D.PLACEMENT_ATTEMPTS)
        for yaw, xy in zip(yaws, _spots(ws, rng, D.PLACEMENT_ATTEMPTS), strict=True):
            if ws.contains(transform_points(_moved(np.eye(4), yaw, xy), whole)[:, :2]).all():
                placed: list = [None] * len(specs)
                for k, pose in zip(order, poses, strict=True):
                    placed[k] = _moved(pose, yaw, xy)
                return placed, [rests[order.index(k)] for k in range(len(specs))]
    names = ", ".join(f"{s.id} ({s.name})" for s in specs)
    raise TexrelError(
        f"cannot pile objects {names} in the workspace ({ws.area:.3f} m²) after "
        f"{D.PILE_ATTEMPTS} drops: none settled as a pile inside it"
    )


def place_object(
    placer: Placer, spec: ObjectSpec, ws: Workspace, rng: np.random.Generator
) -> tuple[np.ndarray, Rest]:
    """A random resting pose of one object inside the workspace.

    Returns
    -------
    world_from_object : (4, 4) float64
    rest : Rest
        The physics result it came from.
    """
    (pose,), (rest,) = place_table(placer, [spec], ws, rng)
    return pose, rest


def place_table(
    placer: Placer,
    specs: Sequence[ObjectSpec],
    ws: Workspace,
    rng: np.random.Generator,
    gap: float = D.TABLE_GAP,
    at: Sequence | None = None,
    layout: str = "separated",
    cameras: Sequence[Camera] = (),
) -> tuple[list[np.ndarray], list[Rest]]:
    """Random resting poses of several objects, pairwise at least ``gap`` apart
    but for the pairs that ``layout`` puts together.

    Parameters
    ----------
    placer : Placer
    specs : sequence of ObjectSpec
    ws : Workspace
    rng : numpy.random.Generator
    gap : float
        Least distance (m) between any two footprints.
    at : sequence of (x, y, yaw) or None, optional
        Per object, where its centre (the mean of its hull vertices) goes (m) and its turn about
        the vertical (rad); None (or no ``at``): a random spot. Each object
        still rests as physics left it.
    layout : str
        One of :data:`LAYOUTS` (module docstring).
    cameras : sequence of Camera
        The Kinects an ``occluding`` layout hides objects from.

    Returns
    -------
    poses : list of (4, 4) float64 ``world_from_object``, in ``specs`` order.
    rests : list of Rest

    Raises
    ------
    TexrelError
        When the objects do not fit, or a given spot is off the workspace or
        too close to another.
    """
    at = [None] * len(specs) if at is None else list(at)
    if len(at) != len(specs):
        raise TexrelError(f"{len(at)} spots given for {len(specs)} objects")
    if layout not in LAYOUTS:
        raise TexrelError(f"layout must be one of {list(LAYOUTS)}, got {layout!r}")
    if layout != "separated" and any(spot is not None for spot in at):
        raise TexrelError(f"objects are given spots only in a separated layout, not {layout!r}")
    if layout == "occluding" and not cameras:
        raise TexrelError("an occluding layout needs the cameras to hide objects from")
    if layout == "pile":
        return _pile(placer, specs, ws, rng)
    rests = [_rest(placer, spec, rng) for spec in specs]
    hulls = [placer.hull(spec) for spec in specs]
    fixed = _fixed(specs, rests, hulls, ws, gap, at)
    for _ in range(D.TABLE_ATTEMPTS):
        poses = _arrange(specs, rests, hulls, ws, rng, gap, fixed, layout, tuple(cameras))
        if poses is not None:
            return poses, rests
        if layout == "occluding":  # the pair may rest too alike in height: drop them again
            rests = [_rest(placer, spec, rng) for spec in specs]
    names = ", ".join(f"{s.id} ({s.name})" for s in specs)
    raise TexrelError(
        f"cannot place objects {names} in the workspace ({ws.area:.3f} m²) {layout} with a gap "
        f"of {gap * 1000:.0f} mm after {D.TABLE_ATTEMPTS} attempts"
    )

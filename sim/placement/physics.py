"""The pybullet session that settles objects on the table (paper §IV-A random poses).

An object is released from a random orientation just above the table and
simulated with pybullet until it rests (:meth:`Placer.settle`); several
dropped one by one onto each other make a pile (:meth:`Placer.pile`).

Collision shapes: Bullet primitives for boxes, spheres, cylinders and
capsules, the convex hull otherwise. An object resting on a plane touches
it only on its convex hull, so the rest pose is exact for any shape; in a
pile an object cannot enter another's hollows (a mug's inside, a tube's
bore), as if each were wrapped tight in film.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from sim import defaults as D
from sim.objects import ObjectSpec, build_mesh
from sim.placement.geometry import MM, footprint
from texrel.camera import transform_points

__all__ = ["Placer", "Rest", "random_rotation"]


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

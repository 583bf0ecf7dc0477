"""Physics placement of objects on the table (paper §IV-A random poses, §V tables).

An object is released from a random orientation just above the table and
simulated with pybullet until it rests; the resting pose is then turned about
z and moved on the table to a random spot where its footprint lies inside the
workspace. On a flat table this is the same as dropping it there: the rest
state does not depend on where, or at which yaw, the object lands. Tables of
several objects are composed from single rests whose footprints (convex
polygons) keep a least gap, so that no two objects touch (§V assumes
separable clusters).

Collision shapes: Bullet primitives for boxes, spheres, cylinders and
capsules, the convex hull otherwise. An object resting on a plane touches
it only on its convex hull, so the rest pose is exact for any shape.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation
from shapely.geometry import Polygon

from sim import defaults as D
from sim.objects import ObjectSpec, build_mesh
from texrel.camera import transform_points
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
]

MM = 1e-3  # m per mm

LAYOUTS = ("separated",)  # how a table's objects lie: apart by a least gap (§V)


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
        pb, cid = self._pb, self._client
        body = self._body(spec)
        pb.resetSimulation(physicsClientId=cid)
        pb.setGravity(0, 0, -D.GRAVITY, physicsClientId=cid)
        pb.setTimeStep(D.TIME_STEP, physicsClientId=cid)
        plane = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=cid)
        table = pb.createMultiBody(0, plane, physicsClientId=cid)

        start = np.eye(4)
        start[:3, :3] = rotation
        start[2, 3] = drop_height - (body.hull @ np.asarray(rotation).T)[:, 2].min()
        world_from_com = start @ np.linalg.inv(body.com_from_object)
        quat = trimesh.transformations.quaternion_from_matrix(world_from_com)  # w, x, y, z
        obj = pb.createMultiBody(
            body.mass,
            self._shape(body),
            basePosition=world_from_com[:3, 3].tolist(),
            baseOrientation=[quat[1], quat[2], quat[3], quat[0]],
            physicsClientId=cid,
        )
        pb.changeDynamics(obj, -1, localInertiaDiagonal=body.inertia, physicsClientId=cid)
        for b in (table, obj):
            pb.changeDynamics(
                b,
                -1,
                lateralFriction=D.FRICTION,
                rollingFriction=D.ROLLING_FRICTION,
                spinningFriction=D.ROLLING_FRICTION,
                restitution=0.0,
                linearDamping=0.0,
                angularDamping=D.ANGULAR_DAMPING,
                collisionMargin=D.COLLISION_MARGIN,
                physicsClientId=cid,
            )
        still, steps, settled, track = 0, 0, False, []
        max_steps = round(D.MAX_SETTLE_TIME / D.TIME_STEP)
        min_steps = round(D.MIN_SETTLE_TIME / D.TIME_STEP)
        while steps < max_steps:
            pb.stepSimulation(physicsClientId=cid)
            steps += 1
            lin, ang = pb.getBaseVelocity(obj, physicsClientId=cid)
            if record:
                pos, _ = pb.getBasePositionAndOrientation(obj, physicsClientId=cid)
                track.append((steps * D.TIME_STEP, pos[2]))
            calm = np.linalg.norm(lin) < D.LINEAR_REST and np.linalg.norm(ang) < D.ANGULAR_REST
            still = still + 1 if calm else 0
            if still >= D.REST_STEPS and steps >= min_steps:
                settled = True
                break
        pos, q = pb.getBasePositionAndOrientation(obj, physicsClientId=cid)
        world_from_com = trimesh.transformations.quaternion_matrix([q[3], q[0], q[1], q[2]])
        world_from_com[:3, 3] = pos
        pose = world_from_com @ body.com_from_object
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


def _arrange(rests, hulls, ws, rng, gap, fixed) -> list[np.ndarray] | None:
    """One attempt at spots for the resting objects not in ``fixed`` (index ->
    (pose, footprint)), largest first; None if stuck."""
    free = [k for k in range(len(rests)) if k not in fixed]
    order = sorted(free, key=lambda k: -np.ptp(hulls[k][:, :2], axis=0).max())
    placed: dict[int, tuple[np.ndarray, np.ndarray]] = dict(fixed)
    for k in order:
        yaws = rng.uniform(0, 2 * np.pi, D.PLACEMENT_ATTEMPTS)
        spots = _spots(ws, rng, D.PLACEMENT_ATTEMPTS)
        for yaw, xy in zip(yaws, spots, strict=True):
            pose = _moved(rests[k].world_from_object, yaw, xy)
            poly = footprint(transform_points(pose, hulls[k]))
            if not ws.contains(poly).all():
                continue
            if all(polygon_distance(poly, other) >= gap for _, other in placed.values()):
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
) -> tuple[list[np.ndarray], list[Rest]]:
    """Random resting poses of several objects, pairwise at least ``gap`` apart.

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
    rests = [_rest(placer, spec, rng) for spec in specs]
    hulls = [placer.hull(spec) for spec in specs]
    fixed = _fixed(specs, rests, hulls, ws, gap, at)
    for _ in range(D.TABLE_ATTEMPTS):
        poses = _arrange(rests, hulls, ws, rng, gap, fixed)
        if poses is not None:
            return poses, rests
    names = ", ".join(f"{s.id} ({s.name})" for s in specs)
    raise TexrelError(
        f"cannot place objects {names} in the workspace ({ws.area:.3f} m²) with a gap of "
        f"{gap * 1000:.0f} mm after {D.TABLE_ATTEMPTS} attempts"
    )

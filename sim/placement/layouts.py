"""Tables of resting objects on the workspace (paper §IV-A random poses, §V tables).

An object is released from a random orientation just above the table and
simulated with pybullet until it rests (:mod:`sim.placement.physics`); the
resting pose is then turned about z and moved on the table to a random spot
where its footprint lies inside the workspace. On a flat table this is the
same as dropping it there: the rest state does not depend on where, or at
which yaw, the object lands. Tables of several objects are composed from
single rests. Layouts:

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
  (see :mod:`sim.placement.physics`), is dropped again, every other time in
  a random order (a ball is no base).
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import pairwise

import numpy as np

from sim import defaults as D
from sim.objects import ObjectSpec
from sim.placement.geometry import (
    close_in,
    footprint,
    footprints_meet,
    polygon_distance,
    resting_distance,
)
from sim.placement.physics import Placer, Rest, random_rotation
from sim.placement.visibility import visible_fraction
from texrel.camera import Camera, transform_points
from texrel.errors import TexrelError
from texrel.workspace import Workspace

__all__ = ["LAYOUTS", "place_object", "place_table"]

LAYOUTS = ("separated", "touching", "occluding", "pile")  # how a table's objects lie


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
            yield footprints_meet(anchor, hulls[partner], start, hulls[k], -direction), -direction
        else:  # occluding: from behind the partner, as one camera sees it, up to it
            camera = cameras[rng.integers(len(cameras))]
            away = centre - camera.centre[:2]
            angle = np.arctan2(away[1], away[0]) + np.radians(
                rng.uniform(-1, 1) * D.OCCLUDING_SPREAD
            )
            direction = np.array([np.cos(angle), np.sin(angle)])
            start = _moved(rests[k].world_from_object, yaw, centre + reach * direction)
            pose = footprints_meet(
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
                pose = close_in(specs[partner], placed[partner][0], specs[k], pose, slide)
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
            resting_distance(specs[k], poses[k], specs[j], poses[j])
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

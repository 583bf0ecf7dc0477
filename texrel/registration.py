"""Registration of an object model to a scene cluster (paper §V step 4).

Pose hypotheses come, because objects rest on the table (world z up), from
the resting orientations seen in training turned about the vertical in
``POSE_TURN_STEP`` steps, each scored on a sample of the cluster's points.
When no turn fits ``POSE_RANSAC_SKIP`` of that sample (an object leaning or
lying on another), pre-rejective RANSAC on local features adds one
(Open3D's feature-matching RANSAC; FPFH histograms with the points' CIELAB
colour appended; edge-length, distance and normal checkers reject a sampled
triple before it is scored). The best few distinct hypotheses of every
model (the nearest training samples) are refined by point-to-plane ICP,
coarse to fine: all of them by the first round, on the cluster thinned to
``POSE_RANSAC_VOXEL``; only those fitting the thinned cluster within
``POSE_REFINE_MARGIN`` of the best after it (at most ``POSE_REFINE_MOST``)
by the second, on every point; and the one that fits most cluster
points wins (ties go to the best colour correlation, which tells the turns
of a printed object apart). The cluster is aligned to the model, not the
model to the cluster, so the model's unseen side cannot attract
correspondences.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from texrel.camera import invert_pose
from texrel.clouds import to_open3d
from texrel.colour import srgb_to_lab
from texrel.defaults import (
    POSE_COLOUR_WEIGHT,
    POSE_DISTINCT,
    POSE_EDGE_LENGTH,
    POSE_FIT_MARGIN,
    POSE_FPFH_RADIUS,
    POSE_ICP_ITERATIONS,
    POSE_INLIER,
    POSE_NORMAL_ANGLE,
    POSE_RANSAC_CONFIDENCE,
    POSE_RANSAC_ITERATIONS,
    POSE_RANSAC_SKIP,
    POSE_RANSAC_VOXEL,
    POSE_REFINE_MARGIN,
    POSE_REFINE_MOST,
    POSE_REST_TOLERANCE,
    POSE_SCORE_POINTS,
    POSE_TIE,
    POSE_TOP,
    POSE_TURN_STEP,
)
from texrel.texlets import Texlets

__all__ = ["align", "align_all"]


def _features(cloud):
    """FPFH (33 bins, each third summing to 100) with weighted CIELAB appended."""
    import open3d as o3d

    fpfh = o3d.pipelines.registration.compute_fpfh_feature(
        cloud, o3d.geometry.KDTreeSearchParamHybrid(radius=POSE_FPFH_RADIUS, max_nn=100)
    )
    lab = srgb_to_lab(np.asarray(cloud.colors)) * POSE_COLOUR_WEIGHT
    feature = o3d.pipelines.registration.Feature()
    feature.data = np.vstack([np.asarray(fpfh.data), lab.T])
    return feature


def _ransac(source, target, seed: int) -> np.ndarray:
    """object_from_world by pre-rejective RANSAC on FPFH + colour features."""
    import open3d as o3d

    reg = o3d.pipelines.registration
    source = source.voxel_down_sample(POSE_RANSAC_VOXEL)
    target = target.voxel_down_sample(POSE_RANSAC_VOXEL)
    source.normalize_normals()  # thinning averages normals
    target.normalize_normals()
    checkers = [
        reg.CorrespondenceCheckerBasedOnEdgeLength(POSE_EDGE_LENGTH),
        reg.CorrespondenceCheckerBasedOnDistance(POSE_INLIER * 1.5),
        reg.CorrespondenceCheckerBasedOnNormal(np.radians(POSE_NORMAL_ANGLE)),
    ]
    o3d.utility.random.seed(seed)
    result = reg.registration_ransac_based_on_feature_matching(
        source,
        target,
        _features(source),
        _features(target),
        False,
        POSE_INLIER,
        reg.TransformationEstimationPointToPoint(False),
        3,
        checkers,
        reg.RANSACConvergenceCriteria(POSE_RANSAC_ITERATIONS, POSE_RANSAC_CONFIDENCE),
    )
    return np.asarray(result.transformation)


def _rests(given: np.ndarray, axes: bool, tolerance: float = POSE_REST_TOLERANCE) -> np.ndarray:
    """Distinct resting orientations (k, 3, 3): the given ones, then (with
    ``axes``) the six with an axis of the object's frame pointing up; two
    are the same when their up directions (in the object's frame) are
    within ``tolerance`` degrees (the turns about the vertical cover the rest)."""
    ups = [s * np.eye(3)[i] for i in range(3) for s in (1.0, -1.0)] if axes else []
    candidates = list(given) + [_turn_to_up(a) for a in ups]
    kept: list[np.ndarray] = []
    cos = np.cos(np.radians(tolerance))
    for R in candidates:
        if all(R[2] @ K[2] < cos for K in kept):  # row 2: world up in the object's frame
            kept.append(R)
    return np.array(kept)


def _turn_to_up(axis: np.ndarray) -> np.ndarray:
    """The smallest rotation taking the object-frame ``axis`` to world z."""
    return Rotation.align_vectors([[0.0, 0.0, 1.0]], [axis])[0].as_matrix()


def _turns(scene: Texlets, model: Texlets, rests: np.ndarray) -> np.ndarray:
    """world_from_object hypotheses (k, 4, 4): each resting orientation (r, 3,
    3) turned about the vertical, centred on the cluster's footprint, its top
    at the cluster's top (the one part every camera sees)."""
    angles = np.radians(np.arange(0.0, 360.0, POSE_TURN_STEP))
    c, s = np.cos(angles), np.sin(angles)
    Rz = np.zeros((len(angles), 3, 3))
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = c, -s, s, c, 1.0
    R = np.einsum("aij,rjk->arik", Rz, rests).reshape(-1, 3, 3)
    # every posed coordinate of every hypothesis in one (n, 3k) matrix product:
    # the same dot products as k small ones, several times faster
    posed = model.pts @ R.reshape(-1, 3).T
    lo, hi = posed.min(axis=0).reshape(-1, 3), posed.max(axis=0).reshape(-1, 3)
    scene_lo, scene_hi = scene.pts.min(axis=0), scene.pts.max(axis=0)
    T = np.tile(np.eye(4), (len(R), 1, 1))
    T[:, :3, :3] = R
    T[:, :2, 3] = (scene_lo + scene_hi)[:2] / 2.0 - (lo + hi)[:, :2] / 2.0
    T[:, 2, 3] = scene_hi[2] - hi[:, 2]
    return T


def _fits(tree: cKDTree, pts: np.ndarray, hypotheses: np.ndarray) -> np.ndarray:
    """Fraction of ``pts`` (world) within the inlier distance of the model
    under each world_from_object hypothesis (k, 4, 4)."""
    local = (pts[None] - hypotheses[:, None, :3, 3]) @ hypotheses[:, :3, :3]
    dist, _ = tree.query(local.reshape(-1, 3), distance_upper_bound=POSE_INLIER)
    return (dist.reshape(len(hypotheses), -1) <= POSE_INLIER).mean(axis=1)


def _distinct(hypotheses: np.ndarray, fits: np.ndarray) -> list[int]:
    """Up to ``POSE_TOP`` best-fitting hypotheses, each turned at least
    ``POSE_DISTINCT`` degrees from those taken, within ``POSE_FIT_MARGIN``
    of the best fit: the poses a symmetric shape cannot tell apart all get
    refined, so colour can choose among them."""
    order = np.argsort(-fits, kind="stable")
    cos = np.cos(np.radians(POSE_DISTINCT))
    taken: list[int] = []
    for k in order:
        if len(taken) == POSE_TOP or fits[k] < fits[order[0]] - POSE_FIT_MARGIN:
            break
        R = hypotheses[k, :3, :3]
        if all((np.trace(R @ hypotheses[j, :3, :3].T) - 1) / 2 < cos for j in taken):
            taken.append(int(k))
    return taken


def _colour_match(scene: Texlets, model: Texlets, index: np.ndarray, near: np.ndarray) -> float:
    """Correlation of the CIELAB colours of matched scene and model points."""
    if near.sum() < 10:
        return -1.0
    a = srgb_to_lab(scene.rgb[near])
    b = srgb_to_lab(model.rgb[index[near]])
    a, b = a - a.mean(axis=0), b - b.mean(axis=0)
    return float((a * b).sum() / np.sqrt((a * a).sum() * (b * b).sum() + 1e-12))


def _starts(scene: Texlets, source, targets: list, seed: int) -> tuple[list, list]:
    """Each model's best few distinct resting turns (and RANSAC's hypothesis
    where it is asked for and no turn fits): the pool of (model index,
    object_from_world) starting poses, and each model's (Open3D cloud, tree);
    ``source`` is the cluster as an Open3D cloud."""
    rng = np.random.default_rng(seed)
    probe = scene.pts[rng.choice(len(scene), min(POSE_SCORE_POINTS, len(scene)), replace=False)]
    pool, prepared = [], []
    for m, (model, rests, broad) in enumerate(targets):
        target, tree = to_open3d(model), cKDTree(model.pts)
        prepared.append((target, tree))
        hypotheses = _turns(scene, model, _rests(rests, broad))
        fits = _fits(tree, probe, hypotheses)
        if broad and fits.max() < POSE_RANSAC_SKIP:
            found = invert_pose(_ransac(source, target, seed))[None]
            hypotheses = np.concatenate([found, hypotheses])
            fits = np.concatenate([_fits(tree, probe, found), fits])
        pool += [(m, invert_pose(hypotheses[k])) for k in _distinct(hypotheses, fits)]
    return pool, prepared


def _icp(cloud, target, distance: float, T: np.ndarray) -> np.ndarray:
    """One point-to-plane ICP round (object_from_world)."""
    import open3d as o3d

    reg = o3d.pipelines.registration
    return np.asarray(
        reg.registration_icp(
            cloud,
            target,
            distance,
            T,
            reg.TransformationEstimationPointToPlane(),
            reg.ICPConvergenceCriteria(max_iteration=POSE_ICP_ITERATIONS),
        ).transformation
    )


def _first_round(source, pool: list, prepared: list) -> tuple[list, np.ndarray]:
    """Every starting pose after the coarse round (10 mm correspondences on
    the cluster ``source``, an Open3D cloud, thinned to ``POSE_RANSAC_VOXEL``),
    and the cheap score that chooses which go on: the fraction of the thinned
    cluster's points within ``POSE_INLIER`` of the model."""
    coarse = source.voxel_down_sample(POSE_RANSAC_VOXEL)
    pts = np.asarray(coarse.points)
    moved, cheap = [], []
    for m, T in pool:
        target, tree = prepared[m]
        T = _icp(coarse, target, 2.0 * POSE_INLIER, T)
        dist, _ = tree.query(pts @ T[:3, :3].T + T[:3, 3], distance_upper_bound=POSE_INLIER)
        moved.append(T)
        cheap.append(np.mean(dist <= POSE_INLIER))
    return moved, np.array(cheap)


def _chosen(cheap: np.ndarray, margin: float | None, most: int | None) -> list[int]:
    """The pool entries refined to the end: those whose cheap score lies
    within ``margin`` of the best, at most ``most`` of them, best first;
    every entry when ``margin`` is None."""
    order = [int(k) for k in np.argsort(-cheap, kind="stable")]
    if margin is None:
        return sorted(order)
    kept = [k for k in order if cheap[k] >= cheap[order[0]] - margin]
    return kept[:most] if most is not None else kept


def _last_round(scene: Texlets, source, model: Texlets, target, tree, T: np.ndarray) -> tuple:
    """The fine round (``POSE_INLIER`` correspondences on every point of the
    cluster, ``source`` its Open3D cloud): (fit, colour correlation,
    world_from_object)."""
    T = _icp(source, target, POSE_INLIER, T)
    world_from_object = invert_pose(T)
    local = (scene.pts - world_from_object[:3, 3]) @ world_from_object[:3, :3]
    dist, index = tree.query(local, distance_upper_bound=POSE_INLIER)
    near = dist <= POSE_INLIER
    return float(near.mean()), _colour_match(scene, model, index, near), world_from_object


def _winner(refined: list) -> tuple[int, tuple]:
    """(model index, (fit, colour, world_from_object)) of the refined poses
    (model index, result): each model's own best (fits within ``POSE_TIE``
    of its best told apart by colour), then the model whose best fits most
    (the first on a tie)."""
    best = None
    for m in dict.fromkeys(m for m, _ in refined):
        own = [r for n, r in refined if n == m]
        top = max(r[0] for r in own)
        mine = max((r for r in own if r[0] >= top - POSE_TIE), key=lambda r: r[1])
        if best is None or mine[0] > best[1][0]:
            best = (m, mine)
    return best


def align_all(
    scene: Texlets,
    targets: list,
    seed: int = 0,
    margin: float | None = POSE_REFINE_MARGIN,
    most: int | None = POSE_REFINE_MOST,
) -> tuple[int, np.ndarray, float, float, dict]:
    """Pose of an object in a scene cluster from one or more of its models.

    Every model's best distinct hypotheses take the coarse ICP round; those
    whose fit after it lies within ``margin`` of the best (at most ``most``)
    take the fine round, and the best fit wins.

    Parameters
    ----------
    scene : Texlets
        The cluster's cloud, world frame.
    targets : list of (model, rests, broad)
        Each model: its cloud (Texlets, its own frame), the orientations (r,
        3, 3; world from object) the object was seen resting in, and whether
        to add the six axis-up resting orientations and, when no turn fits
        ``POSE_RANSAC_SKIP`` of the scored points, the feature-matching
        RANSAC hypothesis.
    seed : int
        Seeds the RANSAC sampling and the scoring sample.
    margin : float or None
        How much worse than the best a hypothesis may fit after the coarse
        round and still take the fine round (``POSE_REFINE_MARGIN``); None
        refines every hypothesis (the search before 2026-12-24).
    most : int or None
        At most this many take the fine round (``POSE_REFINE_MOST``; None:
        no cap).

    Returns
    -------
    the index of the model aligned; world_from_object (4, 4); its fit
    (fraction of scene points within ``POSE_INLIER`` of the model); its
    score (fraction of model points within ``POSE_INLIER`` of the scene);
    seconds per stage (``hypotheses``, ``icp``).
    """
    t0 = time.perf_counter()
    source = to_open3d(scene)
    pool, prepared = _starts(scene, source, targets, seed)
    t1 = time.perf_counter()
    moved, cheap = _first_round(source, pool, prepared)
    refined = []
    for k in _chosen(cheap, margin, most):
        m = pool[k][0]
        refined.append((m, _last_round(scene, source, targets[m][0], *prepared[m], moved[k])))
    m, (fit, _, world_from_object) = _winner(refined)
    posed = targets[m][0].pts @ world_from_object[:3, :3].T + world_from_object[:3, 3]
    dist, _ = cKDTree(scene.pts).query(posed, distance_upper_bound=POSE_INLIER)
    score = float(np.mean(dist <= POSE_INLIER))
    spent = {"hypotheses": t1 - t0, "icp": time.perf_counter() - t1}
    return m, world_from_object, fit, score, spent


def align(
    scene: Texlets, model: Texlets, rests: np.ndarray, broad: bool = True, seed: int = 0
) -> tuple[np.ndarray, float, float, dict]:
    """Pose of one object model in a scene cluster, every hypothesis refined
    (:func:`align_all` with one model).

    Returns
    -------
    world_from_object (4, 4), its fit, its score and seconds per stage.
    """
    _, pose, fit, score, spent = align_all(scene, [(model, rests, broad)], seed, None)
    return pose, fit, score, spent

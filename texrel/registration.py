"""Registration of an object model to a scene cluster (paper §V step 4).

Pose hypotheses come, because objects rest on the table (world z up), from
the resting orientations seen in training turned about the vertical in
``POSE_TURN_STEP`` steps, each scored on a sample of the cluster's points.
When no turn fits ``POSE_RANSAC_SKIP`` of that sample (an object leaning or
lying on another), pre-rejective RANSAC on local features adds one
(Open3D's feature-matching RANSAC; FPFH histograms with the points' CIELAB
colour appended; edge-length, distance and normal checkers reject a sampled
triple before it is scored). The best few distinct hypotheses are refined
by point-to-plane ICP, coarse to fine (the first round on the cluster
thinned to ``POSE_RANSAC_VOXEL``), and the one that fits most cluster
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
    POSE_REST_TOLERANCE,
    POSE_SCORE_POINTS,
    POSE_TIE,
    POSE_TOP,
    POSE_TURN_STEP,
)
from texrel.texlets import Texlets

__all__ = ["align"]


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


def align(
    scene: Texlets, model: Texlets, rests: np.ndarray, broad: bool = True, seed: int = 0
) -> tuple[np.ndarray, float, float, dict]:
    """Pose of an object model in a scene cluster.

    Parameters
    ----------
    scene : Texlets
        The cluster's cloud, world frame.
    model : Texlets
        The object's cloud, its own frame.
    rests : (r, 3, 3) float
        Orientations (world from object) the object was seen resting in.
    broad : bool
        Add the six axis-up resting orientations and, when no turn fits
        ``POSE_RANSAC_SKIP`` of the scored points, the feature-matching
        RANSAC hypothesis.
    seed : int
        Seeds the RANSAC sampling and the scoring sample.

    Returns
    -------
    world_from_object (4, 4); its fit (fraction of scene points within
    ``POSE_INLIER`` of the model); its score (fraction of model points
    within ``POSE_INLIER`` of the scene); seconds per stage (``hypotheses``,
    ``icp``).
    """
    import open3d as o3d

    reg = o3d.pipelines.registration
    t0 = time.perf_counter()
    source, target = to_open3d(scene), to_open3d(model)
    hypotheses = _turns(scene, model, _rests(rests, broad))
    tree = cKDTree(model.pts)
    rng = np.random.default_rng(seed)
    probe = scene.pts[rng.choice(len(scene), min(POSE_SCORE_POINTS, len(scene)), replace=False)]
    fits = _fits(tree, probe, hypotheses)
    if broad and fits.max() < POSE_RANSAC_SKIP:
        found = invert_pose(_ransac(source, target, seed))[None]
        hypotheses = np.concatenate([found, hypotheses])
        fits = np.concatenate([_fits(tree, probe, found), fits])
    best = _distinct(hypotheses, fits)
    t1 = time.perf_counter()
    coarse = source.voxel_down_sample(POSE_RANSAC_VOXEL)
    refined = []
    for k in best:
        T = invert_pose(hypotheses[k])
        for cloud, distance in ((coarse, 2.0 * POSE_INLIER), (source, POSE_INLIER)):
            T = reg.registration_icp(
                cloud,
                target,
                distance,
                T,
                reg.TransformationEstimationPointToPlane(),
                reg.ICPConvergenceCriteria(max_iteration=POSE_ICP_ITERATIONS),
            ).transformation
        world_from_object = invert_pose(np.asarray(T))
        local = (scene.pts - world_from_object[:3, 3]) @ world_from_object[:3, :3]
        dist, index = tree.query(local, distance_upper_bound=POSE_INLIER)
        near = dist <= POSE_INLIER
        refined.append((near.mean(), _colour_match(scene, model, index, near), world_from_object))
    top = max(fit for fit, _, _ in refined)
    fit, _, world_from_object = max(
        (r for r in refined if r[0] >= top - POSE_TIE), key=lambda r: r[1]
    )
    posed = model.pts @ world_from_object[:3, :3].T + world_from_object[:3, 3]
    dist, _ = cKDTree(scene.pts).query(posed, distance_upper_bound=POSE_INLIER)
    score = float(np.mean(dist <= POSE_INLIER))
    return (
        world_from_object,
        float(fit),
        score,
        {"hypotheses": t1 - t0, "icp": time.perf_counter() - t1},
    )

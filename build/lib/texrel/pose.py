"""Recognition and 6D pose of every object on a table (paper §V).

1. The table is segmented into clusters (separated objects).
2. Each cluster's fused texlets are recognised; a vote share below 0.25
   marks it unknown and stops there.
3. The model to align is the nearest training sample of the recognised
   object (L1 distance between signatures, :meth:`References.nearest`; the
   ``POSE_REFERENCES`` nearest are tried), its cloud in the object's frame;
   or, with ``source="mesh"``, points sampled on the object's mesh.
4. Pose hypotheses come, because objects rest on the table (world z up),
   from the resting orientations seen in training turned about the vertical
   in ``POSE_TURN_STEP`` steps, each scored on a sample of the cluster's
   points. When no turn fits ``POSE_RANSAC_SKIP`` of that sample (an object
   leaning or lying on another), pre-rejective RANSAC on local features
   adds one (Open3D's feature-matching RANSAC; FPFH histograms with the
   points' CIELAB colour appended; edge-length, distance and normal
   checkers reject a sampled triple before it is scored). The best few
   distinct hypotheses are refined by point-to-plane ICP, coarse to fine
   (the first round on the cluster thinned to ``POSE_RANSAC_VOXEL``), and
   the one that fits most cluster points wins (ties go to the best colour
   correlation, which tells the turns of a printed object apart). The
   cluster is aligned to the model, not the model to the cluster, so the
   model's unseen side cannot attract correspondences.
5. Each detection carries obj_id, confidence, world_from_object, the score
   (fraction of model points within ``POSE_INLIER`` of the cluster) and the
   seconds spent per stage.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from texrel.bop import MeshModel
from texrel.camera import invert_pose
from texrel.capture import Capture
from texrel.clouds import References, fuse_clouds, to_open3d, top
from texrel.colour import srgb_to_lab
from texrel.defaults import (
    CANDIDATE_THRESHOLD,
    POSE_COLOUR_WEIGHT,
    POSE_DISTINCT,
    POSE_EDGE_LENGTH,
    POSE_FIT_MARGIN,
    POSE_FPFH_RADIUS,
    POSE_ICP_ITERATIONS,
    POSE_INLIER,
    POSE_MESH_POINTS,
    POSE_MIN_FIT,
    POSE_MIN_SCORE,
    POSE_NORMAL_ANGLE,
    POSE_RANSAC_CONFIDENCE,
    POSE_RANSAC_ITERATIONS,
    POSE_RANSAC_SKIP,
    POSE_RANSAC_VOXEL,
    POSE_REFERENCES,
    POSE_REST_TOLERANCE,
    POSE_SCORE_POINTS,
    POSE_TIE,
    POSE_TOP,
    POSE_TURN_STEP,
    SEGMENTATION,
    TOP_PERCENTILE,
    UNKNOWN_CONFIDENCE,
    UNKNOWN_DISTANCE,
    UNKNOWN_HEIGHT,
    UNKNOWN_SUPPORT,
)
from texrel.errors import TexrelError
from texrel.recognize import Model, signature, table_objects
from texrel.segmentation import Cluster
from texrel.texlets import Texlets

__all__ = [
    "OPEN_SET_RULE",
    "SOURCES",
    "STAGES",
    "Detection",
    "align",
    "estimate",
    "height_error",
    "mesh_cloud",
    "passes_open_set",
]

SOURCES = ("training", "mesh")
STAGES = ("segment", "recognise", "nearest", "hypotheses", "icp")


@dataclass(frozen=True, eq=False)
class Detection:
    """One cluster of a table.

    ``obj_id`` None means unknown (vote share below the threshold); then
    ``world_from_object`` is None too, as it is when there was no model to
    align. ``fit`` is the fraction of the
    cluster's points within ``POSE_INLIER`` of the aligned model, ``score``
    the fraction of the model's points within ``POSE_INLIER`` of the
    cluster. A pose is ``verified`` when what must match does: every
    cluster point lies on a complete mesh (fit ≥ ``POSE_MIN_FIT``), and
    what a training sample saw is seen again (score ≥ ``POSE_MIN_SCORE``).
    An object absent from training may be recognised as something, but its
    pose is then not verified.
    ``reference`` is the training sample aligned (None for a mesh).
    ``novelty`` is the L1 distance of the cluster's signature to the nearest
    training signature of the recognised object (inf when not recognised);
    ``height_error`` the distance (m) of the cluster's top to the nearest
    top of the recognised object's training samples, None when the cluster
    does not stand on the table (lying on another object, its top says
    nothing) or was not recognised. The cluster is ``known`` when it was
    recognised with a vote share of at least ``UNKNOWN_CONFIDENCE``, its
    novelty is at most ``UNKNOWN_DISTANCE`` and its height error, if any,
    at most ``UNKNOWN_HEIGHT`` (open-set rejection beyond the paper's
    threshold).
    ``seconds`` maps each of :data:`STAGES` to the time spent on this
    object (the table's segmentation shared out).
    """

    obj_id: int | None
    confidence: float
    world_from_object: np.ndarray | None
    score: float
    fit: float
    cluster: Cluster
    reference: int | None
    seconds: dict
    verified: bool
    novelty: float = np.inf
    height_error: float | None = None

    @property
    def known(self) -> bool:
        """Recognised confidently, near a training signature, as tall as trained."""
        return self.obj_id is not None and passes_open_set(
            self.confidence, self.novelty, self.height_error
        )


OPEN_SET_RULE = (UNKNOWN_CONFIDENCE, UNKNOWN_DISTANCE, UNKNOWN_HEIGHT)


def passes_open_set(confidence, novelty, height_error, rule=OPEN_SET_RULE) -> bool:
    """The open-set rule on one recognised cluster's cues.

    Parameters
    ----------
    confidence : float
        Its vote share.
    novelty : float or None
        L1 distance to the recognised object's nearest training signature
        (None or inf: not recognised).
    height_error : float or None
        Its top's distance (m) to the nearest trained top (None: not judged).
    rule : (float, float, float or None)
        Least vote share, largest novelty, largest height error (None: no
        height check).
    """
    least, farthest, tallest = rule
    return (
        novelty is not None
        and confidence >= least
        and novelty <= farthest
        and (tallest is None or height_error is None or height_error <= tallest)
    )


def height_error(cloud: Texlets | None, refs: References, obj_id: int | None) -> float | None:
    """How far (m) a cluster's top lies from the nearest top of ``obj_id``'s
    training samples (:attr:`texrel.clouds.References.tops`); None when the
    cluster does not stand on the table (its lowest points, the
    100 - ``TOP_PERCENTILE`` percentile of its heights, above
    ``UNKNOWN_SUPPORT``), is empty, or the object has no training sample.

    Parameters
    ----------
    cloud : Texlets or None
        The cluster's world-frame cloud.
    refs : References
    obj_id : int or None
        The recognised object (None: nothing to compare with).
    """
    if obj_id is None or cloud is None or not len(cloud):
        return None
    if np.percentile(cloud.pts[:, 2], 100 - TOP_PERCENTILE) > UNKNOWN_SUPPORT:
        return None
    tops = refs.tops[refs.obj_ids == obj_id]
    tops = tops[np.isfinite(tops)]
    return float(np.abs(tops - top(cloud)).min()) if len(tops) else None


def mesh_cloud(model: MeshModel, count: int = POSE_MESH_POINTS, seed: int = 0) -> Texlets:
    """Points sampled evenly over a mesh's surface, thinned like a sensed cloud.

    Parameters
    ----------
    model : MeshModel
        A model from :func:`texrel.bop.read_model_ply` (mm).
    count : int
        Number of surface samples (area-weighted, trimesh's
        ``sample_surface``) before thinning.
    seed : int

    Returns
    -------
    Texlets in the object's frame: pts in metres, the faces' normals and the
    vertex colours interpolated at each sample (mid-grey for a model without
    colours).
    """
    import trimesh

    mesh = model.trimesh()
    if not mesh.area > 0:
        raise TexrelError("mesh has no surface to sample")
    pts, face, bary = trimesh.sample.sample_surface(mesh, count, seed=seed, return_barycentric=True)
    if model.colors is None:
        colour = np.full((count, 3), 0.5)
    else:
        corners = model.colors[model.faces[face]].astype(np.float64)
        colour = np.einsum("nk,nkd->nd", bary, corners) / 255.0
    normals = np.asarray(mesh.face_normals)[face]
    return fuse_clouds([Texlets(np.asarray(pts) / 1000.0, normals, colour)])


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


def estimate(
    capture: Capture,
    model: Model,
    source: str = "training",
    meshes: dict | None = None,
    threshold: float = CANDIDATE_THRESHOLD,
    seed: int = 0,
    segmentation: str = SEGMENTATION,
) -> list[Detection]:
    """Recognise and pose every object on a table.

    Parameters
    ----------
    capture : Capture
    model : Model
        A recogniser trained with pose references (both sources use them:
        the training samples' clouds, or how the objects rested).
    source : {"training", "mesh"}
        Align the nearest training sample, or the object's mesh.
    meshes : dict obj_id -> Texlets, optional
        Object-frame models for ``source="mesh"`` (e.g. :func:`mesh_cloud`);
        a recognised object without one gets no pose.
    threshold : float
        Vote share below which a cluster is unknown.
    seed : int
    segmentation : {"euclidean", "regions"}
        How the table is segmented (:func:`texrel.segmentation.segment`).

    Returns
    -------
    list of Detection, largest cluster first; empty for an empty table.
    """
    if source not in SOURCES:
        raise TexrelError(f"model source must be one of {SOURCES}, got {source!r}")
    if model.references is None:
        raise TexrelError("the model holds no training references; retrain it with texrel train")
    t0 = time.perf_counter()
    objects = table_objects(capture, model.settings, clouds=True, segmentation=segmentation)
    share = (time.perf_counter() - t0) / max(len(objects), 1)
    detections = []
    for found in objects:
        t1 = time.perf_counter()
        x = signature(found.texlets, model.settings)
        result = model.classify(x, threshold)
        novelty = np.inf if result.obj_id is None else model.references.distance(x, result.obj_id)
        height = height_error(found.cloud, model.references, result.obj_id)
        t2 = time.perf_counter()
        seconds = dict.fromkeys(STAGES, 0.0) | {"segment": share, "recognise": t2 - t1}
        unposed = Detection(
            result.obj_id,
            result.confidence,
            None,
            0.0,
            0.0,
            found.cluster,
            None,
            seconds,
            False,
            novelty,
            height,
        )
        if result.obj_id is None:
            detections.append(unposed)
            continue
        refs = model.references
        if not (refs.obj_ids == result.obj_id).any():
            raise TexrelError(f"the model holds no training sample of object {result.obj_id}")
        if source == "training":
            nearest = refs.nearest(result.obj_id, x, POSE_REFERENCES)
            candidates = [(int(k), refs.cloud(k), refs.poses[k][None, :3, :3]) for k in nearest]
        elif meshes is not None and result.obj_id in meshes:
            rests = refs.poses[refs.obj_ids == result.obj_id][:, :3, :3]
            candidates = [(None, meshes[result.obj_id], rests)]
        else:  # recognised, but there is no mesh to align: no pose
            seconds["nearest"] = time.perf_counter() - t2
            detections.append(unposed)
            continue
        seconds["nearest"] = time.perf_counter() - t2
        best = None
        for k, (reference, target, rests) in enumerate(candidates):
            # RANSAC and the axis-up rests once per cluster: the other
            # references add their own resting orientation only
            pose, fit, score, spent = align(found.cloud, target, rests, k == 0, seed)
            for key, value in spent.items():
                seconds[key] += value
            if best is None or fit > best[1]:
                best = (pose, fit, score, reference)
        pose, fit, score, reference = best
        verified = fit >= POSE_MIN_FIT if source == "mesh" else score >= POSE_MIN_SCORE
        detections.append(
            Detection(
                result.obj_id,
                result.confidence,
                pose,
                score,
                fit,
                found.cluster,
                reference,
                seconds,
                verified,
                novelty,
                height,
            )
        )
    return detections

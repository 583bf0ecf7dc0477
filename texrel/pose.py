"""Recognition and 6D pose of every object on a table (paper §V).

1. The table is segmented into clusters (separated objects) by the
   recognition front end (:func:`texrel.front_end.table_objects`).
2. Each cluster's fused texlets are recognised; a vote share below 0.25
   marks it unknown and stops there.
3. The models to align are the recognised object's nearest training samples
   or its mesh (:mod:`texrel.pose_targets`).
4. They are registered to the cluster together: resting turns, RANSAC when
   none fits, a coarse ICP round for every hypothesis and a fine one for
   the best few after it (:mod:`texrel.registration`); the best fit wins.
5. Each detection carries obj_id, confidence, world_from_object, the score
   (fraction of model points within ``POSE_INLIER`` of the cluster) and the
   seconds spent per stage.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from texrel.capture import Capture
from texrel.clouds import References, top
from texrel.defaults import (
    CANDIDATE_THRESHOLD,
    POSE_MIN_FIT,
    POSE_MIN_SCORE,
    POSE_REFINE_MARGIN,
    POSE_REFINE_MOST,
    SEGMENTATION,
    TOP_PERCENTILE,
    UNKNOWN_CONFIDENCE,
    UNKNOWN_DISTANCE,
    UNKNOWN_HEIGHT,
    UNKNOWN_SUPPORT,
)
from texrel.errors import TexrelError
from texrel.front_end import signature, table_objects
from texrel.pose_targets import SOURCES, alignment_targets
from texrel.recognize import Model
from texrel.registration import align_all
from texrel.segmentation import Cluster
from texrel.texlets import Texlets

__all__ = [
    "OPEN_SET_RULE",
    "STAGES",
    "Detection",
    "estimate",
    "height_error",
    "passes_open_set",
]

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


def estimate(
    capture: Capture,
    model: Model,
    source: str = "training",
    meshes: dict | None = None,
    threshold: float = CANDIDATE_THRESHOLD,
    seed: int = 0,
    segmentation: str = SEGMENTATION,
    refine: tuple = (POSE_REFINE_MARGIN, POSE_REFINE_MOST),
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
        Object-frame models for ``source="mesh"`` (e.g. :func:`texrel.pose_targets.mesh_cloud`);
        a recognised object without one gets no pose.
    threshold : float
        Vote share below which a cluster is unknown.
    seed : int
    segmentation : {"euclidean", "regions"}
        How the table is segmented (:func:`texrel.segmentation.segment`).
    refine : (float or None, int or None)
        Which hypotheses take the fine ICP round after the coarse one: those
        within this margin of the best fit, at most this many
        (:func:`texrel.registration.align_all`); ``(None, None)`` refines
        every hypothesis, the search before 2026-12-24.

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
        candidates = alignment_targets(model.references, result.obj_id, x, source, meshes)
        seconds["nearest"] = time.perf_counter() - t2
        if not candidates:  # recognised, but there is no mesh to align: no pose
            detections.append(unposed)
            continue
        # RANSAC and the axis-up rests once per cluster: the other
        # references add their own resting orientation only
        targets = [(target, rests, k == 0) for k, (_, target, rests) in enumerate(candidates)]
        m, pose, fit, score, spent = align_all(found.cloud, targets, seed, *refine)
        for key, value in spent.items():
            seconds[key] += value
        reference = candidates[m][0]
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

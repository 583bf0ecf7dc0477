"""Pose estimation on a dataset of tables, scored against its ground truth.

Each detection is matched, one to one, to the ground-truth instance that
owns most of its cluster's pixels (the visible-instance masks of every
view); a cluster on no instance is a false detection. Recognition accuracy
is over matched clusters; pose errors (:mod:`texrel.metrics`) and the
recall in ``pose`` are over clusters recognised as the right object;
``recall_over_all_instances`` and the BOP 2019+ scores (``ar``, ``ar_vsd``,
``ar_mssd``, ``ar_mspd``, overall and per object, measured in the frame
sensor's camera with its depth as VSD's test depth) count every
ground-truth instance of a trained object, missed or misrecognised ones as
failures; unlike BOP's evaluation, which keeps only instances with a visible
fraction of at least 0.1, an instance the frame camera cannot see counts
too (its VSD is 1 whatever the pose). Objects absent from the model's classes count towards the
rejection rate: the share of them reported unknown. A cluster the open-set
rule flags (:attr:`texrel.pose.Detection.known` false) is not reported: it
has no row in ``results.csv`` and no pose is scored for it (its instance
counts as a failure), while ``instances.json`` keeps what the rule weighed.

Outputs: ``results.csv`` (BOP results: ``scene_id,im_id,obj_id,score,R,t,
time``, pose in the frame of one sensor, by default the dataset's first
RGBD sensor in name order (:meth:`~texrel.dataset.BopDataset.rgbd_sensors`),
t in mm, R row-major, time in seconds per image), ``metrics.json`` and
``overlays/*.png`` (the sensor's colour image, the aligned models in
purple, the ground truth outlined in green, unknown and flagged clusters
outlined in red)
and ``instances.json``: per ground-truth instance its object, whether it was
trained, the lighting, its smallest ``visib_fract`` over the RGBD sensors
(BOP's ``scene_gt_info``), whether one cluster holds it (``segmented``: more
than half of the cluster and of the instance), whether a cluster was matched
to it, recognised it and found it ``known``, whether its pose is correct
(ADD(-S) within 0.1 d) and its BOP average recall.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from texrel.bop import write_json, write_png
from texrel.bop_results import PoseRow, write_results
from texrel.camera import invert_pose
from texrel.dataset import BopDataset
from texrel.defaults import SEGMENTATION
from texrel.metrics import (
    bop_scores,
    model_depth,
    mspd,
    mssd,
    pose_errors,
    summarise,
    symmetry_transforms,
    vsd,
)
from texrel.pose import STAGES, Detection, estimate
from texrel.pose_targets import mesh_cloud
from texrel.recognize import Model
from texrel.segmentation import check_segmentation, segmentation_scores, segmented_instances

__all__ = ["bop_errors", "match", "overlay", "run"]
_PURPLE, _GREEN, _RED = (170, 40, 200), (40, 220, 60), (230, 30, 30)


def match(detections: list[Detection], masks: dict) -> list[int]:
    """Ground-truth instance (1-based; 0 = none) of each detection, one to one.

    A detection may take the instance owning most of its cluster's pixels
    (over every view) when they outnumber its pixels on no instance; pairs
    are assigned by overlap, largest first, each instance at most once.

    Parameters
    ----------
    detections : list of Detection
    masks : dict view name -> (H, W) int32 instance map (0 = no object)
    """
    size = 1 + max((int(m.max()) for m in masks.values() if m.size), default=0)
    overlap = np.zeros((len(detections), size), np.int64)
    for d, det in enumerate(detections):
        for name, m in det.cluster.masks.items():
            if name in masks:
                overlap[d] += np.bincount(masks[name][m], minlength=size)[:size]
    pairs = [
        (overlap[d, k], d, k)
        for d in range(len(detections))
        for k in range(1, size)
        if overlap[d, k] > overlap[d, 0]
    ]
    out, taken = [0] * len(detections), set()
    for _, d, k in sorted(pairs, reverse=True):
        if out[d] == 0 and k not in taken:
            out[d] = k
            taken.add(k)
    return out


def overlay(image: np.ndarray, camera, drawn: list, outlines: list) -> np.ndarray:
    """A colour image with models drawn on it (Fig. 18).

    Parameters
    ----------
    image : (H, W, 3) uint8
    camera : Camera
    drawn : list of (n, 3) world points, drawn as purple dots
    outlines : list of ((H, W) bool mask, (r, g, b)), outlined

    Returns
    -------
    (H, W, 3) uint8
    """
    import cv2

    out = np.ascontiguousarray(image // 2 + 64)
    for pts in drawn:
        uv, z = camera.project(pts)
        ok = (z > 0) & np.isfinite(uv).all(axis=1)
        for u, v in np.rint(uv[ok]).astype(int):
            cv2.circle(out, (int(u), int(v)), 1, _PURPLE, -1)
    for mask, colour in outlines:
        contours, _ = cv2.findContours(
            mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE
        )
        cv2.drawContours(out, contours, -1, colour, 1)
    return out


def run(
    dataset: BopDataset,
    model: Model,
    source: str,
    out: Path,
    log=None,
    frame: str | None = None,
    segmentation: str = SEGMENTATION,
) -> dict:
    """Estimate and score the poses of every table of a dataset.

    Parameters
    ----------
    dataset : BopDataset
        Multi-object tables (ground truth and ``models/``).
    model : Model
        A model trained with pose references.
    source : {"training", "mesh"}
    out : Path
        Folder for ``results.csv``, ``metrics.json`` and ``overlays/``.
    log : callable, optional
        Gets a line per table.
    frame : str, optional
        The sensor whose camera frame the results use and whose image the
        overlays show; default the dataset's first RGBD sensor.
    segmentation : {"euclidean", "regions"}
        How each table is segmented (:func:`texrel.segmentation.segment`).

    Returns
    -------
    The metrics written to ``metrics.json``.
    """
    check_segmentation(segmentation)
    frame = frame or dataset.rgbd_sensors()[0]
    infos = dataset.models_info()
    read, clouds = {}, {}

    def mesh(obj_id):  # each model is read once
        if obj_id not in read:
            read[obj_id] = dataset.model(obj_id)
        return read[obj_id]

    def cloud(obj_id):
        if obj_id not in clouds:
            clouds[obj_id] = mesh_cloud(mesh(obj_id))
        return clouds[obj_id]

    known = {int(c) for c in model.classes}
    meshes = {o: cloud(o) for o in sorted(known & set(infos))} if source == "mesh" else None
    records, rows, images, overlays, targets, instances, width = [], [], [], {}, [], [], 0
    segmented = []
    for scene_id in dataset.scene_ids():
        for im_id in dataset.image_ids(scene_id):
            sample = dataset.read(scene_id, im_id)
            t0 = time.perf_counter()
            detections = estimate(sample.capture, model, source, meshes, segmentation=segmentation)
            seconds = time.perf_counter() - t0
            images.append(seconds)
            owners = match(detections, sample.truth.masks)
            overlaps = _overlaps(detections, sample)
            segmented.append(segmentation_scores(*overlaps))
            view = sample.capture.view(frame)
            camera, rgb, width = view.camera, view.rgb, view.camera.width
            drawn, outlines = [], []
            for det, owner in zip(detections, owners, strict=True):
                truth = sample.truth.objects[owner - 1] if owner else None
                rec = {
                    "scene_id": scene_id,
                    "im_id": im_id,
                    "obj_id": det.obj_id,
                    "gt_obj_id": truth.obj_id if truth else None,
                    "instance": owner,
                    "confidence": det.confidence,
                    "score": det.score,
                    "fit": det.fit,
                    "verified": det.verified,
                    "known": det.known,
                    "novelty": det.novelty if np.isfinite(det.novelty) else None,
                    "height_error": det.height_error,
                    "seconds": det.seconds,
                }
                if det.world_from_object is not None and det.known:  # reported
                    T = invert_pose(camera.world_from_camera) @ det.world_from_object
                    rows.append(
                        PoseRow(
                            scene_id,
                            im_id,
                            det.obj_id,
                            det.score,
                            T[:3, :3],
                            T[:3, 3] * 1000.0,
                            seconds,
                        )
                    )
                    T = det.world_from_object
                    if det.obj_id in infos:  # the tables' models hold the objects on them
                        drawn.append(cloud(det.obj_id).pts @ T[:3, :3].T + T[:3, 3])
                    if truth is not None and truth.obj_id == det.obj_id:
                        args = (det.world_from_object, truth.world_from_object)
                        info = infos[det.obj_id]
                        rec["errors"] = pose_errors(*args, mesh(det.obj_id).pts / 1000.0, info)
                        rec["bop"] = bop_errors(*args, mesh(det.obj_id), info, view)
                elif frame in det.cluster.masks:  # unknown or flagged
                    outlines.append((det.cluster.masks[frame], _RED))
                records.append(rec)
            mine = {r["instance"]: r for r in records[len(records) - len(owners) :]}
            whole = segmented_instances(*overlaps)
            fractions = list(dataset.visible_fractions(scene_id, im_id).values())
            conditions = dataset.read_conditions(scene_id, im_id)
            for k, o in enumerate(sample.truth.objects, start=1):
                rec = mine.get(k, {})
                targets.append((o.obj_id, rec.get("bop")))
                instances.append(
                    {
                        "scene_id": scene_id,
                        "im_id": im_id,
                        "instance": k,
                        "obj_id": o.obj_id,
                        "trained": o.obj_id in known,
                        "lighting": sample.capture.lighting,
                        "conditions": conditions,
                        "visib_fract": min((float(f[k - 1]) for f in fractions), default=None),
                        "segmented": bool(whole[k - 1]),
                        "clustered": bool(rec),
                        "recognised": bool(rec) and rec["obj_id"] == o.obj_id,
                        "known": bool(rec.get("known")),
                        # what the open-set rule weighed (Detection.known), the pose's fit and score
                        **{
                            k: rec.get(k)
                            for k in ("confidence", "novelty", "height_error", "fit", "score")
                        },
                        "pose_correct": bool(rec.get("errors", {}).get("correct")),
                        "ar": bop_scores([rec.get("bop")], width)["ar"],
                    }
                )
            truth_map = sample.truth.masks.get(frame)
            if truth_map is not None:
                outlines += [(truth_map == k + 1, _GREEN) for k in range(len(sample.truth.objects))]
            overlays[f"{scene_id:06d}_{im_id:06d}.png"] = overlay(rgb, camera, drawn, outlines)
            if log:
                found = len(detections)
                log(f"pose: scene {scene_id} image {im_id}: {found} clusters, {seconds:.2f} s")
    metrics = {"frame": frame, **_metrics(records, known, images, source, targets, width)}
    # open-set rejection: distractors' clusters and the trained objects held
    # whole by one cluster (all, and those recognised right) that the rule
    # flags unknown (Detection.known)
    distractors = [i for i in instances if not i["trained"] and i["clustered"]]
    whole = [i for i in instances if i["trained"] and i["segmented"] and i["clustered"]]
    metrics["distractors_flagged"] = _share([not i["known"] for i in distractors])
    metrics["known_flagged"] = _share([not i["known"] for i in whole])
    metrics["right_flagged"] = _share([not i["known"] for i in whole if i["recognised"]])
    counts = ("clusters", "instances", "correct", "merged", "split")
    totals = {k: sum(s[k] for s in segmented) for k in counts}
    metrics["segmentation"] = totals | {
        "method": segmentation,
        "precision": totals["correct"] / totals["clusters"] if totals["clusters"] else None,
        "recall": totals["correct"] / totals["instances"] if totals["instances"] else None,
    }
    _write(out, rows, metrics, overlays, instances)
    return metrics


def _share(flags: list[bool]) -> float | None:
    return float(np.mean(flags)) if flags else None


def _overlaps(detections: list[Detection], sample) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixels of each cluster on each instance (C, K), of each cluster (C,)
    and of each instance with depth (K,), over the RGBD views
    (:func:`texrel.segmentation.segmentation_scores`' inputs)."""
    n = len(sample.truth.objects)
    overlap = np.zeros((len(detections), n), np.int64)
    instance_px = np.zeros(n, np.int64)
    for view in sample.capture.rgbd_views:
        truth = sample.truth.masks.get(view.name)
        if truth is None or view.depth is None:
            continue
        seen = np.where(np.isfinite(view.depth), truth, 0)
        instance_px += np.bincount(seen.ravel(), minlength=n + 1)[1 : n + 1]
        for d, det in enumerate(detections):
            if view.name in det.cluster.masks:
                overlap[d] += np.bincount(seen[det.cluster.masks[view.name]], minlength=n + 1)[1:]
    cluster_px = np.array([sum(int(m.sum()) for m in d.cluster.masks.values()) for d in detections])
    return overlap, cluster_px.reshape(len(detections)), instance_px


def bop_errors(T_est, T_gt, mesh, info: dict, view) -> dict:
    """The BOP 2019+ errors of one estimate in a view's camera.

    Parameters
    ----------
    T_est, T_gt : (4, 4) float
        world_from_object, metres.
    mesh : texrel.bop.MeshModel
    info : dict
        Its ``models_info.json`` entry.
    view : View
        The camera the errors are measured in; its depth is the test depth
        of VSD (none: the model is visible wherever it projects).

    Returns
    -------
    dict of ``mssd`` (mm), ``mspd`` (px), ``vsd`` (one error per τ of
    ``BOP_FRACTIONS``) and ``diameter`` (mm), as :func:`texrel.metrics.bop_scores` reads.
    """
    camera = view.camera
    syms = symmetry_transforms(info)
    pts = mesh.pts / 1000.0
    c_est, c_gt = camera.camera_from_world @ T_est, camera.camera_from_world @ T_gt
    test = view.depth if view.depth is not None else np.full((camera.height, camera.width), np.nan)
    depths = [model_depth(mesh, camera, T) for T in (T_est, T_gt)]
    diameter = float(info["diameter"])
    return {
        "mssd": mssd(T_est, T_gt, pts, syms),
        "mspd": mspd(c_est, c_gt, pts, syms, camera.K),
        "vsd": vsd(*depths, test, camera, diameter).tolist(),
        "diameter": diameter,
    }


def _stage_stats(records: list[dict]) -> dict:
    posed = [r for r in records if r["obj_id"] is not None]
    out = {}
    for stage in (*STAGES, "total"):
        values = np.array(
            [sum(r["seconds"].values()) if stage == "total" else r["seconds"][stage] for r in posed]
        )
        if len(values):
            out[stage] = {
                "median": float(np.median(values)),
                "p95": float(np.percentile(values, 95)),
            }
    return out


def _metrics(
    records: list[dict], known: set, images: list[float], source: str, targets: list, width: int
) -> dict:
    """Recognition, pose and BOP figures; ``targets`` lists each ground-truth
    instance's (obj_id, BOP errors or None when it got no right pose)."""
    matched = [r for r in records if r["gt_obj_id"] is not None]
    in_training = [r for r in matched if r["gt_obj_id"] in known]
    absent = [r for r in matched if r["gt_obj_id"] not in known]
    right = [r for r in in_training if r["obj_id"] == r["gt_obj_id"]]
    errors = [r["errors"] for r in right if "errors" in r]
    trained = [o for o, _ in targets if o in known]
    per_object = {}
    for obj_id in sorted(set(trained)):  # every trained object on the tables, found or not
        mine = [r for r in in_training if r["gt_obj_id"] == obj_id]
        good = [r["errors"] for r in mine if r["obj_id"] == obj_id and "errors" in r]
        per_object[str(obj_id)] = {
            "clusters": len(mine),
            "recognised": len(good),
            **summarise(good),
            **bop_scores([e for o, e in targets if o == obj_id], width),
        }
    return {
        "source": source,
        "images": len(images),
        "clusters": len(records),
        "false_clusters": len(records) - len(matched),
        "recognition_accuracy": len(right) / len(in_training) if in_training else None,
        "unknown_rejection_rate": (
            float(np.mean([r["obj_id"] is None for r in absent])) if absent else None
        ),
        "unknown_rejected_or_flagged": (
            float(np.mean([not r["verified"] for r in absent])) if absent else None
        ),
        "false_flags": (float(np.mean([not r["verified"] for r in right])) if right else None),
        "absent_clusters": len(absent),
        "pose": summarise(errors),
        "instances": len(targets),
        "trained_instances": len(trained),
        **bop_scores([e for o, e in targets if o in known], width),
        "recall_over_all_instances": (
            sum(e["correct"] for e in errors) / len(trained) if trained else None
        ),
        "per_object": per_object,
        "seconds_per_object": _stage_stats(records),
        "seconds_per_image": {
            "median": float(np.median(images)) if images else None,
            "p95": float(np.percentile(images, 95)) if images else None,
        },
    }


def _write(out: Path, rows: list, metrics: dict, overlays: dict, instances: list) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "overlays").mkdir(exist_ok=True)
    for old in (out / "overlays").glob("*.png"):  # a run's overlays are its own
        old.unlink()
    write_results(out / "results.csv", rows)
    for name, image in overlays.items():
        write_png(out / "overlays" / name, image)
    write_json(out / "metrics.json", metrics)
    write_json(out / "instances.json", instances)

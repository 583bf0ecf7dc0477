"""Assertions and figures for tests of a recognition and pose set-up (paper §V).

A test holds what a cell found on a table (the :class:`~texrel.pose.Detection`
list of :func:`texrel.pose.estimate`, or the :class:`~texrel.recognize.Recognition`
of a single-object capture) against its :class:`~texrel.capture.GroundTruth`.
Detections are paired with ground-truth instances by their masks
(:func:`texrel.harness.pose_eval.match`); a failed assertion names, per instance, the
object expected and the one found, its confidence and its errors. Pose errors
are those of :func:`texrel.metrics.pose_errors` (symmetry-aware rotation and
translation, ADD(-S) as a fraction of the model's diameter).

The models are a BOP ``models/`` folder (:func:`read_models`), so the same
checks run on a simulated cell and on a real one.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from texrel.bop import MeshModel, read_json, read_model_ply
from texrel.capture import Capture, GroundTruth
from texrel.errors import TexrelError
from texrel.harness.pose_eval import bop_errors, match
from texrel.metrics import bop_scores, pose_errors
from texrel.pose import STAGES, Detection
from texrel.recognize import Recognition

__all__ = ["ObjectModel", "assert_pose", "assert_recognised", "figures", "read_models"]


@dataclass(frozen=True, eq=False)
class ObjectModel:
    """An object's ``mesh`` and its ``models_info.json`` entry (``diameter`` mm, symmetries)."""

    mesh: MeshModel
    info: dict

    @property
    def pts(self) -> np.ndarray:
        """(n, 3) float64 model points, metres."""
        return self.mesh.pts / 1000.0


def read_models(folder) -> dict[int, ObjectModel]:
    """Every model of a BOP ``models/`` folder (``models_info.json`` and
    ``obj_XXXXXX.ply``), keyed by obj_id."""
    folder = Path(folder)
    infos = read_json(folder / "models_info.json")
    out = {}
    for key, info in infos.items():
        obj_id = int(key)
        out[obj_id] = ObjectModel(read_model_ply(folder / f"obj_{obj_id:06d}.ply"), info)
    return out


def _wanted(truth: GroundTruth, obj_ids) -> list[int]:
    """The 1-based instances to check: every one, or those of ``obj_ids``."""
    present = [o.obj_id for o in truth.objects]
    if obj_ids is None:
        return list(range(1, len(present) + 1))
    obj_ids = [obj_ids] if isinstance(obj_ids, int | np.integer) else list(obj_ids)
    if not obj_ids:
        raise TexrelError("obj_id: an empty list checks nothing")
    missing = sorted(set(obj_ids) - set(present))
    if missing:
        raise TexrelError(f"obj_id {missing}: not on the table (it holds objects {present})")
    return [k for k, o in enumerate(truth.objects, start=1) if o.obj_id in obj_ids]


def _paired(result, truth: GroundTruth) -> dict[int, Detection | Recognition]:
    """Ground-truth instance -> what was found there."""
    if isinstance(result, Recognition):
        if len(truth.objects) != 1:
            raise TexrelError(
                f"a Recognition is one object; the truth holds {len(truth.objects)} "
                "(check a table's detections instead)"
            )
        return {1: result}
    result = list(result)
    if not all(isinstance(d, Detection) for d in result):
        raise TexrelError("result must be a Recognition or a list of Detection (texrel.pose)")
    if result and not truth.masks:
        raise TexrelError("pairing detections with objects needs the truth's masks")
    owners = match(result, truth.masks) if result else []
    return {k: d for d, k in zip(result, owners, strict=True) if k}


def _fail(title: str, wrong: list[str]) -> None:
    """Raise AssertionError listing the ``wrong`` instances under ``title``, if any."""
    __tracebackhide__ = True
    if wrong:
        raise AssertionError(f"{title}:\n" + "\n".join(wrong))


def _found(found) -> str:
    if found is None:
        return "no cluster covers it"
    if found.obj_id is None:
        return f"found unknown (confidence {found.confidence:.2f})"
    text = f"found object {found.obj_id} (confidence {found.confidence:.2f}"
    cands = getattr(found, "candidates", ())
    if len(cands) > 1:
        text += "; candidates " + ", ".join(f"{i}: {c:.2f}" for i, c in cands)
    return text + ")"


def assert_recognised(result, truth: GroundTruth, obj_id=None) -> None:
    """Assert that every object (or those of ``obj_id``) was recognised.

    Parameters
    ----------
    result : Recognition or list of Detection
        What the model found.
    truth : GroundTruth
    obj_id : int or sequence of int, optional
        Check only the instances of these objects.

    Raises
    ------
    AssertionError
        Naming, per instance that failed, the object expected and what was found.
    """
    __tracebackhide__ = True
    paired = _paired(result, truth)
    wrong = []
    for k in _wanted(truth, obj_id):
        expected, found = truth.objects[k - 1].obj_id, paired.get(k)
        if found is None or found.obj_id != expected:
            wrong.append(f"  object {expected} (instance {k}): {_found(found)}")
    _fail("not recognised", wrong)


def assert_pose(
    result: Sequence[Detection],
    truth: GroundTruth,
    models: Mapping[int, ObjectModel],
    obj_id=None,
    max_rotation_deg: float | None = None,
    max_translation_mm: float | None = None,
    add_s: float | None = 0.1,
) -> None:
    """Assert that every object (or those of ``obj_id``) was recognised and posed.

    Parameters
    ----------
    result : list of Detection
    truth : GroundTruth
    models : mapping obj_id -> ObjectModel
        From :func:`read_models`.
    obj_id : int or sequence of int, optional
    max_rotation_deg, max_translation_mm : float, optional
        Limits on the symmetry-aware rotation (deg) and translation (mm) errors.
    add_s : float or None
        Limit on ADD (ADD-S for a symmetric object) as a fraction of the
        object's diameter; None: no limit.

    Raises
    ------
    AssertionError
        Naming, per instance that failed, the object expected, what was
        found, its confidence and every error against its limit.
    """
    __tracebackhide__ = True
    for name, value in (
        ("max_rotation_deg", max_rotation_deg),
        ("max_translation_mm", max_translation_mm),
        ("add_s", add_s),
    ):
        if value is not None and not value > 0:
            raise TexrelError(f"{name} must be > 0, got {value!r}")
    paired = _paired(result, truth)
    wrong = []
    for k in _wanted(truth, obj_id):
        gt, found = truth.objects[k - 1], paired.get(k)
        head = f"  object {gt.obj_id} (instance {k}): "
        if found is None or found.obj_id != gt.obj_id or found.world_from_object is None:
            what = _found(found)
            if found is not None and found.obj_id == gt.obj_id:
                what += ", but not posed"
            wrong.append(head + what)
            continue
        if gt.obj_id not in models:
            raise TexrelError(f"no model of object {gt.obj_id} to score its pose")
        model = models[gt.obj_id]
        e = pose_errors(found.world_from_object, gt.world_from_object, model.pts, model.info)
        diameter = float(model.info["diameter"])
        error = e["adi"] if e["symmetric"] else e["add"]
        label = "ADD-S" if e["symmetric"] else "ADD"
        checks = [
            (max_rotation_deg, e["re_sym"], f"rotation {e['re_sym']:.2f}°", "°"),
            (max_translation_mm, e["te_sym"], f"translation {e['te_sym']:.2f} mm", " mm"),
            (
                None if add_s is None else add_s * diameter,
                error,
                f"{label} {error:.2f} mm = {error / diameter:.3f} d",
                f" mm = {add_s} d",
            ),
        ]
        if any(limit is not None and value > limit for limit, value, _, _ in checks):
            parts = [
                f"{text} (max {limit:g}{unit})" if limit is not None else text
                for limit, _, text, unit in checks
            ]
            wrong.append(f"{head}pose off: {', '.join(parts)}; {_found(found)}")
    _fail("pose not within limits", wrong)


def figures(
    detections: Sequence[Detection],
    truth: GroundTruth,
    capture: Capture,
    models: Mapping[int, ObjectModel],
    frame: str | None = None,
) -> dict[str, float]:
    """A table's figures, as a regression baseline records them.

    Parameters
    ----------
    detections : list of Detection
    truth : GroundTruth
    capture : Capture
        The capture they came from (its ``frame`` view scores BOP's errors).
    models : mapping obj_id -> ObjectModel
    frame : str, optional
        The RGBD view of the BOP errors; default the first.

    Returns
    -------
    dict of ``recognised`` (share of instances recognised), ``add_s_recall``
    (share posed within 0.1 d), ``ar`` (BOP average recall, an unposed
    instance scoring 0), ``median_re_deg``, ``median_te_mm`` (over the
    instances posed; NaN when none is) and ``seconds_<stage>`` (summed over
    the detections) for each of :data:`texrel.pose.STAGES`.
    """
    if not truth.objects:
        raise TexrelError("figures of an empty table: there is nothing to score")
    view = capture.view(frame) if frame else capture.rgbd_views[0]
    paired = _paired(list(detections), truth)
    recognised, correct, re_, te_, targets = [], [], [], [], []
    for k, gt in enumerate(truth.objects, start=1):
        found = paired.get(k)
        ok = found is not None and found.obj_id == gt.obj_id
        recognised.append(ok)
        if not ok or found.world_from_object is None:
            correct.append(False)
            targets.append(None)
            continue
        model = models[gt.obj_id]
        args = (found.world_from_object, gt.world_from_object)
        e = pose_errors(*args, model.pts, model.info)
        correct.append(e["correct"])
        re_.append(e["re_sym"])
        te_.append(e["te_sym"])
        targets.append(bop_errors(*args, model.mesh, model.info, view))
    out = {
        "recognised": float(np.mean(recognised)),
        "add_s_recall": float(np.mean(correct)),
        "ar": float(bop_scores(targets, view.camera.width)["ar"]),
        "median_re_deg": float(np.median(re_)) if re_ else float("nan"),
        "median_te_mm": float(np.median(te_)) if te_ else float("nan"),
    }
    for stage in STAGES:
        out[f"seconds_{stage}"] = float(sum(d.seconds[stage] for d in detections))
    return out

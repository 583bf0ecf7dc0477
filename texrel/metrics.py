"""Pose errors, with the definitions of the BOP toolkit's ``pose_error.py``.

Poses are 4×4 rigid transforms from the object frame to a common frame
(metres); model points are (n, 3) in the object frame (metres); errors are
returned in millimetres and degrees. A symmetric object's symmetries are the
4×4 transforms of :func:`symmetry_transforms` (identity included).

- ``re``: angle of R_est R_gtᵀ; ``te``: ‖t_est − t_gt‖.
- ``add``: mean distance between the model points under the two poses.
- ``adi`` (ADD-S): mean distance from each ground-truth-posed point to the
  nearest estimated-posed point.
- ``mssd``: the largest point distance, minimised over the symmetries.
- ``re_sym`` / ``te_sym``: ``re`` and ``te`` against the symmetric variant of
  the ground truth with the smallest rotation error (so a turned cylinder is
  not charged for a turn that cannot be seen).
An estimate is correct when ADD (ADI for objects with a symmetry) is below
``RECALL_FRACTION`` × the model's diameter.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from texrel.defaults import RECALL_FRACTION, SYMMETRY_STEP

__all__ = [
    "add",
    "adi",
    "mssd",
    "pose_errors",
    "re",
    "summarise",
    "symmetry_transforms",
    "te",
]


def _apply(T: np.ndarray, pts: np.ndarray) -> np.ndarray:
    return pts @ T[:3, :3].T + T[:3, 3]


def re(R_est: np.ndarray, R_gt: np.ndarray) -> float:
    """Rotation error in degrees between two (3, 3) rotations."""
    cos = (np.trace(R_est @ R_gt.T) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def te(t_est: np.ndarray, t_gt: np.ndarray) -> float:
    """Translation error in millimetres between two (3,) translations in metres."""
    return float(np.linalg.norm(np.asarray(t_est) - np.asarray(t_gt)) * 1000.0)


def add(T_est: np.ndarray, T_gt: np.ndarray, pts: np.ndarray) -> float:
    """Average distance of model points, mm."""
    return float(np.linalg.norm(_apply(T_est, pts) - _apply(T_gt, pts), axis=1).mean() * 1000.0)


def adi(T_est: np.ndarray, T_gt: np.ndarray, pts: np.ndarray) -> float:
    """Average distance to the closest model point (ADD-S), mm."""
    dist, _ = cKDTree(_apply(T_est, pts)).query(_apply(T_gt, pts), k=1)
    return float(dist.mean() * 1000.0)


def mssd(T_est: np.ndarray, T_gt: np.ndarray, pts: np.ndarray, syms) -> float:
    """Maximum symmetry-aware surface distance, mm."""
    est = _apply(T_est, pts)
    return float(
        min(np.linalg.norm(est - _apply(T_gt @ S, pts), axis=1).max() for S in syms) * 1000.0
    )


def symmetry_transforms(info: dict, step: float = SYMMETRY_STEP) -> list[np.ndarray]:
    """The symmetries of a model, identity first, as 4×4 transforms in metres.

    Parameters
    ----------
    info : dict
        The model's ``models_info.json`` entry (``symmetries_discrete``: 4×4
        row-major with t in mm; ``symmetries_continuous``: ``axis``, ``offset``).
    step : float
        Largest point displacement between two samples of a continuous
        symmetry, as a fraction of the diameter (bop_toolkit's
        ``max_sym_disc_step``): ``ceil(π / step)`` turns are taken.

    Returns
    -------
    list of (4, 4) float64
    """
    discrete = [np.eye(4)]
    for flat in info.get("symmetries_discrete", []):
        S = np.asarray(flat, np.float64).reshape(4, 4).copy()
        S[:3, 3] /= 1000.0
        discrete.append(S)
    continuous = [np.eye(4)]
    for sym in info.get("symmetries_continuous", []):
        axis = np.asarray(sym["axis"], np.float64)
        axis /= np.linalg.norm(axis)
        offset = np.asarray(sym.get("offset", [0.0, 0.0, 0.0]), np.float64) / 1000.0
        count = int(np.ceil(np.pi / step))
        angles = 2.0 * np.pi * np.arange(1, count) / count
        for R in Rotation.from_rotvec(angles[:, None] * axis).as_matrix():
            S = np.eye(4)
            S[:3, :3] = R
            S[:3, 3] = offset - R @ offset
            continuous.append(S)
    return [C @ D for D in discrete for C in continuous]


def pose_errors(T_est: np.ndarray, T_gt: np.ndarray, pts: np.ndarray, info: dict) -> dict:
    """Every error of one estimate against its ground truth.

    Parameters
    ----------
    T_est, T_gt : (4, 4) float
        Object-to-world poses, metres.
    pts : (n, 3) float
        Model points in the object frame, metres.
    info : dict
        The model's ``models_info.json`` entry (``diameter`` in mm, symmetries).

    Returns
    -------
    dict of ``re``, ``te``, ``re_sym``, ``te_sym`` (deg, mm), ``add``, ``adi``,
    ``mssd`` (mm), ``symmetric`` and ``correct`` (ADD(-S) < 0.1 d).
    """
    syms = symmetry_transforms(info)
    symmetric = len(syms) > 1
    variants = [T_gt @ S for S in syms]
    turns = [re(T_est[:3, :3], V[:3, :3]) for V in variants]
    best = variants[int(np.argmin(turns))]
    out = {
        "re": re(T_est[:3, :3], T_gt[:3, :3]),
        "te": te(T_est[:3, 3], T_gt[:3, 3]),
        "re_sym": float(min(turns)),
        "te_sym": te(T_est[:3, 3], best[:3, 3]),
        "add": add(T_est, T_gt, pts),
        "adi": adi(T_est, T_gt, pts),
        "mssd": mssd(T_est, T_gt, pts, syms),
        "symmetric": symmetric,
    }
    error = out["adi"] if symmetric else out["add"]
    out["correct"] = bool(error < RECALL_FRACTION * float(info["diameter"]))
    return out


def summarise(rows: list[dict]) -> dict:
    """Recall at 0.1 d and median / p95 errors over a list of :func:`pose_errors`."""
    if not rows:
        return {"count": 0}
    out = {"count": len(rows), "recall": float(np.mean([r["correct"] for r in rows]))}
    for key in ("re", "te", "re_sym", "te_sym", "add", "adi", "mssd"):
        values = np.array([r[key] for r in rows])
        out[f"median_{key}"] = float(np.median(values))
        out[f"p95_{key}"] = float(np.percentile(values, 95))
    return out

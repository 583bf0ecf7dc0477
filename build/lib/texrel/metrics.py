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
- ``mspd``: the largest distance between the points' projections into a
  camera (pixels), minimised over the symmetries.
- ``vsd``: the visible surface discrepancy of the model's depth rendered at
  the two poses (texrel's own Open3D ray casting) against the test depth,
  one error per misalignment tolerance τ.
An estimate is correct when ADD (ADI for objects with a symmetry) is below
``RECALL_FRACTION`` × the model's diameter. :func:`bop_scores` gives the BOP
2019+ average recalls AR_VSD, AR_MSSD, AR_MSPD and their mean AR over a set
of ground-truth instances, an instance without a pose counting as a miss.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from texrel.defaults import (
    BOP_FRACTIONS,
    BOP_IMAGE_WIDTH,
    BOP_MSPD_PIXELS,
    BOP_VSD_DELTA,
    RECALL_FRACTION,
    SYMMETRY_STEP,
)

__all__ = [
    "add",
    "adi",
    "bop_scores",
    "model_depth",
    "mspd",
    "mssd",
    "pose_errors",
    "re",
    "summarise",
    "symmetry_transforms",
    "te",
    "vsd",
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


def mspd(T_est: np.ndarray, T_gt: np.ndarray, pts: np.ndarray, syms, K: np.ndarray) -> float:
    """Maximum symmetry-aware projection distance, pixels.

    Parameters
    ----------
    T_est, T_gt : (4, 4) float
        camera_from_object poses, metres.
    pts : (n, 3) float
        Model points in the object frame, metres.
    syms : list of (4, 4) float
        From :func:`symmetry_transforms`.
    K : (3, 3) float
        The camera's intrinsics.
    """

    def project(T):
        p = _apply(T, pts) @ np.asarray(K).T
        return p[:, :2] / p[:, 2:3]

    est = project(T_est)
    return float(min(np.linalg.norm(est - project(T_gt @ S), axis=1).max() for S in syms))


def model_depth(model, camera, world_from_object: np.ndarray) -> np.ndarray:
    """(H, W) float32 planar depth (m) of a model alone, as ``camera`` sees it
    at ``world_from_object``, NaN off the model (Open3D ray casting).

    Parameters
    ----------
    model : texrel.bop.MeshModel
        Vertices in mm.
    camera : texrel.camera.Camera
    world_from_object : (4, 4) float, metres.
    """
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    vertices = _apply(world_from_object, model.pts / 1000.0).astype(np.float32)
    scene.add_triangles(o3d.core.Tensor(vertices), o3d.core.Tensor(model.faces.astype(np.uint32)))
    dirs = camera.rays(dtype=np.float32).reshape(-1, 3)
    rays = np.empty((len(dirs), 6), np.float32)
    rays[:, :3], rays[:, 3:] = camera.centre, dirs
    t = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
    return np.where(np.isfinite(t), t, np.nan).reshape(camera.height, camera.width)


def vsd(
    depth_est: np.ndarray,
    depth_gt: np.ndarray,
    depth_test: np.ndarray,
    camera,
    diameter: float,
    taus=BOP_FRACTIONS,
    delta: float = BOP_VSD_DELTA,
) -> np.ndarray:
    """Visible surface discrepancy (bop_toolkit's ``vsd``, BOP 2019 visibility,
    step cost, τ normalised by the diameter).

    Parameters
    ----------
    depth_est, depth_gt : (H, W) float
        The model's planar depth (m) at the estimated and true poses, NaN off it.
    depth_test : (H, W) float
        The test image's depth (m), NaN where the sensor gave none.
    camera : texrel.camera.Camera
        The camera of the three images.
    diameter : float
        The model's diameter, mm.
    taus : sequence of float
        Misalignment tolerances as fractions of the diameter.
    delta : float
        Visibility tolerance, mm.

    Returns
    -------
    (len(taus),) float64 errors in [0, 1].
    """
    ray = np.linalg.norm(camera.rays("camera"), axis=-1)  # distance per unit of depth
    # distances from the camera centre in mm, 0 where there is no surface
    dist = [np.nan_to_num(d * 1000.0 * ray, nan=0.0) for d in (depth_est, depth_gt, depth_test)]
    est, gt, test = dist

    def visible(model):  # BOP 2019: in front of the test surface, or where it has no depth
        return ((model - test <= delta) | (test == 0)) & (model > 0)

    visib_gt = visible(gt)
    visib_est = visible(est) | (visib_gt & (est > 0))
    inter, union = visib_gt & visib_est, visib_gt | visib_est
    count = union.sum()
    if count == 0:
        return np.ones(len(taus))
    dists = np.abs(gt[inter] - est[inter]) / diameter
    outside = count - inter.sum()
    return np.array([((dists >= tau).sum() + outside) / count for tau in taus])


def bop_scores(targets: list, width: int) -> dict:
    """BOP 2019+ average recalls over ground-truth instances.

    Parameters
    ----------
    targets : list of dict or None
        Per instance, its estimate's ``mssd`` (mm), ``mspd`` (px), ``vsd``
        (errors per τ of :data:`BOP_FRACTIONS`) and ``diameter`` (mm); None
        for an instance without a pose (a miss at every threshold).
    width : int
        Image width (px): the MSPD thresholds scale by width / 640.

    Returns
    -------
    dict of ``ar_vsd``, ``ar_mssd``, ``ar_mspd`` and ``ar`` (their mean),
    each None without instances.
    """
    if not targets:
        return {"ar": None, "ar_vsd": None, "ar_mssd": None, "ar_mspd": None}
    fractions = np.asarray(BOP_FRACTIONS)
    pixels = np.asarray(BOP_MSPD_PIXELS) * width / BOP_IMAGE_WIDTH
    vsd_hits, mssd_hits, mspd_hits = [], [], []
    for t in targets:
        if t is None:
            vsd_hits.append(np.zeros((len(fractions), len(fractions)), bool))
            mssd_hits.append(np.zeros(len(fractions), bool))
            mspd_hits.append(np.zeros(len(pixels), bool))
            continue
        vsd_hits.append(np.asarray(t["vsd"])[:, None] < fractions[None, :])  # (τ, threshold)
        mssd_hits.append(t["mssd"] < fractions * t["diameter"])
        mspd_hits.append(t["mspd"] < pixels)
    parts = {
        "ar_vsd": float(np.mean(vsd_hits)),
        "ar_mssd": float(np.mean(mssd_hits)),
        "ar_mspd": float(np.mean(mspd_hits)),
    }
    return {"ar": float(np.mean(list(parts.values()))), **parts}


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

"""Calibration by a simulated procedure: a checkerboard photographed through
every camera's sensor model, OpenCV's estimates recorded.

A real cell's calibration error is what its calibration procedure leaves
(DESIGN "Sensor facts"), so the cell runs one. The recipe is the cell's
``[calibration.board]``: a printed checkerboard and the poses it is held in.

1. Every pose: the board in the empty cell, photographed by every camera as
   built (:func:`sim.cell.photograph`: noise, blur, Bayer, lens, each
   Kinect's depth with its errors as built).
2. Corners: ``cv2.findChessboardCornersSB`` in each image whose camera's
   drawing puts the whole board in view, facing it; the corners' order is
   the one nearest the drawing's projection.
3. Intrinsics and lens: ``cv2.calibrateCamera`` per camera, from the data
   sheet's intrinsics (k3 held at 0).
   The poses that lie flat on the table, at marks whose world positions
   the recipe gives (placed exactly: the marks' own error is not
   simulated), enter as one view of a target of known layout.
4. Registration: each camera's pose is that view's: the world's.
5. Stereo: ``cv2.stereoCalibrate`` per pair (intrinsics held), then
   ``cv2.stereoRectify``: the pair delivers rectified images, as stereo
   heads do, so SGBM runs on them.
6. Depth (after Herrera et al. 2012): each Kinect's depth over the board
   against the board's plane as its colour camera's estimate places it. A
   smooth disparity pattern over the image (the residual disparity of every
   board pixel, averaged under a Gaussian of
   :data:`~sim.defaults.FIELD_SMOOTHING` px where boards cover the image,
   none where they do not, zero-mean over the board pixels) and
   ``z = gain · z_board + bias`` are fitted in
   turn; the Kinect's depth is corrected by both: the pattern off its
   disparity, then the gain and bias.

The estimates are kept on disk (:func:`cache_dir`), keyed by the cell and the
code version, so each cell is calibrated once per machine; they are computed
on one thread (BLAS and OpenCV), so that every process, whatever its thread
settings, gets the same bits, and every process reads them from the file
the first one wrote.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np
from scipy.ndimage import gaussian_filter
from threadpoolctl import threadpool_limits

from sim.calibration import Unit, as_built
from sim.cell_spec import CellSpec
from sim.defaults import FIELD_COVER, FIELD_ROUNDS, FIELD_SMOOTHING, FIELD_STEP, IR_FOCAL
from sim.sensor_specs import BoardSpec
from sim.version import code_version
from texrel.camera import Camera, invert_pose, transform_points
from texrel.errors import TexrelError

__all__ = ["Calibration", "cache_dir", "calibrate", "photograph_board"]

_FLAGS_SB = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
_MARGIN_PX = 4  # the drawing must put every corner this far inside the image
_DEPTH_ERODE_PX = 4  # depth pixels this close to the corners' outline are left out
_MIN_VIEWS = 2  # calibrateCamera needs two views of the board at least


@dataclass(frozen=True, eq=False)
class Calibration:
    """The procedure's result.

    Attributes
    ----------
    units : dict camera name -> Unit
        Every camera as built and as the procedure calibrated it.
    cameras : dict camera name -> dict
        ``views`` (board poses found) and ``rms_px`` (calibrateCamera's
        reprojection RMS).
    stereo : dict pair name -> dict
        ``rms_px`` of stereoCalibrate and ``baseline_m`` of the rectified pair.
    depth : dict Kinect name -> dict
        ``gain``, ``bias_mm``, the fit's ``rms_mm`` and its ``pixels``.
    """

    units: dict[str, Unit]
    cameras: dict[str, dict]
    stereo: dict[str, dict]
    depth: dict[str, dict]


def cache_dir() -> Path:
    """Where estimates are kept: ``$TEXREL_SIM_CACHE``, else
    ``$XDG_CACHE_HOME/texrel-sim`` (``~/.cache/texrel-sim``)."""
    if os.environ.get("TEXREL_SIM_CACHE"):
        return Path(os.environ["TEXREL_SIM_CACHE"])
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "texrel-sim"


def _procedure_cell(cell: CellSpec) -> CellSpec:
    """The cell as it is calibrated: every Kinect on and still, the recipe's
    lighting only; nothing that names the file."""
    heads = tuple(
        dataclasses.replace(h, kinect=dataclasses.replace(h.kinect, active=True, vibration=False))
        for h in cell.heads
    )
    preset = cell.calibration.board.lighting
    return dataclasses.replace(
        cell,
        name="",
        file="",
        heads=heads,
        lighting={preset: cell.lighting[preset]},
        randomise=None,
    )


def calibrate(cell: CellSpec, built: dict[str, Unit] | None = None) -> Calibration:
    """Run the cell's calibration recipe (or read its estimates from disk).

    Parameters
    ----------
    cell : CellSpec
        With a ``[calibration.board]`` recipe.
    built : dict camera name -> Unit, optional
        The cell as built (default :func:`sim.calibration.as_built`).

    Returns
    -------
    Calibration

    Raises
    ------
    TexrelError
        A camera finds the board in fewer than two poses or not in the common one.
    """
    if cell.calibration.board is None:
        raise TexrelError(f"{cell.file}: [calibration] has no board recipe to calibrate with")
    built = as_built(cell) if built is None else built
    try:
        estimates = _estimates(_procedure_cell(cell))
    except TexrelError as err:
        raise TexrelError(f"{cell.file}: {err}") from None
    return _apply(built, estimates)


@lru_cache(maxsize=8)
def _estimates(cell: CellSpec) -> dict:
    key = hashlib.sha256(f"{code_version()} {cell!r}".encode()).hexdigest()[:24]
    path = cache_dir() / f"calibration-{key}.json"
    if not path.is_file():
        with threadpool_limits(1), _opencv_threads(1):  # the same bits in any process
            estimates = _estimate(cell)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            json.dump(estimates, f)
        try:  # the first process to finish wins; every process uses its file
            os.link(tmp, path)
        except FileExistsError:
            pass
        finally:
            os.unlink(tmp)
    return json.loads(path.read_text())


@contextmanager
def _opencv_threads(n: int):
    before = cv2.getNumThreads()
    cv2.setNumThreads(n)
    try:
        yield
    finally:
        cv2.setNumThreads(before)


def photograph_board(cell: CellSpec, built: dict[str, Unit], k: int):
    """The capture every camera takes of the recipe's board in pose ``k``.

    Returns
    -------
    Capture (:func:`sim.cell.photograph`'s ``capture``).
    """
    from sim.cell import photograph
    from sim.render import RenderScene, create_renderer

    board = cell.calibration.board
    scene = RenderScene(cell, cell.lighting[board.lighting], (), board=board, board_pose=k)
    seed = int(np.random.SeedSequence([cell.calibration.seed, 7, k]).generate_state(1)[0])
    return photograph(scene, _renderer(create_renderer), seed, built).capture


@lru_cache(maxsize=1)
def _renderer(create):
    return create("raycast")


def _corners(image: np.ndarray, drawn: Camera, board: BoardSpec, k: int) -> np.ndarray | None:
    """(n, 2) float32 board corners found in ``image`` for pose ``k``, in
    :meth:`BoardSpec.object_points` order, or None where the drawing does not
    put the whole board in view or the detector finds no board there."""
    T = board.world_from_board(k)
    if (drawn.centre - T[:3, 3]) @ T[:3, 2] <= 0:
        return None
    uv, z = drawn.project(transform_points(T, board.object_points().astype(np.float64)))
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    if (
        (z <= 0).any()
        or (lo < _MARGIN_PX).any()
        or (hi > [drawn.width - 1 - _MARGIN_PX, drawn.height - 1 - _MARGIN_PX]).any()
    ):
        return None
    square = np.median(
        np.linalg.norm(np.diff(uv.reshape(board.corners[1], board.corners[0], 2), axis=1), axis=2)
    )
    pad = int(np.ceil(2 * square)) + 4
    x0, y0 = np.maximum(np.floor(lo).astype(int) - pad, 0)
    x1, y1 = np.minimum(np.ceil(hi).astype(int) + pad, [drawn.width, drawn.height])
    grey = cv2.cvtColor(np.ascontiguousarray(image[y0:y1, x0:x1]), cv2.COLOR_RGB2GRAY)
    found, c = cv2.findChessboardCornersSB(grey, board.corners, flags=_FLAGS_SB)
    if not found:
        return None
    nx, ny = board.corners
    grid = (c.reshape(ny, nx, 2) + np.array([x0, y0])).astype(np.float32)
    orders = (grid, grid[::-1, ::-1], grid[::-1], grid[:, ::-1])
    best = min(orders, key=lambda g: float(np.abs(g.reshape(-1, 2) - uv).mean()))
    if np.abs(best.reshape(-1, 2) - uv).mean() > square / 2:
        return None  # not the board the drawing expects
    return best.reshape(-1, 2)


def _board_depth(view, K, lens, camera_from_board, corners: np.ndarray, board: BoardSpec):
    """(measured, expected, pixels) of a Kinect view's pixels inside the
    board's corners: (n,) its depth and the board plane's along each pixel's
    ray as the colour camera's estimate (K, lens, pose) places it (m), and
    the (n,) flat pixel indices."""
    nx, ny = board.corners
    grid = corners.reshape(ny, nx, 2)
    quad = np.array([grid[0, 0], grid[0, -1], grid[-1, -1], grid[-1, 0]])
    mask = np.zeros(view.depth.shape, np.uint8)
    cv2.fillConvexPoly(mask, np.rint(quad).astype(np.int32), 1)
    mask = cv2.erode(mask, np.ones((2 * _DEPTH_ERODE_PX + 1,) * 2, np.uint8)).astype(bool)
    mask &= np.isfinite(view.depth)
    v, u = np.nonzero(mask)
    if not len(u):
        return np.zeros(0), np.zeros(0), np.zeros(0, int)
    xy = cv2.undistortPoints(np.column_stack([u, v]).astype(np.float64).reshape(-1, 1, 2), K, lens)
    ray = np.column_stack([xy.reshape(-1, 2), np.ones(len(u))])
    n, t = camera_from_board[:3, 2], camera_from_board[:3, 3]
    flat = v * view.depth.shape[1] + u
    return view.depth[v, u].astype(np.float64), (n @ t) / (ray @ n), flat


def _fit_kinect_depth(measured, expected, pixels, shape, fb: float) -> dict:
    """The depth correction of one Kinect from its board pixels: the
    disparity pattern ((rows, cols) px, every :data:`FIELD_STEP`-th pixel)
    and the gain and bias (:func:`_fit_depth`), fitted in turn
    :data:`FIELD_ROUNDS` times.

    Parameters
    ----------
    measured, expected : (n,) float64
        Depths (m): the Kinect's, and the board plane's.
    pixels : (n,) int
        Flat pixel indices of an image of ``shape``.
    fb : float
        The Kinect's focal length times projector baseline (px·m).
    """
    count = np.bincount(pixels, minlength=shape[0] * shape[1]).reshape(shape)
    weight = gaussian_filter(count.astype(np.float64), FIELD_SMOOTHING, mode="constant")
    covered = weight > FIELD_COVER * weight.max()
    field = np.zeros(shape)
    fit = _fit_depth(measured, expected)
    for _ in range(FIELD_ROUNDS):
        modelled = fit["gain"] * expected + fit["bias_mm"] / 1000.0
        r = np.bincount(pixels, fb / measured - fb / modelled, shape[0] * shape[1])
        smooth = gaussian_filter(r.reshape(shape), FIELD_SMOOTHING, mode="constant")
        field = np.where(covered, smooth / np.maximum(weight, 1e-12), 0.0)
        # zero mean over the board pixels: a constant belongs to the bias,
        # which also corrects the pixels no board covers
        field[covered] -= np.average(field[covered], weights=count[covered] + 1e-12)
        fit = _fit_depth(fb / (fb / measured - field.ravel()[pixels]), expected)
    coarse = field[FIELD_STEP // 2 :: FIELD_STEP, FIELD_STEP // 2 :: FIELD_STEP]
    return fit | {"field_px": coarse.tolist(), "field_rms_px": float(np.sqrt(np.mean(coarse**2)))}


def _field_image(coarse, shape) -> np.ndarray:
    """(H, W) float32 disparity pattern from its every-:data:`FIELD_STEP`-th samples."""
    h, w = shape
    return cv2.resize(np.asarray(coarse, np.float32), (w, h), interpolation=cv2.INTER_LINEAR)


def _fit_depth(measured: np.ndarray, expected: np.ndarray) -> dict:
    """``measured ≈ gain · expected + bias`` by least squares, twice, the
    second time without residuals beyond 3 robust σ (1.4826 × MAD)."""
    if len(measured) < 100:
        return {"gain": 1.0, "bias_mm": 0.0, "rms_mm": float("nan"), "pixels": len(measured)}
    keep = np.ones(len(measured), bool)
    for _ in range(2):
        A = np.column_stack([expected[keep], np.ones(keep.sum())])
        (gain, bias), *_ = np.linalg.lstsq(A, measured[keep], rcond=None)
        r = measured - (gain * expected + bias)
        sigma = 1.4826 * np.median(np.abs(r[keep] - np.median(r[keep])))
        keep = np.abs(r) <= 3 * sigma
    rms = float(np.sqrt(np.mean(r[keep] ** 2)))
    return {
        "gain": float(gain),
        "bias_mm": 1000 * float(bias),
        "rms_mm": 1000 * rms,
        "pixels": int(keep.sum()),
    }


def _rigid(rvec, tvec) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(np.asarray(rvec, np.float64))[0]
    T[:3, 3] = np.ravel(tvec)
    return T


def _estimate(cell: CellSpec) -> dict:
    """Every estimate of the procedure, as plain numbers (JSON)."""
    board = cell.calibration.board
    built = as_built(cell)
    drawn = {c.name: c for c in cell.cameras()}
    obj = board.object_points()
    found: dict[str, dict[int, np.ndarray]] = {name: {} for name in drawn}
    views: dict[str, dict[int, object]] = {name: {} for name in drawn}
    for k in range(len(board.poses)):
        for view in photograph_board(cell, built, k).views:
            name = view.camera.name
            c = _corners(view.rgb, drawn[name], board, k)
            if c is not None:
                found[name][k], views[name][k] = c, view
    cameras, fits = {}, {}
    for name, cam in drawn.items():
        poses = sorted(found[name])
        if not set(poses) & set(board.on_table()) or len(poses) < _MIN_VIEWS:
            raise TexrelError(
                f"calibration: camera {name} finds the board in poses "
                f"{poses} of the recipe's {len(board.poses)}; it needs one lying on the table "
                f"({list(board.on_table())}) and {_MIN_VIEWS} at least"
            )
        flat = [k for k in board.on_table() if k in found[name]]
        held = [k for k in poses if k not in flat]
        # the poses on the table make one target of known layout: one view
        # whose corners cover the table's part of the image
        table = np.concatenate([transform_points(board.world_from_board(k), obj) for k in flat])
        table[:, 2] -= board.thickness
        rms, K, lens, rvecs, tvecs = cv2.calibrateCamera(
            [table.astype(np.float32)] + [obj] * len(held),
            [np.concatenate([found[name][k] for k in flat]).reshape(-1, 1, 2)]
            + [found[name][k].reshape(-1, 1, 2) for k in held],
            (cam.width, cam.height),
            cam.K.copy(),
            np.zeros(5),
            flags=cv2.CALIB_USE_INTRINSIC_GUESS | cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST,
        )
        lift = np.eye(4)
        lift[2, 3] = board.thickness
        camera_from_world = _rigid(rvecs[0], tvecs[0]) @ invert_pose(lift)
        world_from_camera = invert_pose(camera_from_world)
        extrinsics = {k: camera_from_world @ board.world_from_board(k) for k in flat}
        extrinsics |= {k: _rigid(r, t) for k, r, t in zip(held, rvecs[1:], tvecs[1:], strict=True)}
        fits[name] = (K, lens.ravel(), extrinsics)
        cameras[name] = {
            "K": K.ravel().tolist(),
            "pose": world_from_camera.ravel().tolist(),
            "lens": lens.ravel().tolist(),
            "views": len(poses),
            "rms_px": float(rms),
            "rectify": None,
        }
    stereo, depth = {}, {}
    for head in cell.heads:
        kin, left, right = head.camera_names()
        both = sorted(set(found[left]) & set(found[right]))
        if not both:
            raise TexrelError(
                f"calibration: no board pose is found by both cameras of {head.stereo.name}"
            )
        (Kl, Dl, _), (Kr, Dr, _) = fits[left], fits[right]
        size = (drawn[left].width, drawn[left].height)
        rms, *_, R, T, _, _ = cv2.stereoCalibrate(
            [obj] * len(both),
            [found[left][k].reshape(-1, 1, 2) for k in both],
            [found[right][k].reshape(-1, 1, 2) for k in both],
            Kl,
            Dl,
            Kr,
            Dr,
            size,
            flags=cv2.CALIB_FIX_INTRINSIC,
        )
        R1, R2, P1, P2, *_ = cv2.stereoRectify(
            Kl, Dl, Kr, Dr, size, R, T, flags=cv2.CALIB_ZERO_DISPARITY, alpha=0
        )
        baseline = -P2[0, 3] / P2[0, 0]
        rect_left = np.array(cameras[left]["pose"]).reshape(4, 4) @ _rotation(R1.T)
        rect_right = rect_left.copy()
        rect_right[:3, 3] += baseline * rect_left[:3, 0]
        for name, pose, Rn, P in ((left, rect_left, R1, P1), (right, rect_right, R2, P2)):
            cameras[name]["rectify"] = {
                "R": Rn.ravel().tolist(),
                "K_rect": P[:, :3].ravel().tolist(),
                "pose": pose.ravel().tolist(),
            }
        stereo[head.stereo.name] = {
            "rms_px": float(rms),
            "baseline_m": float(baseline),
            "views": len(both),
        }
        K, lens, extr = fits[kin]
        parts = [
            _board_depth(views[kin][k], K, lens, extr[k], found[kin][k], board)
            for k in sorted(extr)
        ]
        measured, expected, pixels = (np.concatenate(p) for p in zip(*parts, strict=True))
        shape = (drawn[kin].height, drawn[kin].width)
        fb = IR_FOCAL * head.kinect.projector_baseline
        depth[kin] = _fit_kinect_depth(measured, expected, pixels, shape, fb)
    return {"cameras": cameras, "stereo": stereo, "depth": depth}


def _rotation(R: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    return T


def _apply(built: dict[str, Unit], est: dict) -> Calibration:
    """``built`` with the estimates recorded."""
    out = {}
    for name, unit in built.items():
        e = est["cameras"][name]
        K, lens = np.array(e["K"]).reshape(3, 3), np.array(e["lens"])
        cam = unit.true
        rect = e["rectify"]
        depth = unit.depth
        if name in est["depth"]:
            d = est["depth"][name]
            field = _field_image(d["field_px"], unit.depth.field.shape)
            depth = unit.depth.corrected(d["gain"], d["bias_mm"] / 1000.0, field)
        if rect is None:
            calibrated = Camera(name, K, cam.width, cam.height, np.array(e["pose"]).reshape(4, 4))
            out[name] = Unit(cam, calibrated, unit.lens, lens, depth)
        else:
            K_rect = np.array(rect["K_rect"]).reshape(3, 3)
            calibrated = Camera(
                name, K_rect, cam.width, cam.height, np.array(rect["pose"]).reshape(4, 4)
            )
            rectify = (K, lens, np.array(rect["R"]).reshape(3, 3), K_rect)
            out[name] = Unit(cam, calibrated, unit.lens, np.zeros(5), depth, rectify)
    cameras = {n: {"views": e["views"], "rms_px": e["rms_px"]} for n, e in est["cameras"].items()}
    depth = {n: {k: v for k, v in d.items() if k != "field_px"} for n, d in est["depth"].items()}
    return Calibration(out, cameras, est["stereo"], depth)

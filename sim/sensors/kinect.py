"""A Kinect-like structured-light depth sensor (paper §III-B, DESIGN "Sensor facts").

Depth is registered to the colour camera, as OpenNI delivers it; the IR
projector sits ``projector_baseline`` along the camera's x axis. From the
clean rendering:

1. points the projector cannot see, or that lie outside 0.5–4 m or at
   grazing angles, have no depth (the one-sided shadows beside objects);
2. lateral noise resamples each pixel from a neighbour at a Gaussian offset
   of σL = 0.8 + 0.035·θ/(π/2 − θ) px (Nguyen, Izadi, Lovell 2012);
3. axial noise enters as disparity noise d = f·b/z, quantised to 1/8 px; its
   spread is set so that the output's total axial deviation, quantisation
   included, is Nguyen's σz = 0.0012 + 0.0019·(z − 0.4)² +
   0.0001/√z · θ²/(π/2 − θ)² (they measured quantised Kinect output);
4. where another active Kinect's pattern also lands, depth is lost or
   corrupted with the cell's interference probabilities, in blobs a few
   pixels wide; vibration keeps 1.4/16.6 of that (Maimone & Fuchs 2012).
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy.special import ndtr

from sim.config import KinectSpec, SensorSpec
from sim.defaults import (
    CORRUPT_DISPARITY_STD,
    DISPARITY_STEP,
    GRAZING_LIMIT,
    INTERFERENCE_BLOB,
    VIBRATION_RESIDUAL,
)
from sim.sensors import _kernels as kern
from texrel.camera import Camera

__all__ = ["axial_sigma", "kinect_depth", "projector_centre", "projector_reach"]


def axial_sigma(z, theta) -> np.ndarray:
    """Nguyen et al.'s axial standard deviation (m) at depth z (m), surface angle θ (rad)."""
    z, theta = np.asarray(z, np.float64), np.asarray(theta, np.float64)
    return (
        0.0012 + 0.0019 * (z - 0.4) ** 2 + 0.0001 / np.sqrt(z) * theta**2 / (np.pi / 2 - theta) ** 2
    )


def projector_centre(camera: Camera, baseline: float) -> np.ndarray:
    """(3,) world position of the IR projector, ``baseline`` along the camera's x axis."""
    return camera.centre + baseline * camera.world_from_camera[:3, 0]


def _rays(camera: Camera) -> np.ndarray:
    """(H, W, 3) float32 camera-frame pixel rays with z = 1."""
    return camera.rays("camera", np.float32)


def _blobs(shape, rng: np.random.Generator) -> np.ndarray:
    """(H, W) float32 values uniform on [0, 1] per pixel, correlated over a few pixels."""
    field = cv2.GaussianBlur(
        rng.standard_normal(shape, dtype=np.float32),
        (0, 0),
        INTERFERENCE_BLOB,
        borderType=cv2.BORDER_REFLECT,
    )
    return ndtr(field / field.std()).astype(np.float32)


def kinect_depth(
    depth: np.ndarray,
    normals: np.ndarray,
    camera: Camera,
    kinect: KinectSpec,
    sensors: SensorSpec,
    lit: np.ndarray,
    others: np.ndarray,
    rng: np.random.Generator,
) -> np.ndarray:
    """What a Kinect reports for a clean rendering.

    Parameters
    ----------
    depth : (H, W) float32 clean planar depth (m), NaN where nothing is hit.
    normals : (H, W, 3) float32 camera-frame normals facing the camera.
    camera : Camera
        The Kinect's colour camera (depth is registered to it).
    kinect : KinectSpec
    sensors : SensorSpec
        Interference probabilities.
    lit : (H, W) bool
        Whether the Kinect's own projector reaches each pixel's surface point.
    others : (H, W) int
        How many other active projectors reach it.
    rng : numpy.random.Generator

    Returns
    -------
    (H, W) float32 depth (m), NaN where the sensor gives none.
    """
    h, w = depth.shape
    fb = camera.K[0, 0] * kinect.projector_baseline
    theta = kern.surface_angle(np.asarray(normals, np.float32), _rays(camera))
    near, far = kinect.z_range
    with np.errstate(invalid="ignore"):
        valid = lit & (depth >= near) & (depth <= far) & (theta < GRAZING_LIMIT)
    residual = VIBRATION_RESIDUAL if kinect.vibration else 1.0
    dv, du, axial, wrong = rng.standard_normal((4, h, w), dtype=np.float32)
    u = _blobs((h, w), rng)
    return kern.kinect(
        np.asarray(depth, np.float32),
        theta,
        valid,
        dv,
        du,
        axial,
        u,
        np.asarray(others),
        wrong,
        fb,
        near,
        far,
        DISPARITY_STEP,
        GRAZING_LIMIT,
        sensors.interference_loss * residual,
        sensors.interference_corrupt * residual,
        CORRUPT_DISPARITY_STD,
    )


def projector_reach(
    camera: Camera, depth: np.ndarray, normals: np.ndarray, projectors, visible_from
) -> np.ndarray:
    """Which projectors light each pixel's surface point.

    Parameters
    ----------
    camera : Camera
    depth : (H, W) float32 clean depth; normals : (H, W, 3) camera-frame normals.
    projectors : sequence of Camera
        Each projector as a camera at its position (its field of view); all
        share one intrinsic matrix and image size.
    visible_from : callable (sources (m, 3), pts (k, 3), normals (k, 3)) -> (m, k) bool
        Line-of-sight test through the scene, e.g. ``RaycastRenderer.visible_from``.

    Returns
    -------
    (m, H, W) bool
    """
    h, w = depth.shape
    out = np.zeros((len(projectors), h, w), bool)
    hit = np.flatnonzero(np.isfinite(depth.ravel()))
    if not len(projectors) or not len(hit):
        return out
    R = camera.world_from_camera[:3, :3].astype(np.float32)
    local = _rays(camera).reshape(-1, 3)[hit] * depth.ravel()[hit, None]
    pts = local @ R.T + camera.centre.astype(np.float32)
    n = normals.reshape(-1, 3)[hit] @ R.T
    poses = np.array([p.camera_from_world for p in projectors])
    centres = np.array([p.centre for p in projectors])
    first = projectors[0]
    candidates = kern.in_view(pts, n, poses, centres, first.K, first.width, first.height)
    for j, proj in enumerate(projectors):
        test = np.flatnonzero(candidates[j])
        seen = visible_from(proj.centre[None], pts[test], n[test])[0]
        out[j].reshape(-1)[hit[test[seen]]] = True
    return out

"""A Kinect-like structured-light depth sensor (paper §III-B, DESIGN "Sensor facts").

The IR camera sits ``ir_offset`` from the colour camera along its x axis and
the IR projector ``projector_baseline`` further along; depth is delivered
registered to the colour camera, as the device does. From the clean
rendering of the unit's true colour camera:

1. each pixel returns IR intensity gain · albedo · cos θp / r² from the
   projector (Landau, Choo, Beling 2016), times Gamma speckle, plus detector
   noise; a dot (the mean over its 3×3 px image) below detection or
   saturated is lost (dark, grazing and specular-highlight surfaces have
   holes), as are points the projector cannot see, outside 0.5–4 m or at
   grazing angles;
2. the scene is warped into the IR camera (rows shift by f·offset / z) and
   depth comes from a 9×9 correlation window there: the light-weighted mean
   disparity of the window's dots, or of the brighter of two surfaces where
   the window straddles an edge, so detail below the window is smoothed and
   errors are correlated;
3. lateral noise resamples each pixel from a neighbour at a Gaussian offset
   of σL = 0.8 + 0.035·θ/(π/2 − θ) px (Nguyen, Izadi, Lovell 2012), the
   offset correlated over the window (it is the window's match that moves);
   it moves edges only: on one continuous surface the window's shift is a
   disparity error, already in the axial noise (a resampled neighbour of a
   slanted plane would add noise a real Kinect's table does not show);
4. axial noise enters as disparity noise correlated over the window (box
   filtered), quantised to 1/8 px; its spread is set so that the output's
   total axial deviation, quantisation included, is σz = a·z²: a constant
   disparity error, a = :data:`~sim.defaults.AXIAL_NOISE` measured on real
   Kinect captures of a table seen at 45-70 deg, where it does not grow with
   the angle (Nguyen's angular term, 0.0001/√z · θ²/(π/2 − θ)², would add
   0.4-0.7 mm there that the captures do not show);
5. where other active Kinects' patterns land, depth is lost or corrupted in
   blobs a few pixels wide with probabilities in proportion to their
   brightness over the unit's own there (distance and incidence from each
   projector; albedo cancels); vibration leaves the others' dots at
   :data:`~sim.defaults.VIBRATION_CONTRAST` of their contrast;
6. the unit's calibration residual (disparity field, scale, offset) is added,
   disparity (in the IR camera's pixels, :data:`~sim.defaults.IR_FOCAL`)
   becomes depth in whole millimetres, and the depth is warped
   back to the colour camera, leaving the holes and misalignment of
   registration at edges.

Each effect switches off with the cell's ``[effects]``: without
``structured_light`` steps 2 and 4 use the pixel alone and i.i.d. noise on the
colour grid; without ``ir_dropout`` every lit dot is detected.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy.special import ndtr

from sim.calibration import DepthDistortion
from sim.defaults import (
    AXIAL_NOISE,
    CORRELATION_WINDOW,
    CORRUPT_DISPARITY_STD,
    DEPTH_NOISE_WINDOWS,
    DEPTH_OUTPUT_STEP,
    DISPARITY_STEP,
    EDGE_SPLIT,
    GRAZING_LIMIT,
    INTERFERENCE_BLOB,
    IR_DETECTION,
    IR_DOT,
    IR_FOCAL,
    IR_GAIN,
    IR_NOISE,
    IR_SATURATION,
    IR_SPECKLE,
    OBJECT_SHININESS,
    VIBRATION_CONTRAST,
    WARP_JUMP,
)
from sim.sensor_specs import EffectsSpec, KinectSpec, SensorSpec
from sim.sensors import _kernels as kern
from texrel.camera import Camera

__all__ = [
    "axial_sigma",
    "ir_return",
    "kinect_depth",
    "pattern_ratio",
    "projector_centre",
    "projector_reach",
]


def axial_sigma(z) -> np.ndarray:
    """The axial standard deviation (m) at depth z (m):
    :data:`~sim.defaults.AXIAL_NOISE` · z², a constant disparity error."""
    return AXIAL_NOISE * np.asarray(z, np.float64) ** 2


def projector_centre(camera: Camera, kinect: KinectSpec) -> np.ndarray:
    """(3,) world position of the IR projector of the unit whose colour camera is ``camera``."""
    return camera.centre + kinect.projector_offset * camera.world_from_camera[:3, 0]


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


def _window_noise(shape, window: int, rng: np.random.Generator) -> np.ndarray:
    """(H, W) float32 unit-variance noise, a box mean over ``window`` px (i.i.d. for 1)."""
    noise = rng.standard_normal(shape, dtype=np.float32)
    if window == 1:
        return noise
    return cv2.blur(noise, (window, window), borderType=cv2.BORDER_REFLECT) * np.float32(window)


def _depth_noise(shape, rng: np.random.Generator, correlated: bool = True) -> np.ndarray:
    """(H, W) float32 unit-variance disparity noise: box means over the
    :data:`~sim.defaults.DEPTH_NOISE_WINDOWS`, summed with their shares of
    the variance (i.i.d. when not ``correlated``: the same draws, unsmoothed,
    so that every later draw of the camera is the same either way)."""
    total = np.zeros(shape, np.float32)
    for window, share in DEPTH_NOISE_WINDOWS:
        side = window if correlated else 1
        total += np.float32(np.sqrt(share)) * _window_noise(shape, side, rng)
    return total


def ir_return(depth, normals, albedo, specular, camera: Camera, kinect: KinectSpec):
    """(H, W) float32 mean IR intensity of each pixel's dot (10-bit units) before
    speckle and detector noise (Landau 2016), for the unit's geometry; ``albedo``
    and ``specular`` (H, W) are each surface's IR albedo and specular weight."""
    return kern.ir_mean(
        np.asarray(depth, np.float32),
        np.asarray(normals, np.float32),
        _rays(camera),
        np.asarray(albedo, np.float32),
        np.asarray(specular, np.float32),
        np.float32(kinect.projector_offset),
        np.float32(kinect.ir_offset),
        np.float32(IR_GAIN),
        np.float32(OBJECT_SHININESS),
    )


def pattern_ratio(camera: Camera, depth, normals, reach: np.ndarray, centres, own) -> np.ndarray:
    """(H, W) float32: how bright the other projectors' dots are at each pixel's
    surface point relative to the own projector's (cos θ / r² of each; the
    albedo is common to all and cancels); 0 where no other reaches.

    Parameters
    ----------
    camera : Camera; depth (H, W), normals (H, W, 3) camera frame.
    reach : (m, H, W) bool from :func:`projector_reach`.
    centres : (m, 3) world positions of the projectors.
    own : int or None, the unit's own projector among them.
    """
    if own is None or len(centres) < 2:
        return np.zeros(depth.shape, np.float32)
    return kern.pattern_ratio(
        _rays(camera),
        np.asarray(depth, np.float32),
        np.asarray(normals, np.float32),
        camera.world_from_camera.astype(np.float64),
        np.asarray(reach, bool),
        np.asarray(centres, np.float64).reshape(-1, 3),
        int(own),
    )


def kinect_depth(
    depth: np.ndarray,
    normals: np.ndarray,
    albedo: np.ndarray,
    specular: np.ndarray,
    camera: Camera,
    kinect: KinectSpec,
    sensors: SensorSpec,
    effects: EffectsSpec,
    lit: np.ndarray,
    ratio: np.ndarray,
    distortion: DepthDistortion,
    rng: np.random.Generator,
) -> np.ndarray:
    """What a Kinect reports for a clean rendering.

    Parameters
    ----------
    depth : (H, W) float32 clean planar depth (m), NaN where nothing is hit.
    normals : (H, W, 3) float32 camera-frame normals facing the camera.
    albedo, specular : (H, W) float32 IR albedo and specular weight of each
        pixel's surface.
    camera : Camera
        The unit's true colour camera (depth is registered to it).
    kinect : KinectSpec
    sensors : SensorSpec
        Interference probabilities.
    effects : EffectsSpec
    lit : (H, W) bool
        Whether the Kinect's own projector reaches each pixel's surface point.
    ratio : (H, W) float32
        The other projectors' brightness over the own one (:func:`pattern_ratio`).
    distortion : DepthDistortion
        The unit's depth errors after calibration.
    rng : numpy.random.Generator

    Returns
    -------
    (H, W) float32 depth (m) in whole millimetres, NaN where the sensor gives none.
    """
    h, w = depth.shape
    fx = camera.K[0, 0]
    depth = np.asarray(depth, np.float32)
    theta = kern.surface_angle(np.asarray(normals, np.float32), _rays(camera))
    intensity = ir_return(depth, normals, albedo, specular, camera, kinect)
    near, far = kinect.z_range
    with np.errstate(invalid="ignore"):
        valid = lit & (depth >= near) & (depth <= far) & (theta < GRAZING_LIMIT)
    ratio = np.asarray(ratio, np.float32)
    lattice = effects.structured_light
    if lattice:  # into the IR camera
        src = kern.warp_columns(depth, np.float32(-fx * kinect.ir_offset), np.float32(WARP_JUMP))
        depth = kern.gather_columns(depth, src, np.float32(np.nan))
        theta = kern.gather_columns(theta, src, np.float32(0))
        intensity = kern.gather_columns(intensity, src, np.float32(0))
        valid = kern.gather_columns(valid, src, False)
        ratio = kern.gather_columns(ratio, src, np.float32(0))
    speckle = rng.gamma(IR_SPECKLE[0], IR_SPECKLE[1], (h, w)).astype(np.float32)
    seen = intensity * speckle + rng.normal(IR_NOISE[0], IR_NOISE[1], (h, w)).astype(np.float32)
    seen = cv2.blur(seen, (IR_DOT, IR_DOT), borderType=cv2.BORDER_REFLECT)  # a dot's image
    if effects.ir_dropout:
        valid &= (seen > IR_DETECTION) & (seen < IR_SATURATION)
    window = CORRELATION_WINDOW if lattice else 1
    field = _depth_noise((h, w), rng, lattice)
    # a pixel's lateral offset is the window's: neighbours share most of it
    dv, du = _window_noise((h, w), window, rng), _window_noise((h, w), window, rng)
    wrong = rng.standard_normal((h, w), dtype=np.float32)
    u = _blobs((h, w), rng)
    contrast = VIBRATION_CONTRAST if kinect.vibration else 1.0
    out = kern.structured_light(
        depth,
        theta,
        valid,
        np.maximum(seen, np.float32(1e-3)),
        ratio,
        field,
        dv,
        du,
        u,
        wrong,
        distortion.field,
        distortion.scale,
        distortion.offset,
        window // 2,
        IR_FOCAL * kinect.projector_baseline,
        near,
        far,
        DISPARITY_STEP,
        GRAZING_LIMIT,
        EDGE_SPLIT,
        WARP_JUMP,
        AXIAL_NOISE,
        sensors.interference_loss * contrast,
        sensors.interference_corrupt * contrast,
        CORRUPT_DISPARITY_STD,
        DEPTH_OUTPUT_STEP,
    )
    if lattice:  # registered back to the colour camera
        src = kern.warp_columns(out, np.float32(fx * kinect.ir_offset), np.float32(WARP_JUMP))
        out = kern.gather_columns(out, src, np.float32(np.nan))
    return out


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
    visible_from : callable (sources (m, 3), pts (k, 3), normals (k, 3), among (m, k))
        Line-of-sight test through the scene of the pairs ``among``, (m, k)
        bool, e.g. ``RaycastRenderer.visible_from``.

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
    local = _rays(camera).reshape(-1, 3).take(hit, axis=0) * depth.ravel()[hit, None]
    pts = local @ R.T + camera.centre.astype(np.float32)
    n = normals.reshape(-1, 3).take(hit, axis=0) @ R.T
    poses = np.array([p.camera_from_world for p in projectors])
    centres = np.array([p.centre for p in projectors])
    first = projectors[0]
    candidates = kern.in_view(pts, n, poses, centres, first.K, first.width, first.height)
    out.reshape(len(projectors), -1)[:, hit] = visible_from(centres, pts, n, candidates)
    return out

"""Colour camera response (paper §III-C, §IV-C): from scene radiance to 8-bit sRGB.

The lens blurs the image slightly (a Gaussian point-spread of σ px). Each
camera mixes colours through its own 3×3 crosstalk matrix and has its
own white-balance error (so two sensors record the same surface differently,
the reason for per-sensor calibration); auto exposure scales the image so
its mean luma meets a target, which stabilises luma across lighting but not
chroma; then clipping at full well, shot and read noise (one Gaussian of
variance e + read², in electrons), the sRGB curve and 8-bit quantisation.
A vibrating Kinect's image is also blurred along a random direction.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from sim.config import SensorSpec
from sim.defaults import SRGB_LUT_SIZE
from sim.sensors._kernels import record
from texrel.colour import linear_to_srgb

__all__ = ["LUMA", "Response", "camera_response", "expose"]

LUMA = np.array([0.2126, 0.7152, 0.0722])  # Rec. 709 / sRGB luminance weights


@dataclass(frozen=True)
class Response:
    """One camera's colour behaviour: ``mixing`` (3, 3) applied to linear RGB,
    then per-channel white-balance ``gains`` (3,)."""

    mixing: np.ndarray
    gains: np.ndarray


def camera_response(name: str, sensors: SensorSpec) -> Response:
    """The response of camera ``name``, drawn from the cell's seed and the name."""
    rng = np.random.default_rng([sensors.seed, zlib.crc32(name.encode())])
    mixing = np.eye(3) + sensors.mixing * np.abs(rng.standard_normal((3, 3))) * (1 - np.eye(3))
    mixing /= mixing.sum(axis=1, keepdims=True)  # a grey stays grey before white balance
    gains = 1.0 + sensors.white_balance_error * rng.standard_normal(3)
    return Response(mixing, gains / gains.mean())


def _motion_blur(rgb: np.ndarray, length: float, rng: np.random.Generator) -> np.ndarray:
    size = int(np.ceil(length)) * 2 + 1
    angle = rng.uniform(0, np.pi)
    t = np.linspace(-length / 2, length / 2, 4 * size)
    kernel = np.zeros((size, size))
    c = size // 2
    np.add.at(
        kernel,
        (np.rint(c + t * np.sin(angle)).astype(int), np.rint(c + t * np.cos(angle)).astype(int)),
        1.0,
    )
    kernel /= kernel.sum()
    return cv2.filter2D(rgb, -1, kernel.astype(np.float32), borderType=cv2.BORDER_REPLICATE)


@lru_cache(maxsize=1)
def _srgb_lut() -> np.ndarray:
    return np.rint(linear_to_srgb(np.linspace(0.0, 1.0, SRGB_LUT_SIZE)) * 255).astype(np.uint8)


def expose(
    rgb: np.ndarray,
    response: Response,
    sensors: SensorSpec,
    rng: np.random.Generator,
    blur: float = 0.0,
) -> tuple[np.ndarray, float]:
    """Record linear radiance as a camera would.

    Parameters
    ----------
    rgb : (H, W, 3) float linear radiance.
    response : Response
    sensors : SensorSpec
        Optical blur, full well, read noise and the auto-exposure target.
    rng : numpy.random.Generator
    blur : float
        Motion-blur length (px); 0 for none.

    Returns
    -------
    image : (H, W, 3) uint8 sRGB.
    exposure : float
        The gain auto exposure chose.
    """
    h, w, _ = rgb.shape
    rgb = np.asarray(rgb, np.float32)
    if sensors.optical_blur > 0:  # lens point-spread and pixel footprint
        rgb = cv2.GaussianBlur(rgb, (0, 0), sensors.optical_blur, borderType=cv2.BORDER_REPLICATE)
    if blur > 0:
        rgb = _motion_blur(rgb, blur, rng)
    matrix = (response.gains[:, None] * response.mixing).astype(np.float32)
    mean_luma = float(LUMA @ matrix @ rgb.reshape(-1, 3).mean(axis=0))
    exposure = sensors.exposure_target / mean_luma if mean_luma > 0 else 1.0
    noise = rng.standard_normal((h * w, 3), dtype=np.float32)
    out = record(
        np.ascontiguousarray(rgb, np.float32).reshape(-1, 3),
        matrix,
        exposure,
        sensors.full_well,
        sensors.read_noise,
        noise,
        _srgb_lut(),
    )
    return out.reshape(h, w, 3), exposure

"""Colour camera response (paper §III-C, §IV-C): from scene radiance to 8-bit sRGB.

The lens blurs the image slightly (a Gaussian point-spread of σ px), distorts
it (Brown–Conrady) and dims its corners (cos⁴ vignetting). Auto exposure aims
the mean luma at a target number of electrons; the exposure time is capped at
one frame time, and beyond that the analogue gain rises, so a dark scene
collects fewer photons and is noisier. Then clipping at full well, shot and
read noise (one Gaussian of variance e + read², in electrons), the gain, a
12-bit ADC on a Bayer mosaic (RGGB) and OpenCV's demosaicing. The image
processor then white-balances, applies the camera-to-sRGB matrix and the sRGB
curve, and quantises to 8 bits. A vibrating Kinect's image is also blurred
along a random direction.

In the spectral colour model the renderer already gives each camera's raw
channels (its sensitivities), the white balance is fixed for one illuminant
or grey-world per image, and the matrix is the camera's own
(:func:`sim.spectra.colour_matrix`). In the RGB model each camera mixes
linear sRGB through its own 3×3 crosstalk (the filters' overlap) and the
matrix is the identity. Either way each camera has its own white-balance
error, so two sensors record the same surface differently, the reason for
per-sensor calibration.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from sim import spectra
from sim.cell_spec import CellSpec
from sim.defaults import LUMA as _LUMA
from sim.defaults import RAW_BITS, SRGB_LUT_SIZE
from sim.sensor_specs import EffectsSpec, SensorSpec
from sim.sensors._kernels import channel_means, develop, raw_signal
from sim.sensors.lens import distort, vignetting
from texrel.colour import linear_to_srgb

__all__ = [
    "LUMA",
    "Exposure",
    "Response",
    "auto_exposure",
    "camera_response",
    "expose",
    "grey_world",
]

LUMA = np.array(_LUMA)
TOP = 2**RAW_BITS - 1


@dataclass(frozen=True)
class Response:
    """One camera's colour behaviour: ``mixing`` (3, 3) applied to the
    rendered signal before the sensor, then per-channel white-balance
    ``gains`` (3,), or None for grey-world gains per image, times the
    camera's white-balance ``error`` (3,), then the camera-to-sRGB
    ``matrix`` (3, 3)."""

    mixing: np.ndarray
    gains: np.ndarray | None
    matrix: np.ndarray
    error: np.ndarray

    def white_balance(self, mean: np.ndarray) -> np.ndarray:
        """(3,) white-balance gains for an image whose mean signal after the
        mixing is ``mean`` (3,)."""
        return (self.gains if self.gains is not None else grey_world(mean)) * self.error


def camera_response(cell: CellSpec, name: str) -> Response:
    """The response of camera ``name`` of ``cell``; its crosstalk (RGB model)
    and white-balance error are drawn from the cell's sensor seed and the name."""
    sensors, colour = cell.sensors, cell.colour
    rng = np.random.default_rng([sensors.seed, zlib.crc32(name.encode())])
    mixing = np.eye(3) + sensors.mixing * np.abs(rng.standard_normal((3, 3))) * (1 - np.eye(3))
    mixing /= mixing.sum(axis=1, keepdims=True)  # a grey stays grey before white balance
    error = 1.0 + sensors.white_balance_error * rng.standard_normal(3)
    error /= error.mean()
    if colour.model == "rgb":
        return Response(mixing, np.ones(3), np.eye(3), error)
    model = cell.camera_model(name)
    matrix = spectra.colour_matrix(model)
    if colour.white_balance == "grey_world":
        return Response(np.eye(3), None, matrix, error)
    return Response(
        np.eye(3), spectra.white_balance(model, colour.white_balance_light), matrix, error
    )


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


@dataclass(frozen=True)
class Exposure:
    """What auto exposure chose: ``time`` (s) and analogue ``gain``;
    ``electrons`` per unit radiance collected over the exposure and
    ``exposure`` the signal (fraction of full scale) per unit radiance."""

    time: float
    gain: float
    electrons: float
    exposure: float

    def metadata(self) -> dict:
        """The keys a dataset records for the image."""
        return {"exposure": self.exposure, "exposure_time": self.time, "gain": self.gain}


def auto_exposure(mean_luma: float, sensors: SensorSpec, limited: bool) -> Exposure:
    """Exposure time and gain that bring a mean linear luma to the target.

    The target is ``exposure_target`` × full well electrons; the time needed
    at ``photon_rate`` is capped at ``max_exposure`` when ``limited`` and the
    gain makes up the rest (never below 1).
    """
    want = sensors.exposure_target * sensors.full_well
    needed = want / (sensors.photon_rate * mean_luma) if mean_luma > 0 else sensors.max_exposure
    time = min(needed, sensors.max_exposure) if limited else needed
    electrons = sensors.photon_rate * time
    gain = max(needed / time, 1.0)
    return Exposure(time, gain, electrons, electrons * gain / sensors.full_well)


def expose(
    rgb: np.ndarray,
    response: Response,
    sensors: SensorSpec,
    effects: EffectsSpec,
    rng: np.random.Generator,
    blur: float = 0.0,
    lens=None,
    K=None,
) -> tuple[np.ndarray, Exposure]:
    """Record the ideal pinhole image as a camera would.

    Parameters
    ----------
    rgb : (H, W, 3) float
        What the camera's channels receive (:class:`sim.render.RenderOutput`'s
        ``rgb``): linear sRGB radiance (RGB model) or raw signal (spectral).
    response : Response
    sensors : SensorSpec
        Optical blur, full well, read noise, photon rate, exposure limit and target.
    effects : EffectsSpec
        ``exposure_limit``, ``bayer`` and ``lens`` switch those stages.
    rng : numpy.random.Generator
    blur : float
        Motion-blur length (px); 0 for none.
    lens : (map_x, map_y) from :func:`sim.sensors.lens.lens_maps`, or None.
    K : (3, 3) intrinsics for the vignetting (None: no vignetting).

    Returns
    -------
    image : (H, W, 3) uint8 sRGB.
    exposure : Exposure
        Metered on the mean luma after white balance and the colour matrix.
    """
    h, w, _ = rgb.shape
    rgb = np.asarray(rgb, np.float32)
    if sensors.optical_blur > 0:  # lens point-spread and pixel footprint
        rgb = cv2.GaussianBlur(rgb, (0, 0), sensors.optical_blur, borderType=cv2.BORDER_REPLICATE)
    if blur > 0:
        rgb = _motion_blur(rgb, blur, rng)
    if effects.lens:
        rgb = distort(rgb, lens)
        if K is not None:
            rgb = rgb * vignetting(K, w, h)[..., None]
    mixing = response.mixing.astype(np.float32)
    matrix = response.matrix.astype(np.float32)
    rgb = np.ascontiguousarray(rgb)
    mean = mixing @ channel_means(rgb)
    gains = response.white_balance(mean)
    # metered on the processed image, as a camera's statistics are (after white balance)
    exp = auto_exposure(float(LUMA @ matrix @ (gains * mean)), sensors, effects.exposure_limit)
    noise = rng.standard_normal((h, w, 3), dtype=np.float32)
    raw = raw_signal(
        rgb,
        mixing,
        exp.electrons,
        exp.gain,
        sensors.full_well,
        sensors.read_noise,
        noise,
        effects.bayer,
        TOP,
    )
    if effects.bayer:
        mosaic = raw[..., 0] + raw[..., 1] + raw[..., 2]  # one channel filled per pixel
        raw = cv2.demosaicing(mosaic, cv2.COLOR_BayerRGGB2RGB)
    return develop(raw, gains.astype(np.float32), matrix, TOP, _srgb_lut()), exp


def grey_world(mean: np.ndarray) -> np.ndarray:
    """(3,) gains that make an image's channel means ``mean`` (3,) equal (green 1)."""
    mean = np.asarray(mean, np.float64)
    return mean[1] / np.maximum(mean, 1e-12)

"""Light sources of a lighting preset as samples the renderers can use (paper §IV-A).

Colour temperatures become linear sRGB through the blackbody (Planck)
spectrum integrated with the CIE 1931 2° observer, normalised to luminance
Y = 1, so a preset's warmth shifts the colours a camera records (Fig. 3).
A point light is one sample; an area light (a square facing down) is one
sample at its centre, or ``n × n`` stratified samples for soft shadows.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from sim.config import LightingSpec

__all__ = ["LightSamples", "kelvin_to_rgb", "light_samples"]


@lru_cache(maxsize=64)
def _kelvin(temperature: float) -> tuple[float, float, float]:
    import colour

    XYZ = colour.sd_to_XYZ(colour.sd_blackbody(temperature))
    rgb = colour.XYZ_to_RGB(
        XYZ / XYZ[1], colour.RGB_COLOURSPACES["sRGB"], apply_cctf_encoding=False
    )
    return tuple(float(v) for v in rgb)


def kelvin_to_rgb(temperature: float) -> np.ndarray:
    """(3,) float64 linear sRGB of a blackbody at ``temperature`` K, luminance 1."""
    return np.array(_kelvin(float(temperature)))


@dataclass(frozen=True)
class LightSamples:
    """Point samples of a preset's lights.

    Attributes
    ----------
    positions : (k, 3) float64, world (m).
    intensities : (k, 3) float64, linear RGB radiant intensity (W/sr) along
        the emitter's normal.
    normals : (k, 3) float64, emitter normals; zero for point lights, which
        emit evenly in all directions.
    ambient : (3,) float64, linear RGB radiance of the uniform surround.
    """

    positions: np.ndarray
    intensities: np.ndarray
    normals: np.ndarray
    ambient: np.ndarray


def light_samples(lighting: LightingSpec, soft: int = 1) -> LightSamples:
    """Sample a preset's lights.

    Parameters
    ----------
    lighting : LightingSpec
    soft : int
        Samples per side of each area light (1 = hard shadows).

    Returns
    -------
    LightSamples
    """
    pos, inten, nrm = [], [], []
    for light in lighting.lights:
        colour = kelvin_to_rgb(light.temperature)
        if light.kind == "point":
            pos.append(light.position)
            inten.append(light.intensity * colour)
            nrm.append((0.0, 0.0, 0.0))
            continue
        g = (np.arange(soft) + 0.5) / soft - 0.5
        gx, gy = np.meshgrid(g * light.size, g * light.size)
        for dx, dy in zip(gx.ravel(), gy.ravel(), strict=True):
            pos.append((light.position[0] + dx, light.position[1] + dy, light.position[2]))
            inten.append(light.intensity * light.size**2 / soft**2 * colour)
            nrm.append((0.0, 0.0, -1.0))
    return LightSamples(
        np.array(pos, dtype=np.float64).reshape(-1, 3),
        np.array(inten, dtype=np.float64).reshape(-1, 3),
        np.array(nrm, dtype=np.float64).reshape(-1, 3),
        lighting.ambient_intensity * kelvin_to_rgb(lighting.ambient_temperature),
    )

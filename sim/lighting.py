"""Light sources of a lighting preset as samples the renderers can use (paper §IV-A).

Each light has a spectrum (:func:`sim.spectra.illuminant`, luminance 1 per
unit of intensity). A point light is one sample; an area light (a square
facing down) is one sample at its centre, or ``n × n`` stratified samples
for soft shadows. :func:`channel_maps` turns a preset's spectra into what a
camera's channels record: in the spectral model through the camera's
sensitivities, in the RGB model as the light's linear sRGB colour (its
spectrum seen by the CIE 1931 observer).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim import spectra
from sim.cell_spec import CellSpec, LightingSpec

__all__ = ["LightSamples", "channel_maps", "light_samples", "reflectance_response"]


@dataclass(frozen=True)
class LightSamples:
    """Point samples of a preset's lights.

    Attributes
    ----------
    positions : (k, 3) float64, world (m).
    power : (k,) float64 radiant intensity (W/sr) along the emitter's normal.
    spectrum : (k,) int64, index of each sample's spectrum in ``spectra``.
    normals : (k, 3) float64, emitter normals; zero for point lights, which
        emit evenly in all directions.
    ambient : float, radiance of the uniform surround.
    ambient_spectrum : int, its spectrum's index.
    spectra : tuple of str, the preset's distinct spectra.
    """

    positions: np.ndarray
    power: np.ndarray
    spectrum: np.ndarray
    normals: np.ndarray
    ambient: float
    ambient_spectrum: int
    spectra: tuple[str, ...]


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
    names = lighting.spectra
    pos, power, spec, nrm = [], [], [], []
    for light in lighting.lights:
        s = names.index(light.spectrum)
        if light.kind == "point":
            pos.append(light.position)
            power.append(light.intensity)
            spec.append(s)
            nrm.append((0.0, 0.0, 0.0))
            continue
        g = (np.arange(soft) + 0.5) / soft - 0.5
        gx, gy = np.meshgrid(g * light.size, g * light.size)
        for dx, dy in zip(gx.ravel(), gy.ravel(), strict=True):
            pos.append((light.position[0] + dx, light.position[1] + dy, light.position[2]))
            power.append(light.intensity * light.size**2 / soft**2)
            spec.append(s)
            nrm.append((0.0, 0.0, -1.0))
    return LightSamples(
        np.array(pos, dtype=np.float64).reshape(-1, 3),
        np.array(power, dtype=np.float64),
        np.array(spec, dtype=np.int64),
        np.array(nrm, dtype=np.float64).reshape(-1, 3),
        float(lighting.ambient_intensity),
        names.index(lighting.ambient_spectrum),
        names,
    )


def channel_maps(cell: CellSpec, names: tuple[str, ...], camera: str) -> np.ndarray:
    """(S, 3, 3) float64: per spectrum, the map from a surface's linear sRGB
    albedo (its Mallett–Yuksel coefficients in the spectral model) to what
    camera ``camera`` records from a unit light of that spectrum: ``albedo @
    maps[s]``. A perfect white (albedo 1, 1, 1) gives ``maps[s].sum(0)``.
    """
    if cell.colour.model == "rgb":
        return np.stack([np.diag(spectra.spectrum_rgb(n)) for n in names])
    sens = spectra.camera_sensitivities(cell.camera_model(camera))
    basis = spectra.mallett_basis()
    return np.stack([(basis * spectra.illuminant(n)) @ sens.T for n in names])


def reflectance_response(cell: CellSpec, names, camera: str, reflectance) -> np.ndarray:
    """(S, 3) float64 what ``camera`` records from a surface of spectral
    ``reflectance`` (L,) under a unit light of each spectrum (spectral model)."""
    sens = spectra.camera_sensitivities(cell.camera_model(camera))
    return np.stack([(reflectance * spectra.illuminant(n)) @ sens.T for n in names])

"""Randomised conditions (``--randomise``): light, table and head poses drawn per sample.

For training sets and robustness tests each
sample of a dataset can be taken under conditions drawn from ranges in the
cell file's ``[randomise]`` section (:class:`RandomiseSpec`, defaults in
:data:`sim.defaults.RANDOMISE`): every light of the sample's preset moved
and scaled, one spectrum for all its lights (a named illuminant, or a
blackbody or daylight at a drawn temperature), the table's colour, pattern
and wear, and each sensor head's pose jittered by a few millimetres (the
calibration error of :mod:`sim.calibration` comes on top). The draw
(:func:`draw_conditions`) takes the sample's own generator, so a dataset is
the same whatever the number of workers; :class:`Conditions` applies itself
to the cell and the preset and records what was drawn (:meth:`Conditions.record`),
which the dataset keeps in every camera entry of the sample.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Annotated

import numpy as np
from pydantic import AfterValidator, BeforeValidator, model_validator
from pydantic.dataclasses import dataclass as declared

from sim.defaults import BLACKBODY_RANGE, DAYLIGHT_RANGE, RANDOMISE
from sim.schema import STRICT, Vector, invalid
from sim.spectra import illuminant
from sim.textures import TABLE_PATTERNS, Finish, TableTexture, Wear, hex_to_rgb
from texrel.errors import TexrelError

__all__ = ["Conditions", "RandomiseSpec", "draw_conditions"]


def _Span(lo: float, hi: float):
    """A ``[min, max]`` pair within ``[lo, hi]``."""

    def ordered(pair):
        if pair[0] > pair[1]:
            raise invalid(f"min must not exceed max, got {list(pair)}")
        return pair

    return Annotated[Vector(2, lo, hi), AfterValidator(ordered)]


def _Names(problem):
    """A non-empty list of names, none of which ``problem`` objects to."""

    def check(value):
        if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
            raise invalid(f"must be a non-empty list of names, got {value!r}")
        for v in value:
            if why := problem(v):
                raise invalid(f"{v!r}: {why}")
        return tuple(value)

    return Annotated[tuple[str, ...], BeforeValidator(check)]


def _spectrum_problem(name: str) -> str | None:
    if name in ("blackbody", "daylight"):
        return None
    try:
        illuminant(name)
    except TexrelError as exc:
        return str(exc)
    return None


def _pattern_problem(name: str) -> str | None:
    return None if name in TABLE_PATTERNS else f"not one of {list(TABLE_PATTERNS)}"


@declared(frozen=True, config=STRICT)
class RandomiseSpec:
    """Ranges of the conditions ``--randomise`` draws per sample, each
    ``(min, max)``, drawn uniformly (:mod:`sim.randomise`): the cell file's
    ``[randomise]`` table, a key left out taking :data:`sim.defaults.RANDOMISE`.

    Attributes
    ----------
    light_shift_m, light_lift_m : (2,) float
        Added to each light's x and y, and to its z (m).
    intensity_scale : (2,) float
        Each light's and the ambient's intensity is multiplied by a draw.
    spectra : tuple of str
        The spectra one of which lights a sample (all its lights and the
        ambient): an illuminant name, or ``blackbody`` / ``daylight`` at a
        temperature drawn from ``temperature_k`` (daylight: from its part
        where the CIE D series is defined).
    temperature_k : (2,) float
    table_lightness, table_chroma : (2,) float
        CIE L* added to the table's colour, and the C* of a tint of random
        hue added to it (the table's spectrum is then its colour's).
    texture_patterns : tuple of str
        Patterns of :data:`sim.textures.TABLE_PATTERNS` the table's is drawn from.
    texture_scale_mm, texture_contrast : (2,) float
    wear_amount, wear_contrast, wear_scale_mm : (2,) float
    head_shift_mm, head_aim_mm : (2,) float
        Added to each head's position and to the point it looks at, per axis (mm).
    """

    light_shift_m: _Span(-5.0, 5.0) = RANDOMISE["light_shift_m"]
    light_lift_m: _Span(-5.0, 5.0) = RANDOMISE["light_lift_m"]
    intensity_scale: _Span(0.0, 100.0) = RANDOMISE["intensity_scale"]
    spectra: _Names(_spectrum_problem) = RANDOMISE["spectra"]
    temperature_k: _Span(*BLACKBODY_RANGE) = RANDOMISE["temperature_k"]
    table_lightness: _Span(-50.0, 50.0) = RANDOMISE["table_lightness"]
    table_chroma: _Span(0.0, 50.0) = RANDOMISE["table_chroma"]
    texture_patterns: _Names(_pattern_problem) = RANDOMISE["texture_patterns"]
    texture_scale_mm: _Span(0.1, 1000.0) = RANDOMISE["texture_scale_mm"]
    texture_contrast: _Span(0.0, 0.5) = RANDOMISE["texture_contrast"]
    wear_amount: _Span(0.0, 1.0) = RANDOMISE["wear_amount"]
    wear_contrast: _Span(-0.5, 0.5) = RANDOMISE["wear_contrast"]
    wear_scale_mm: _Span(1.0, 1000.0) = RANDOMISE["wear_scale_mm"]
    head_shift_mm: _Span(-100.0, 100.0) = RANDOMISE["head_shift_mm"]
    head_aim_mm: _Span(-100.0, 100.0) = RANDOMISE["head_aim_mm"]

    @model_validator(mode="after")
    def _daylight_in_range(self):
        lo, hi = self.temperature_k
        if "daylight" in self.spectra and (hi < DAYLIGHT_RANGE[0] or lo > DAYLIGHT_RANGE[1]):
            raise invalid(
                f"daylight is defined in {DAYLIGHT_RANGE[0]:g}-{DAYLIGHT_RANGE[1]:g} K only, "
                f"got {list(self.temperature_k)}",
                "temperature_k",
            )
        return self


@dataclass(frozen=True)
class Conditions:
    """What :func:`draw_conditions` drew for one sample.

    Attributes
    ----------
    light_shifts : tuple of (dx, dy, dz)
        Per light of the preset, in order, its move (m).
    light_scales : tuple of float
        Per light, the factor of its intensity.
    ambient_scale : float
    spectrum : str
        The illuminant of every light and the ambient.
    temperature : float or None
        Its temperature (K) when it is a blackbody or daylight.
    table_lightness, table_chroma, table_hue : float
        The CIE L* added to the table's colour, and the C* and hue (rad) of
        the tint added to it ...
    table_colour : str
        ... which made its sRGB colour.
    finish : Finish
        The table's pattern and wear.
    head_shifts, head_aims : tuple of (3,) float
        Per head, the move of its position and of the point it looks at (m).
    """

    light_shifts: tuple[tuple[float, float, float], ...]
    light_scales: tuple[float, ...]
    ambient_scale: float
    spectrum: str
    temperature: float | None
    table_lightness: float
    table_chroma: float
    table_hue: float
    table_colour: str
    finish: Finish
    head_shifts: tuple[tuple[float, float, float], ...]
    head_aims: tuple[tuple[float, float, float], ...]

    def apply(self, cell, lighting):
        """The cell and the lighting preset under these conditions.

        Parameters
        ----------
        cell : CellSpec
        lighting : LightingSpec
            The preset they were drawn for.

        Returns
        -------
        (CellSpec, LightingSpec); the preset keeps its name, the table its
        colour's spectrum (not a measured one).
        """
        lights = tuple(
            dataclasses.replace(
                light,
                position=tuple(float(v) for v in np.add(light.position, shift)),
                intensity=light.intensity * scale,
                spectrum=self.spectrum,
            )
            for light, shift, scale in zip(
                lighting.lights, self.light_shifts, self.light_scales, strict=True
            )
        )
        lighting = dataclasses.replace(
            lighting,
            ambient_intensity=lighting.ambient_intensity * self.ambient_scale,
            ambient_spectrum=self.spectrum,
            lights=lights,
        )
        heads = tuple(
            dataclasses.replace(
                head,
                position=tuple(float(v) for v in np.add(head.position, shift)),
                target=tuple(float(v) for v in np.add(head.target, aim)),
            )
            for head, shift, aim in zip(cell.heads, self.head_shifts, self.head_aims, strict=True)
        )
        cell = dataclasses.replace(
            cell,
            table_colour=self.table_colour,
            table_spectrum=None,
            table_finish=self.finish,
            heads=heads,
        )
        return cell, lighting

    def record(self, cell, lighting) -> dict:
        """What was drawn, as JSON for the dataset (``cell`` and ``lighting``
        as :meth:`apply` returned them).

        Scalars name a condition a report can group by: the ``spectrum`` and
        its ``temperature_k`` (None for a named one), the mean light
        ``light_scale``, horizontal ``light_shift_m`` and ``light_lift_m``,
        the ambient's, the table's ``table_lightness`` and
        ``table_chroma``, its pattern and wear, and the RMS head jitter
        (``head_shift_mm``, ``head_aim_mm``). Lists hold the details: each
        light's position and intensity, the table's 8-bit sRGB, the finish's
        seeds and each head's pose.
        """
        texture, wear = self.finish.texture, self.finish.wear
        shifts = np.asarray(self.light_shifts, float).reshape(-1, 3)
        heads = np.asarray(self.head_shifts, float) * 1000.0
        aims = np.asarray(self.head_aims, float) * 1000.0
        return {
            "spectrum": self.spectrum,
            "temperature_k": self.temperature,
            "light_scale": float(np.mean(self.light_scales)) if self.light_scales else 1.0,
            "light_shift_m": float(np.linalg.norm(shifts[:, :2], axis=1).mean())
            if len(shifts)
            else 0.0,
            "light_lift_m": float(shifts[:, 2].mean()) if len(shifts) else 0.0,
            "lights": [[*light.position, light.intensity] for light in lighting.lights],
            "ambient_intensity": lighting.ambient_intensity,
            "ambient_scale": self.ambient_scale,
            "table_lightness": self.table_lightness,
            "table_chroma": self.table_chroma,
            "table_srgb8": [int(self.table_colour[i : i + 2], 16) for i in (1, 3, 5)],
            "table_texture": {
                "pattern": texture.pattern,
                "scale_mm": texture.scale_mm,
                "contrast": texture.contrast,
            },
            "table_wear": {
                "amount": wear.amount,
                "contrast": wear.contrast,
                "scale_mm": wear.scale_mm,
            },
            "finish_seeds": [texture.seed, wear.seed],
            "head_shift_mm": float(np.sqrt(np.mean(heads**2))) if heads.size else 0.0,
            "head_aim_mm": float(np.sqrt(np.mean(aims**2))) if aims.size else 0.0,
            "heads": [[head.name, *head.position, *head.target] for head in cell.heads],
        }


def _shifted_colour(colour: str, lightness: float, chroma: float, hue: float) -> str:
    """``colour`` (sRGB hex) with CIE L* raised by ``lightness`` and a tint of
    C* ``chroma`` at ``hue`` (rad) added to a*, b*; clipped to sRGB."""
    import colour as cs

    lab = cs.XYZ_to_Lab(cs.sRGB_to_XYZ(hex_to_rgb(colour)))
    lab = lab + np.array([lightness, chroma * np.cos(hue), chroma * np.sin(hue)])
    rgb = np.clip(cs.XYZ_to_sRGB(cs.Lab_to_XYZ(lab)), 0.0, 1.0)
    return "#" + "".join(f"{round(float(v) * 255):02x}" for v in rgb)


def _uniform(rng: np.random.Generator, span, n=None):
    lo, hi = span
    return rng.uniform(lo, hi, n)


def draw_conditions(spec: RandomiseSpec, cell, lighting, rng: np.random.Generator) -> Conditions:
    """Draw one sample's conditions.

    Parameters
    ----------
    spec : RandomiseSpec
        The ranges (the cell's ``randomise``).
    cell : CellSpec
    lighting : LightingSpec
        The sample's preset, whose lights are moved and scaled.
    rng : numpy.random.Generator
        The sample's own.

    Returns
    -------
    Conditions
    """
    shifts, scales = [], []
    for _ in lighting.lights:
        dx, dy = _uniform(rng, spec.light_shift_m, 2)
        shifts.append((float(dx), float(dy), float(_uniform(rng, spec.light_lift_m))))
        scales.append(float(_uniform(rng, spec.intensity_scale)))
    ambient = float(_uniform(rng, spec.intensity_scale))
    kind = spec.spectra[int(rng.integers(len(spec.spectra)))]
    temperature = None
    spectrum = kind
    if kind in ("blackbody", "daylight"):
        lo, hi = spec.temperature_k
        if kind == "daylight":
            lo, hi = max(lo, DAYLIGHT_RANGE[0]), min(hi, DAYLIGHT_RANGE[1])
        temperature = float(round(_uniform(rng, (lo, hi))))  # whole kelvins
        temperature = min(max(temperature, lo), hi)
        spectrum = f"{kind}:{temperature:g}"
    lightness = float(_uniform(rng, spec.table_lightness))
    chroma = float(_uniform(rng, spec.table_chroma))
    hue = float(rng.uniform(0.0, 2 * np.pi))
    texture = TableTexture(
        pattern=spec.texture_patterns[int(rng.integers(len(spec.texture_patterns)))],
        scale_mm=float(_uniform(rng, spec.texture_scale_mm)),
        contrast=float(_uniform(rng, spec.texture_contrast)),
        seed=int(rng.integers(2**31)),
    )
    wear = Wear(
        amount=float(_uniform(rng, spec.wear_amount)),
        contrast=float(_uniform(rng, spec.wear_contrast)),
        scale_mm=float(_uniform(rng, spec.wear_scale_mm)),
        seed=int(rng.integers(2**31)),
    )
    head_shifts, head_aims = [], []
    for _ in cell.heads:
        head_shifts.append(tuple(float(v) for v in _uniform(rng, spec.head_shift_mm, 3) / 1000))
        head_aims.append(tuple(float(v) for v in _uniform(rng, spec.head_aim_mm, 3) / 1000))
    return Conditions(
        light_shifts=tuple(shifts),
        light_scales=tuple(scales),
        ambient_scale=ambient,
        spectrum=spectrum,
        temperature=temperature,
        table_lightness=lightness,
        table_chroma=chroma,
        table_hue=hue,
        table_colour=_shifted_colour(cell.table_colour, lightness, chroma, hue),
        finish=Finish(texture, wear),
        head_shifts=tuple(head_shifts),
        head_aims=tuple(head_aims),
    )

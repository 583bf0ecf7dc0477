"""Printed surface patterns of objects (paper §IV-A: textured and plain
objects), and the finish of the table top.

A texture is evaluated where a surface point is, not through UV maps: the
point (object frame, mm) is projected on the coordinate plane most facing its
normal (triplanar mapping), and the pattern is a function of those two
coordinates. Procedural patterns (noise blobs, stripes, checker, dots) mix
the object's colour with an ink colour; image textures tile an image file.

A table's :class:`Finish` is a pattern (laminate speckle, wood grain,
brushed metal with scratches) and wear (scuffs, darker or lighter) over the
table top's world (x, y) in mm; both scale the table's reflectance by a
factor near 1 (:func:`finish_factor`), so its spectrum keeps its shape.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
from pydantic.dataclasses import dataclass as declared

from sim.schema import STRICT, Choice, Integer, Number

__all__ = [
    "PATTERNS",
    "TABLE_PATTERNS",
    "Finish",
    "TableTexture",
    "TextureSpec",
    "Wear",
    "finish_factor",
    "hex_to_rgb",
    "texture_rgb",
    "triplanar_uv",
]

PATTERNS = ("noise", "stripes", "checker", "dots", "image")
TABLE_PATTERNS = ("speckle", "wood", "brushed")
_LATTICE = 256  # noise lattice cells before the pattern repeats (a power of two)


def hex_to_rgb(colour: str) -> np.ndarray:
    """``#rrggbb`` -> (3,) float64 sRGB in [0, 1]."""
    return np.array([int(colour[i : i + 2], 16) for i in (1, 3, 5)]) / 255.0


@dataclass(frozen=True)
class TextureSpec:
    """A printed pattern.

    Attributes
    ----------
    pattern : str
        One of :data:`PATTERNS`.
    colour : str or None
        Ink colour (sRGB hex) of procedural patterns.
    period : float
        Pattern period in mm; for ``image``, the width in mm one image tile covers.
    seed : int
        Seeds the pattern's orientation, phase and noise.
    image : Path or None
        Image file of an ``image`` texture.
    """

    pattern: str
    colour: str | None
    period: float
    seed: int = 0
    image: Path | None = None


def triplanar_uv(pts: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Surface coordinates (mm) on the coordinate plane most facing each normal.

    Parameters
    ----------
    pts : (n, 3) float, object frame (mm).
    normals : (n, 3) float, object frame.

    Returns
    -------
    (n, 2) float64
    """
    axis = np.argmax(np.abs(normals), axis=1)
    keep = np.array([[1, 2], [0, 2], [0, 1]])[axis]
    return np.take_along_axis(np.asarray(pts, dtype=np.float64), keep, axis=1)


@lru_cache(maxsize=64)
def _pattern_params(seed: int) -> tuple[float, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    angle = float(rng.uniform(0, np.pi))
    phase = rng.uniform(0, 1, 2)
    lattice = rng.random((_LATTICE, _LATTICE))
    return angle, phase, lattice


def _value_noise(uv: np.ndarray, lattice: np.ndarray) -> np.ndarray:
    """(n,) float64 bilinear value noise of the lattice at ``uv`` (n, 2),
    with a smoothstep fade (compiled: :func:`sim._noise.value_noise`)."""
    from sim._noise import value_noise

    return value_noise(np.ascontiguousarray(uv, dtype=np.float64), lattice)


def _ink(spec: TextureSpec, uv_mm: np.ndarray) -> np.ndarray:
    """(n,) float ink coverage in [0, 1] of a procedural pattern."""
    angle, phase, lattice = _pattern_params(spec.seed)
    c, s = np.cos(angle), np.sin(angle)
    uv = uv_mm @ np.array([[c, -s], [s, c]]) / spec.period + phase
    if spec.pattern == "stripes":
        return (np.mod(uv[:, 0], 1.0) < 0.5).astype(np.float64)
    if spec.pattern == "checker":
        return (np.mod(np.floor(uv[:, 0]) + np.floor(uv[:, 1]), 2) == 1).astype(np.float64)
    if spec.pattern == "dots":
        return (np.linalg.norm(uv - np.round(uv), axis=1) < 0.3).astype(np.float64)
    noise = 0.65 * _value_noise(uv, lattice) + 0.35 * _value_noise(2.0 * uv + 17.0, lattice)
    return np.clip((noise - 0.5) / 0.08 + 0.5, 0.0, 1.0)


@lru_cache(maxsize=32)
def _image(path: Path) -> np.ndarray:
    from PIL import Image

    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"), dtype=np.float64) / 255.0


def texture_rgb(spec: TextureSpec, base: np.ndarray, uv_mm: np.ndarray) -> np.ndarray:
    """Colour of a textured surface.

    Parameters
    ----------
    spec : TextureSpec
    base : (n, 3) float
        sRGB colour in [0, 1] of the unprinted surface at each point.
    uv_mm : (n, 2) float
        Surface coordinates from :func:`triplanar_uv`.

    Returns
    -------
    (n, 3) float64 sRGB in [0, 1].
    """
    if spec.pattern == "image":
        img = _image(spec.image)
        h, w = img.shape[:2]
        scale = w / spec.period
        col = np.floor(uv_mm[:, 0] * scale).astype(np.int64) % w
        row = np.floor(-uv_mm[:, 1] * scale).astype(np.int64) % h
        return img[row, col]
    ink = _ink(spec, np.asarray(uv_mm, dtype=np.float64))[:, None]
    return base * (1 - ink) + hex_to_rgb(spec.colour) * ink


@declared(frozen=True, config=STRICT)
class TableTexture:
    """The pattern of a table top.

    Attributes
    ----------
    pattern : str
        One of :data:`TABLE_PATTERNS`: ``speckle`` (a laminate's fine
        mottle), ``wood`` (grain lines, warped), ``brushed`` (metal: streaks
        along one direction and a few long scratches).
    scale_mm : float
        Size of the pattern's features (speckle size, grain spacing, streak
        width).
    contrast : float
        Relative amplitude: the reflectance is scaled by ``1 + contrast·p``,
        ``p`` in [-1, 1].
    seed : int
        Seeds the pattern's direction, phase and noise.
    """

    pattern: Choice(TABLE_PATTERNS)
    scale_mm: Number(0.1, 1000.0)
    contrast: Number(0.0, 0.5)
    seed: Integer(0, 2**32 - 1) = 0


@declared(frozen=True, config=STRICT)
class Wear:
    """Scuffs on a table top: elongated marks over about ``amount`` of it
    (a share in [0, 1]), ``scale_mm`` long, where the reflectance is scaled
    by ``1 + contrast`` (negative: darker, positive: lighter)."""

    amount: Number(0.0, 1.0)
    contrast: Number(-0.5, 0.5)
    scale_mm: Number(1.0, 1000.0)
    seed: Integer(0, 2**32 - 1) = 0


@dataclass(frozen=True)
class Finish:
    """A table top's pattern and wear; either may be None."""

    texture: TableTexture | None = None
    wear: Wear | None = None


def _grid(uv_mm: np.ndarray, seed: int, scale, stretch: float = 1.0, shift: int = 0) -> np.ndarray:
    """Points turned by the seed's angle, shifted by its phase (that of
    ``seed + shift``, for another layer along the same direction) and divided
    by ``scale`` mm across (``scale * stretch`` along) the pattern's direction."""
    angle = _pattern_params(seed)[0]
    phase = _pattern_params(seed + shift)[1]
    c, s = np.cos(angle), np.sin(angle)
    x, y = np.asarray(uv_mm, dtype=np.float64).T
    out = np.empty((len(x), 2))
    out[:, 0] = (c * x + s * y) / (scale * stretch) + phase[0] * _LATTICE
    out[:, 1] = (c * y - s * x) / scale + phase[1] * _LATTICE
    return out


def _octaves(uv: np.ndarray, lattice: np.ndarray) -> np.ndarray:
    """Value noise of two octaves, in [0, 1]."""
    return 0.65 * _value_noise(uv, lattice) + 0.35 * _value_noise(2.0 * uv + 17.0, lattice)


def _grid_octaves(
    uv_mm: np.ndarray, seed: int, scale, stretch: float = 1.0, shift: int = 0
) -> np.ndarray:
    """``_octaves(_grid(uv_mm, seed, scale, stretch, shift), lattice of seed)``
    in one compiled pass (:func:`sim._noise.grid_octaves`; the same values to the bit)."""
    from sim._noise import grid_octaves

    angle, _, lattice = _pattern_params(seed)
    phase = _pattern_params(seed + shift)[1]
    return grid_octaves(
        np.ascontiguousarray(uv_mm, dtype=np.float64).reshape(-1, 2),
        np.cos(angle),
        np.sin(angle),
        scale * stretch,
        scale,
        phase[0] * _LATTICE,
        phase[1] * _LATTICE,
        lattice,
    )


def _table_pattern(texture: TableTexture, uv_mm: np.ndarray) -> np.ndarray:
    """(n,) float64 pattern value ``p`` in [-1, 1]."""
    lattice = _pattern_params(texture.seed)[2]
    if texture.pattern == "speckle":
        return np.clip(4.0 * (_grid_octaves(uv_mm, texture.seed, texture.scale_mm) - 0.5), -1, 1)
    if texture.pattern == "wood":
        warp = _grid_octaves(uv_mm, texture.seed, 4.0 * texture.scale_mm, 6.0)
        across = _grid(uv_mm, texture.seed, texture.scale_mm)[:, 1]
        grain = np.sin(2 * np.pi * (across + 3.0 * warp))
        fibre = _grid(uv_mm, texture.seed, texture.scale_mm / 4, 12.0, shift=1)
        fibre = 2.0 * _value_noise(fibre, lattice) - 1
        return np.clip(0.8 * grain + 0.2 * fibre, -1, 1)
    streaks = 2.0 * _grid_octaves(uv_mm, texture.seed, texture.scale_mm, 40.0) - 1
    lines = _value_noise(_grid(uv_mm, texture.seed, texture.scale_mm / 2, 400.0, shift=7), lattice)
    scratches = np.clip((lines - 0.8) / 0.05, 0.0, 1.0)  # few, thin and long; lighter
    return np.clip(0.6 * streaks + scratches, -1, 1)


@lru_cache(maxsize=64)
def _wear_threshold(seed: int, amount: float) -> float:
    """The scuff noise's ``1 - amount`` quantile, so that about ``amount`` of
    the top is scuffed."""
    lattice = _pattern_params(seed)[2]
    g = np.stack(np.meshgrid(np.arange(0, 64, 0.25), np.arange(0, 64, 0.25)), -1).reshape(-1, 2)
    return float(np.quantile(_octaves(g, lattice), 1.0 - amount))


def finish_factor(finish: Finish, xy_mm: np.ndarray) -> np.ndarray:
    """The factor a table's finish scales its reflectance by at points of its top.

    Parameters
    ----------
    finish : Finish
    xy_mm : (n, 2) float
        World (x, y) of the points, mm.

    Returns
    -------
    (n,) float64, positive: ``(1 + contrast·p) · (1 + wear.contrast·m)`` with
    the pattern ``p`` in [-1, 1] and the scuff mask ``m`` in [0, 1].
    """
    xy_mm = np.asarray(xy_mm, dtype=np.float64).reshape(-1, 2)
    out = np.ones(len(xy_mm))
    if finish.texture is not None and finish.texture.contrast:
        out *= 1.0 + finish.texture.contrast * _table_pattern(finish.texture, xy_mm)
    wear = finish.wear
    if wear is not None and wear.amount > 0 and wear.contrast:
        noise = _grid_octaves(xy_mm, wear.seed, wear.scale_mm / 4, 4.0)
        mask = np.clip((noise - _wear_threshold(wear.seed, wear.amount)) / 0.02 + 0.5, 0.0, 1.0)
        out *= 1.0 + wear.contrast * mask
    return out

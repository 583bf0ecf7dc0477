"""Printed surface patterns of objects (paper §IV-A: textured and plain objects).

A texture is evaluated where a surface point is, not through UV maps: the
point (object frame, mm) is projected on the coordinate plane most facing its
normal (triplanar mapping), and the pattern is a function of those two
coordinates. Procedural patterns (noise blobs, stripes, checker, dots) mix
the object's colour with an ink colour; image textures tile an image file.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

__all__ = ["PATTERNS", "TextureSpec", "hex_to_rgb", "texture_rgb", "triplanar_uv"]

PATTERNS = ("noise", "stripes", "checker", "dots", "image")
_LATTICE = 256  # noise lattice cells before the pattern repeats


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
    i = np.floor(uv).astype(np.int64)
    f = uv - i
    f = f * f * (3 - 2 * f)
    i0, i1 = i % _LATTICE, (i + 1) % _LATTICE
    a, b = lattice[i0[:, 0], i0[:, 1]], lattice[i1[:, 0], i0[:, 1]]
    c, d = lattice[i0[:, 0], i1[:, 1]], lattice[i1[:, 0], i1[:, 1]]
    return (a * (1 - f[:, 0]) + b * f[:, 0]) * (1 - f[:, 1]) + (
        c * (1 - f[:, 0]) + d * f[:, 0]
    ) * f[:, 1]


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

"""Colour spaces and the ColorChecker reference (paper §III-C, §III-E).

sRGB transfer functions (IEC 61966-2-1) and the ColorChecker Classic 24
reference colours, taken from colour-science's published xyY values under
D50 and adapted to sRGB's D65 white with the Bradford transform.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

__all__ = ["CHECKER_NAME", "checker_reference", "linear_to_srgb", "srgb_to_linear"]

CHECKER_NAME = "ColorChecker24 - After November 2014"


def srgb_to_linear(c) -> np.ndarray:
    """sRGB-encoded values in [0, 1] to linear light, same shape."""
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(c) -> np.ndarray:
    """Linear light in [0, 1] to sRGB-encoded values, same shape (clipped to [0, 1])."""
    c = np.clip(np.asarray(c, dtype=np.float64), 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)


@lru_cache(maxsize=1)
def _reference() -> tuple[tuple[str, ...], np.ndarray]:
    import colour

    chart = colour.CCS_COLOURCHECKERS[CHECKER_NAME]
    xyY = np.array(list(chart.data.values()))
    rgb = colour.XYZ_to_RGB(
        colour.xyY_to_XYZ(xyY),
        colour.RGB_COLOURSPACES["sRGB"],
        illuminant=chart.illuminant,
        chromatic_adaptation_transform="Bradford",
        apply_cctf_encoding=False,
    )
    rgb = np.clip(rgb, 0.0, 1.0)
    rgb.setflags(write=False)
    return tuple(chart.data), rgb


def checker_reference() -> tuple[tuple[str, ...], np.ndarray]:
    """Names and linear sRGB (D65) reflectances of the 24 patches.

    Returns
    -------
    names : tuple of 24 str, in chart order (dark skin ... black 2).
    rgb : (24, 3) float64, linear, read-only.
    """
    return _reference()

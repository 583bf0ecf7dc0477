"""Histogram normalisation and Gaussian smoothing (paper §III-F, G).

A histogram of relation counts is divided by its total, so that the number
of texlets does not change its scale, then convolved with a D-dimensional
Gaussian of standard deviation σ (in bins), done as D separable 1D
convolutions. The kernel spans ±3σ (the 3-sigma rule of §III-G) and the
histogram is zero outside its range.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d

__all__ = ["gaussian_kernel", "normalise", "smooth"]

TRUNCATE = 3.0  # kernel half-width in σ


def normalise(hist: np.ndarray) -> np.ndarray:
    """``hist`` divided by its sum (zeros stay zeros)."""
    total = float(hist.sum())
    return hist / total if total > 0 else np.zeros_like(hist, dtype=np.float64)


def gaussian_kernel(sigma: float) -> np.ndarray:
    """(2r + 1,) normalised 1D Gaussian, r = round(3σ), as :func:`smooth` applies it."""
    r = int(TRUNCATE * sigma + 0.5)
    x = np.arange(-r, r + 1)
    k = np.exp(-0.5 * (x / sigma) ** 2)
    return k / k.sum()


def smooth(hist: np.ndarray, sigma: float, batch: bool = False) -> np.ndarray:
    """Gaussian smoothing of a D-dimensional histogram.

    Parameters
    ----------
    hist : (b,) * D float, or (n,) + (b,) * D if ``batch``
    sigma : float
        Standard deviation in bins; 0 leaves the histogram as it is.
    batch : bool
        The first axis indexes histograms, each smoothed on its own.

    Returns
    -------
    float64 array shaped like ``hist``
    """
    out = np.asarray(hist, dtype=np.float64)
    if sigma <= 0:
        return out.copy()
    for axis in range(int(batch), out.ndim):
        out = gaussian_filter1d(out, sigma, axis=axis, mode="constant", truncate=TRUNCATE)
    return out

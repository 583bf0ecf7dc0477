"""Histogram normalisation and Gaussian smoothing (paper §III-F, G).

A histogram of relation counts is divided by its total, so that the number
of texlets does not change its scale, then convolved with a D-dimensional
Gaussian of standard deviation σ (in bins), done as D separable 1D
convolutions. The kernel spans ±3σ (the 3-sigma rule of §III-G) and the
histogram is zero outside its range.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.ndimage import correlate1d

from texrel.errors import TexrelError

__all__ = ["gaussian_kernel", "normalise", "rebin", "smooth"]

TRUNCATE = 3.0  # kernel half-width in σ


def normalise(hist: np.ndarray, batch: bool = False) -> np.ndarray:
    """``hist`` divided by its sum (an empty histogram stays zero).

    Parameters
    ----------
    hist : (b,) * D float, or (n,) + (b,) * D if ``batch``
    batch : bool
        The first axis indexes histograms, each divided by its own sum; a
        row of NaN (no object) stays NaN.

    Returns
    -------
    float64 array shaped like ``hist``
    """
    hist = np.asarray(hist, dtype=np.float64)
    rows = hist.reshape(len(hist), -1) if batch else hist.reshape(1, -1)
    totals = rows.sum(axis=1, keepdims=True)
    out = np.zeros_like(rows)  # an empty row stays 0; a NaN one is divided, to NaN
    np.divide(rows, totals, out=out, where=~(totals <= 0))
    return out.reshape(hist.shape)


def rebin(counts: np.ndarray, bins: int, batch: bool = False) -> np.ndarray:
    """Counts on (B,) * D bins summed down to (bins,) * D, B a multiple of
    ``bins`` (the coarse bin edges are a subset of the fine ones).

    Parameters
    ----------
    counts : (B,) * D float, or (n,) + (B,) * D if ``batch``
    bins : int
    batch : bool
        The first axis indexes histograms.

    Returns
    -------
    (bins,) * D, or (n,) + (bins,) * D, float64: ``counts`` itself where
    B = ``bins``.
    """
    counts = np.asarray(counts, dtype=np.float64)
    lead = counts.shape[:1] if batch else ()
    base, d = counts.shape[len(lead)], counts.ndim - len(lead)
    if base % bins:
        raise TexrelError(f"{bins} bins do not divide {base}")
    f = base // bins
    if f == 1:
        return counts
    axes = tuple(range(len(lead) + 1, len(lead) + 2 * d, 2))
    return counts.reshape(lead + sum(((bins, f) for _ in range(d)), ())).sum(axis=axes)


@lru_cache(maxsize=16)
def gaussian_kernel(sigma: float) -> np.ndarray:
    """(2r + 1,) normalised 1D Gaussian, r = round(3σ), as :func:`smooth`
    applies it: the weights of ``scipy.ndimage.gaussian_filter1d`` (its
    arithmetic, so that smoothing is that filter's to the bit). Read-only."""
    r = int(TRUNCATE * float(sigma) + 0.5)
    x = np.arange(-r, r + 1)
    k = np.exp(-0.5 / (sigma * sigma) * x**2)
    k = k / k.sum()
    k.setflags(write=False)
    return k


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
    k = gaussian_kernel(sigma)  # symmetric: correlation is convolution
    for axis in range(int(batch), out.ndim):
        out = correlate1d(out, k, axis=axis, mode="constant")
    return out

"""Value noise compiled with numba, for :mod:`sim.textures` (the same
arithmetic as its numpy form, so the same values to the bit)."""

import numpy as np
from numba import njit, prange

import texrel.jit  # noqa: F401  (numba's threading layer)

__all__ = ["grid_octaves", "value_noise"]


@njit(cache=True, inline="always")
def _value(u, v, lattice):
    """Bilinear value noise with a smoothstep fade at one point (u, v); the
    lattice's side is a power of two (the index wraps by masking, which for
    negative indices too is Python's modulo)."""
    mask = lattice.shape[0] - 1
    iu, iv = np.floor(u), np.floor(v)
    fu, fv = u - iu, v - iv
    fu = fu * fu * (3 - 2 * fu)
    fv = fv * fv * (3 - 2 * fv)
    u0, v0 = np.int64(iu) & mask, np.int64(iv) & mask
    u1, v1 = (np.int64(iu) + 1) & mask, (np.int64(iv) + 1) & mask
    a, b = lattice[u0, v0], lattice[u1, v0]
    c, d = lattice[u0, v1], lattice[u1, v1]
    return (a * (1 - fu) + b * fu) * (1 - fv) + (c * (1 - fu) + d * fu) * fv


@njit(parallel=True, nogil=True, cache=True)
def value_noise(uv: np.ndarray, lattice: np.ndarray) -> np.ndarray:
    """(n,) float64 bilinear value noise with a smoothstep fade.

    Parameters
    ----------
    uv : (n, 2) float64, lattice units.
    lattice : (L, L) float64 values at the integer points (it repeats), L a
        power of two.
    """
    out = np.empty(uv.shape[0])
    for k in prange(uv.shape[0]):
        out[k] = _value(uv[k, 0], uv[k, 1], lattice)
    return out


@njit(parallel=True, nogil=True, cache=True)
def grid_octaves(xy, c, s, along, across, shift_u, shift_v, lattice):
    """(n,) float64 two octaves of value noise (0.65 and 0.35, the second at
    twice the frequency, offset by 17) on a turned, shifted and scaled grid.

    Parameters
    ----------
    xy : (n, 2) float64 points.
    c, s : float, cosine and sine of the grid's angle.
    along, across : float, the grid's cell size along and across its direction.
    shift_u, shift_v : float, the grid's shift in lattice units.
    lattice : (L, L) float64, L a power of two.
    """
    out = np.empty(xy.shape[0])
    for k in prange(xy.shape[0]):
        x, y = xy[k, 0], xy[k, 1]
        u = (c * x + s * y) / along + shift_u
        v = (c * y - s * x) / across + shift_v
        out[k] = 0.65 * _value(u, v, lattice) + 0.35 * _value(
            2.0 * u + 17.0, 2.0 * v + 17.0, lattice
        )
    return out

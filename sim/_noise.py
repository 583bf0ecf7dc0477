"""Value noise compiled with numba, for :mod:`sim.textures` (the same
arithmetic as its numpy form, so the same values to the bit)."""

import numpy as np
from numba import njit, prange

import texrel.jit  # noqa: F401  (numba's threading layer)

__all__ = ["value_noise"]


@njit(parallel=True, cache=True)
def value_noise(uv: np.ndarray, lattice: np.ndarray) -> np.ndarray:
    """(n,) float64 bilinear value noise with a smoothstep fade.

    Parameters
    ----------
    uv : (n, 2) float64, lattice units.
    lattice : (L, L) float64 values at the integer points (it repeats).
    """
    size = lattice.shape[0]
    out = np.empty(uv.shape[0])
    for k in prange(uv.shape[0]):
        iu, iv = np.floor(uv[k, 0]), np.floor(uv[k, 1])
        fu, fv = uv[k, 0] - iu, uv[k, 1] - iv
        fu = fu * fu * (3 - 2 * fu)
        fv = fv * fv * (3 - 2 * fv)
        u0, v0 = np.int64(iu) % size, np.int64(iv) % size
        u1, v1 = (np.int64(iu) + 1) % size, (np.int64(iv) + 1) % size
        a, b = lattice[u0, v0], lattice[u1, v0]
        c, d = lattice[u0, v1], lattice[u1, v1]
        out[k] = (a * (1 - fu) + b * fu) * (1 - fv) + (c * (1 - fu) + d * fu) * fv
    return out

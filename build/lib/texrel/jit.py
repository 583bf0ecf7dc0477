"""Numba settings shared by every compiled kernel of texrel and sim.

OpenMP comes first among numba's threading layers: probing TBB first prints
a warning where an old libtbb is installed.
"""

import numba

numba.config.THREADING_LAYER_PRIORITY = ["omp", "workqueue", "tbb"]

__all__: list[str] = []

"""Worker process pools for per-sample work (feature extraction, training).

Workers are spawned (no forked library state) and run OpenMP, BLAS and numba
on one thread each, the pool being the parallelism: their idle threads spin
and starve the other workers (two Kinect texlet workers on two cores were
1.4x slower with them). OpenCV keeps its threads, which SGBM gains from.
"""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor

__all__ = ["process_pool"]


_ONE_THREAD = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def _one_thread() -> None:
    os.environ.update(_ONE_THREAD)  # for the runtimes the worker loads from now on
    import numba
    from threadpoolctl import threadpool_limits

    import texrel.jit  # noqa: F401  (numba's threading layer, before the first use)

    numba.set_num_threads(1)  # starts numba's OpenMP runtime
    threadpool_limits(1)  # and the limit for the runtimes loaded already


def process_pool(jobs: int) -> ProcessPoolExecutor:
    """A pool of ``jobs`` spawned worker processes, one library thread each."""
    context = multiprocessing.get_context("spawn")
    return ProcessPoolExecutor(jobs, mp_context=context, initializer=_one_thread)

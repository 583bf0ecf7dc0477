"""Worker process pools for per-sample work (feature extraction, training).

Workers are spawned (no forked library state) and run OpenMP, BLAS and numba
on one thread each, the pool being the parallelism: their idle threads spin
and starve the other workers (two Kinect texlet workers on two cores were
1.4x slower with them). OpenCV keeps its threads, which SGBM gains from.
"""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor

__all__ = ["process_pool"]


def _one_thread() -> None:
    import numba
    import open3d  # noqa: F401  (loads its OpenMP runtime before the limit)
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    numba.set_num_threads(1)


def process_pool(jobs: int) -> ProcessPoolExecutor:
    """A pool of ``jobs`` spawned worker processes, one library thread each."""
    context = multiprocessing.get_context("spawn")
    return ProcessPoolExecutor(jobs, mp_context=context, initializer=_one_thread)

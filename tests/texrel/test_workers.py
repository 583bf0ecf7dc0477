import os

import pytest
from threadpoolctl import threadpool_info

from texrel.errors import TexrelError
from texrel.workers import limit_threads, process_pool, tbb_threads


def _threads(_):
    import numba

    limits = {i["num_threads"] for i in threadpool_info() if i["user_api"] in ("openmp", "blas")}
    return numba.get_num_threads(), limits


def test_pool_workers_run_one_library_thread():
    with process_pool(2) as pool:
        for numba_threads, limits in pool.map(_threads, range(4)):
            assert numba_threads == 1 and limits == {1}


def _limited(threads):
    limit_threads(threads)
    return _threads(None), tbb_threads()


def test_limit_threads_bounds_every_runtime():
    # a spawned process, so that the limits do not outlive the test
    with process_pool(1) as pool:
        for threads in range(1, min(2, len(os.sched_getaffinity(0))) + 1):
            (numba_threads, limits), tbb = pool.submit(_limited, threads).result()
            assert numba_threads == threads and limits == {threads} and tbb == threads


def test_limit_threads_takes_only_the_cpus_of_the_process():
    for threads in (0, -1, len(os.sched_getaffinity(0)) + 1):
        with pytest.raises(TexrelError, match=f"threads {threads}: must be 1 to"):
            limit_threads(threads)

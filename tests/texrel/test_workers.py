from threadpoolctl import threadpool_info

from texrel.workers import process_pool


def _threads(_):
    import numba

    limits = {i["num_threads"] for i in threadpool_info() if i["user_api"] in ("openmp", "blas")}
    return numba.get_num_threads(), limits


def test_pool_workers_run_one_library_thread():
    with process_pool(2) as pool:
        for numba_threads, limits in pool.map(_threads, range(4)):
            assert numba_threads == 1 and limits == {1}

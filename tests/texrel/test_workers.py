import os
import threading
from functools import partial

import pytest
from threadpoolctl import threadpool_info

from texrel.errors import TexrelError
from texrel.workers import (
    limit_tasks,
    limit_threads,
    process_pool,
    run_chains,
    task_threads,
    tbb_threads,
)

CPUS = len(os.sched_getaffinity(0))


def _threads(_):
    import numba

    limits = {i["num_threads"] for i in threadpool_info() if i["user_api"] in ("openmp", "blas")}
    return numba.get_num_threads(), limits


def test_pool_workers_run_one_library_thread_and_one_task():
    with process_pool(2) as pool:
        for numba_threads, limits in pool.map(_threads, range(4)):
            assert numba_threads == 1 and limits == {1}
        assert set(pool.map(partial(_call, task_threads), range(2))) == {1}


def _call(fn, _):
    return fn()


def _limited(threads):
    limit_threads(threads)
    return _threads(None), tbb_threads()


def test_limit_threads_bounds_every_runtime():
    # a spawned process, so that the limits do not outlive the test
    with process_pool(1) as pool:
        for threads in range(1, min(2, len(os.sched_getaffinity(0))) + 1):
            (numba_threads, limits), tbb = pool.submit(_limited, threads).result()
            assert numba_threads == threads and limits == {threads} and tbb == threads


def _casting(_):
    # in a pool worker: one library thread, the capture's two task threads
    limit_tasks(2)
    during = run_chains([[tbb_threads], [tbb_threads]])
    return during, tbb_threads()


@pytest.mark.skipif(CPUS < 2, reason="two task threads need two CPUs")
def test_chains_run_at_once_let_open3d_cast_on_each_of_their_threads():
    # Open3D's casts keep the GIL: while chains run at once its TBB may use
    # every thread of the run, and afterwards the library threads again
    with process_pool(1) as pool:
        assert pool.submit(_casting, 0).result() == ([2, 2], 1)


def test_limit_threads_takes_only_the_cpus_of_the_process():
    for threads in (0, -1, len(os.sched_getaffinity(0)) + 1):
        with pytest.raises(TexrelError, match=f"threads {threads}: must be 1 to"):
            limit_threads(threads)


def _append(k, step, log):
    return [*log, (k, step)]


@pytest.mark.parametrize("threads", sorted({1, min(2, CPUS)}))
def test_chains_run_their_steps_in_turn_and_keep_their_order(tasks, threads):
    tasks(threads)
    chains = [[partial(list)] + [partial(_append, k, i) for i in range(3)] for k in range(5)]
    assert run_chains(chains) == [[(k, 0), (k, 1), (k, 2)] for k in range(5)]
    assert run_chains([]) == []


@pytest.mark.skipif(CPUS < 2, reason="one CPU: one task at a time")
def test_chains_run_at_once_on_the_task_threads(tasks):
    """Two chains meet at a barrier: only steps run at the same time pass it
    (on one task thread the first would wait for the second in vain)."""
    tasks(2)
    meet = threading.Barrier(2, timeout=30)
    assert sorted(run_chains([[meet.wait], [meet.wait]])) == [0, 1]  # each thread's arrival


def _fail(_):
    raise ValueError("step 1 of chain 1")


@pytest.mark.parametrize("threads", sorted({1, min(2, CPUS)}))
def test_a_failing_step_ends_the_run_with_its_error_and_runs_no_step_after_it(tasks, threads):
    tasks(threads)
    after = []
    chains = [[partial(list)], [partial(list), _fail, after.append]]
    with pytest.raises(ValueError, match="step 1 of chain 1"):
        run_chains(chains)
    assert after == []


def test_a_chain_without_steps_is_named():
    with pytest.raises(TexrelError, match=r"chains \[1\]: a chain needs at least one step"):
        run_chains([[partial(list)], []])


def test_limit_tasks_takes_only_the_cpus_of_the_process(tasks):
    for threads in (0, -1, CPUS + 1):
        with pytest.raises(TexrelError, match=f"threads {threads}: must be 1 to {CPUS}"):
            tasks(threads)
    tasks(1)
    assert task_threads() == 1

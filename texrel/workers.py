"""Thread limits of a process, worker process pools for per-sample work,
and independent tasks of one job run at once on threads.

The pools' workers are spawned (no forked library state) and run every
runtime on one thread, the pool being the parallelism: idle threads spin and
starve the other workers (two Kinect texlet workers on two cores were 1.4x
slower with them). The runtimes are numba's, OpenMP and BLAS (through
threadpoolctl) and the TBB that Open3D's registration runs on; OpenCV keeps
its threads, which SGBM gains from. On the 2-core machines measured, even a
lone process is mostly faster on one thread than on two (one and two in
turns: pose of one object 363-393 against 446-539 ms, a raycast view 198-207
against 229-234 ms): waking a second thread for each small parallel loop
costs more than the loop. Recognition of one capture is the exception, 17 %
faster on two (README, Speed and scale).

Coarser work uses the cores instead: :func:`run_chains` runs independent
tasks (a capture's cameras, each rendered and sensed) on up to
:func:`task_threads` threads of one process, each task on one library
thread but Open3D's TBB on all of them: its ray casts keep the GIL, so
while one task casts the others wait, and the cast is the part left to
share the cores (a capture 0.7-0.9x, in turns). A pool's workers run one
task at a time, the pool being the parallelism there too.
"""

from __future__ import annotations

import ctypes
import importlib.util
import multiprocessing
import os
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, ThreadPoolExecutor, wait
from functools import lru_cache
from pathlib import Path

from texrel.defaults import TASKS
from texrel.errors import TexrelError

__all__ = [
    "limit_tasks",
    "limit_threads",
    "process_pool",
    "run_chains",
    "task_threads",
    "tbb_threads",
]

_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
_MAX_ALLOWED_PARALLELISM = 0  # tbb::global_control::parameter


class _GlobalControl(ctypes.Structure):
    """oneTBB's ``tbb::detail::d1::global_control``: value, reserved, parameter."""

    _fields_ = [("value", ctypes.c_size_t), ("reserved", ctypes.c_ssize_t), ("param", ctypes.c_int)]


_tbb_limit: list[_GlobalControl] = []  # the one in force, kept alive while it is


@lru_cache(maxsize=1)
def _tbb() -> ctypes.CDLL | None:
    """The TBB library Open3D loads (its wheel's own), or None without Open3D."""
    spec = importlib.util.find_spec("open3d")
    if spec is None or spec.origin is None:
        return None
    path = Path(spec.origin).parent / "libtbb.so.12"
    return ctypes.CDLL(str(path)) if path.exists() else None


def _limit_tbb(threads: int) -> None:
    tbb = _tbb()
    if tbb is None:
        return
    create = tbb._ZN3tbb6detail2r16createERNS0_2d114global_controlE
    destroy = tbb._ZN3tbb6detail2r17destroyERNS0_2d114global_controlE
    while _tbb_limit:
        destroy(ctypes.byref(_tbb_limit.pop()))
    control = _GlobalControl(threads, 0, _MAX_ALLOWED_PARALLELISM)
    create(ctypes.byref(control))
    _tbb_limit.append(control)


def tbb_threads() -> int | None:
    """TBB's thread limit in force, or None without Open3D's TBB."""
    tbb = _tbb()
    if tbb is None:
        return None
    active = tbb._ZN3tbb6detail2r127global_control_active_valueEi
    active.restype = ctypes.c_size_t
    return int(active(_MAX_ALLOWED_PARALLELISM))


def limit_threads(threads: int) -> None:
    """Run numba, OpenMP, BLAS and Open3D's TBB on at most ``threads`` threads
    in this process, from now on (OpenCV is left as it is).

    Raises
    ------
    TexrelError
        ``threads`` < 1 or above the CPUs this process may use.
    """
    _check(threads)
    os.environ.update({k: str(threads) for k in _ENV})  # for the runtimes loaded from now on
    import numba
    from threadpoolctl import threadpool_limits

    import texrel.jit  # noqa: F401  (numba's threading layer, before the first use)

    numba.set_num_threads(threads)  # starts numba's OpenMP runtime
    threadpool_limits(threads)  # and the limit for the runtimes loaded already
    _limit_tbb(threads)


def _cpus() -> int:
    return len(os.sched_getaffinity(0))


def _check(threads: int) -> int:
    cpus = _cpus()
    if not 1 <= threads <= cpus:
        raise TexrelError(f"threads {threads}: must be 1 to {cpus}, the CPUs of this process")
    return threads


_tasks: list[int] = []  # the task limit in force, if one was set


def limit_tasks(threads: int) -> None:
    """Run at most ``threads`` tasks of one job at once in this process
    (:func:`run_chains`), from now on.

    Raises
    ------
    TexrelError
        ``threads`` < 1 or above the CPUs this process may use.
    """
    _tasks[:] = [_check(threads)]


def task_threads() -> int:
    """The steps :func:`run_chains` runs at once: the limit set
    (:func:`limit_tasks`), else :data:`~texrel.defaults.TASKS`, else the
    CPUs this process may use."""
    return _tasks[0] if _tasks else min(TASKS or _cpus(), _cpus())


def run_chains(chains) -> list:
    """Run chains of steps, up to :func:`task_threads` steps at once, each on
    one library thread; the last step's result of each chain, in order.

    A chain is a sequence of callables: its first takes no argument, each
    next one the result of the one before. A chain's steps run in turn; the
    steps of different chains interleave, so that no thread idles while
    another chain has a step ready. The chains must be independent (no
    shared random generator, no shared state written): the results are then
    the same whatever the threads. Compiled kernels release the GIL (numba's
    ``nogil``), so the steps run on separate cores; calls that keep it
    (Open3D's ray casting) take turns, each on as many TBB threads as the
    run has (:func:`tbb_threads` until the run ends).

    Raises
    ------
    TexrelError
        A chain without steps.
    """
    chains = [list(chain) for chain in chains]
    empty = [k for k, chain in enumerate(chains) if not chain]
    if empty:
        raise TexrelError(f"chains {empty}: a chain needs at least one step")
    threads = min(task_threads(), len(chains))
    if threads <= 1:
        return [_run_chain(chain) for chain in chains]
    tbb = tbb_threads()  # Open3D's casts keep the GIL: each on every thread of the run
    raised = tbb is not None and tbb < threads
    if raised:
        _limit_tbb(threads)
    try:
        return _interleave(chains, threads)
    finally:
        if raised:
            _limit_tbb(tbb)


def _interleave(chains: list, threads: int) -> list:
    """:func:`run_chains` on ``threads`` threads, each on one library thread."""
    import numba

    import texrel.jit  # noqa: F401  (numba's threading layer, before the first use)

    results: list = [None] * len(chains)
    with ThreadPoolExecutor(threads, initializer=numba.set_num_threads, initargs=(1,)) as pool:
        running = {pool.submit(chain[0]): (k, 0) for k, chain in enumerate(chains)}
        try:
            while running:
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for future in done:
                    k, step = running.pop(future)
                    value = future.result()
                    if step + 1 < len(chains[k]):
                        running[pool.submit(chains[k][step + 1], value)] = (k, step + 1)
                    else:
                        results[k] = value
        except BaseException:
            pool.shutdown(cancel_futures=True)
            raise
    return results


def _run_chain(chain):
    value = chain[0]()
    for step in chain[1:]:
        value = step(value)
    return value


def _one_thread() -> None:
    limit_threads(1)
    limit_tasks(1)


def process_pool(jobs: int) -> ProcessPoolExecutor:
    """A pool of ``jobs`` spawned worker processes, one library thread and
    one task at a time each."""
    context = multiprocessing.get_context("spawn")
    return ProcessPoolExecutor(jobs, mp_context=context, initializer=_one_thread)

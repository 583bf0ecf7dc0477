"""Where a run's samples are made: this process, a pool of worker processes, or Ray.

With one worker the samples are made in the calling process; with more,
worker processes make them and are replaced after ``recycle`` samples
(:func:`_recycled_pool`), and leave when the run that started them dies.
They are forked from a fork server that has imported the modules they run
on (:data:`PRELOAD`) and holds nothing else (no library state or thread of
the run's process), so a worker, a replaced one too, starts without
importing them; :func:`start_fork_server` starts it while the run checks
and loads its inputs. Ray workers write nothing to the dataset's disk: each
sample's files come back to the driver (:func:`sim.output.pack_sample`), so
the nodes need the inputs (the cell and object files, at the same paths and
with the same contents, which each worker checks) but no shared disk.
"""

from __future__ import annotations

import os
import resource
import select
import socket
import threading
from dataclasses import dataclass
from pathlib import Path

from sim.generate.manifest import input_hashes, sha256
from sim.generate.plan import GenerateConfig, Task
from sim.generate.worker import Worker
from sim.output import pack_sample, unpack_sample
from texrel.errors import TexrelError

__all__ = ["EXECUTORS", "PRELOAD", "Made", "execute", "start_fork_server"]


@dataclass(frozen=True)
class Made:
    """A finished sample, where it was made and its worker's peak memory."""

    scene_id: int
    im_id: int
    node: str  # the host, or the Ray node id
    pid: int  # the worker process
    peak_rss: int  # bytes, the worker process's peak resident set so far


EXECUTORS = ("local", "ray")


def _made(task: Task, node: str) -> Made:
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: KiB
    return Made(task.scene_id, task.im_id, node, os.getpid(), peak)


_WORKER: Worker | None = None


def _watch_parent(parent: int) -> None:
    """Leave when the process that started the run is gone (a killed run): a
    pid file descriptor turns readable when its process ends."""
    try:
        fd = os.pidfd_open(parent)
    except ProcessLookupError:
        os._exit(1)

    def watch() -> None:
        select.select([fd], [], [])
        os._exit(1)

    threading.Thread(target=watch, name="texrel-parent-watch", daemon=True).start()


# what a worker runs on, lazy imports included: the fork server imports them once for all
PRELOAD = (
    "sim.generate.executors",
    "sim.config",
    "sim.objects",
    "sim.cell",
    "sim.render.raycast",
    "sim.placement.physics",
    "sim._noise",
    "pybullet",
    "colour",
)


def start_fork_server() -> None:
    """Start the fork server of the local pools (once per process) with
    :data:`PRELOAD` imported; it imports them while the caller goes on."""
    import multiprocessing
    import multiprocessing.forkserver

    multiprocessing.set_forkserver_preload(list(PRELOAD))
    multiprocessing.forkserver.ensure_running()


def _init(config: GenerateConfig, threads: int, parent: int, inputs) -> None:
    global _WORKER
    _watch_parent(parent)
    _WORKER = Worker(config, threads, inputs)


def _run(task: Task, folder: str) -> Made:
    _WORKER.run(task, Path(folder) / f"{task.scene_id:06d}")
    return _made(task, socket.gethostname())


def _check_inputs(config: GenerateConfig, hashes: dict[str, str], node: str) -> None:
    for key in ("scene", "objects"):
        path = getattr(config, key)
        if not Path(path).is_file():
            raise TexrelError(f"node {node}: {path}: missing (every node needs the inputs)")
        if sha256(path) != hashes[key]:
            raise TexrelError(f"node {node}: {path}: differs from the driver's copy")


def execute(config, todo, folder, workers, executor, ray_address, recycle, done, inputs) -> None:
    """Make the samples ``todo`` into ``folder`` (the split's) with ``executor``,
    calling ``done`` with the :class:`Made` of each, in completion order.
    ``inputs``: the run's cell and objects (:func:`sim.generate.worker.
    load_inputs`), handed to the workers of this machine."""
    threads = max(1, len(os.sched_getaffinity(0)) // workers)
    if executor == "ray":
        _execute_ray(config, todo, folder, workers, ray_address, recycle, threads, done)
    elif workers == 1:
        worker = Worker(config, inputs=inputs)
        for task in todo:
            worker.run(task, folder / f"{task.scene_id:06d}")
            done(_made(task, socket.gethostname()))
    else:
        jobs = [(_run, (t, str(folder))) for t in todo]
        args = (config, threads, os.getpid(), inputs)
        for made in _recycled_pool(jobs, workers, recycle, _init, args):
            done(made)


def _recycled_pool(jobs, workers: int, recycle: int, initializer=None, initargs=()):
    """Results of ``fn(*args)`` for every (fn, args) of ``jobs``, in completion
    order, from ``workers`` processes forked from the fork server
    (:func:`start_fork_server`) that each run at most ``recycle`` jobs: a
    fresh pool per batch of ``workers * recycle`` jobs (the executor's own
    replacement of retired workers can stall, CPython gh-115634; a batch
    never needs one)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    start_fork_server()
    batch = workers * recycle
    for start in range(0, len(jobs), batch):
        with ProcessPoolExecutor(
            workers,
            mp_context=multiprocessing.get_context("forkserver"),
            initializer=initializer,
            initargs=initargs,
            max_tasks_per_child=recycle,
        ) as pool:
            futures = [pool.submit(fn, *args) for fn, args in jobs[start : start + batch]]
            for future in as_completed(futures):
                yield future.result()


def _execute_ray(config, todo, folder, workers, address, recycle, threads, done) -> None:
    try:
        import ray
    except ImportError:
        raise TexrelError("--executor ray needs Ray: pip install 'texrel-sim[ray]'") from None
    if address:
        ray.init(address=address, log_to_driver=False)
    else:
        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    hashes = input_hashes(config)
    try:
        # a lost worker or node is retried; an error of the pipeline would only recur
        @ray.remote(max_retries=3, num_cpus=1, max_calls=recycle)
        def run(task: Task) -> tuple[Made, dict[str, bytes]]:
            global _WORKER
            node = ray.get_runtime_context().get_node_id()
            if _WORKER is None:
                _check_inputs(config, hashes, node)
                _WORKER = Worker(config, threads)
            files = pack_sample(task.im_id, _WORKER.make(task))
            return _made(task, node), files

        pending = {run.remote(t): t for t in todo}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            task = pending.pop(ready[0])
            try:
                made, files = ray.get(ready[0])
            except ray.exceptions.RayTaskError as exc:
                if isinstance(exc.cause, TexrelError):
                    raise TexrelError(str(exc.cause)) from None
                raise
            unpack_sample(folder / f"{task.scene_id:06d}", files)
            done(made)
    finally:
        ray.shutdown()

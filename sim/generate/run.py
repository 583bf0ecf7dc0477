"""Making a dataset, or one shard of it: plan, prepare, execute, assemble.

A sample is complete once its entry file is written (:mod:`sim.output`); a
re-run of the same command makes only the missing ones, and a dataset's
manifest (:mod:`sim.generate.manifest`) refuses a re-run with other
arguments.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from sim.defaults import RECYCLE_AFTER
from sim.generate.executors import Made, execute, start_fork_server
from sim.generate.manifest import manifest, prepare
from sim.generate.plan import GenerateConfig, Task, check_run, plan, shard_of
from sim.generate.worker import load_inputs
from sim.output import SAMPLES, assemble_scene

__all__ = ["generate"]


def split_of(config: GenerateConfig) -> str:
    """BOP split folder: ``train`` for object sets, ``test`` for tables."""
    return "train" if config.kind == "objects" else "test"


def _done(folder: Path, task: Task) -> bool:
    return (folder / f"{task.scene_id:06d}" / SAMPLES / f"{task.im_id:06d}.json").exists()


class _Progress:
    """A tqdm bar on a terminal, else a log line every 10 % (rate and ETA)."""

    def __init__(self, total: int, log):
        self.total, self.done, self.log, self.t0 = total, 0, log, time.perf_counter()
        self.bar = None
        if sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="sample", smoothing=0.1)
        self.next = max(1, total // 10)

    def step(self) -> None:
        self.done += 1
        if self.bar is not None:
            self.bar.update()
            return
        if self.done % self.next == 0 or self.done == self.total:
            rate = self.done / max(time.perf_counter() - self.t0, 1e-9)
            eta = (self.total - self.done) / rate
            self.log(
                f"generate: {self.done}/{self.total} samples, {rate:.2f} samples/s, ETA {eta:.0f} s"
            )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def generate(
    config: GenerateConfig,
    out,
    workers: int = 1,
    executor: str = "local",
    ray_address: str | None = None,
    overwrite: bool = False,
    log=print,
    shard: tuple[int, int] = (0, 1),
    recycle: int = RECYCLE_AFTER,
    on_sample: Callable[[Made], None] | None = None,
) -> dict:
    """Make (or finish) a dataset, or one shard of it, in ``out``.

    Parameters
    ----------
    config : GenerateConfig
    out : str or Path
    workers : int
        Processes (local) or Ray CPUs (a local Ray).
    executor : str
        ``local`` or ``ray``.
    ray_address : str or None
        A running Ray cluster to use.
    overwrite : bool
        Replace a dataset in ``out`` that was made with other arguments.
    log : callable
        Where progress lines go when not on a terminal.
    shard : (int, int)
        ``(i, n)``: make only shard i of n (:func:`shard_of`); join the n
        folders with :func:`sim.generate.manifest.merge_shards`.
    recycle : int
        Samples a worker process makes before a fresh one replaces it (with
        more than one worker, or Ray).
    on_sample : callable or None
        Called with a :class:`Made` for every sample made, in completion order.

    Returns
    -------
    dict of counts: ``samples`` (of this shard), ``made`` (this run), ``scenes``.
    """
    from sim.calibration import units
    from sim.objects import ObjectSet, export_models
    from sim.sensor_names import check_sensors

    out = Path(out)
    if executor == "local" and isinstance(workers, int) and workers > 1:
        start_fork_server()  # the workers' imports made while the run is checked and loaded
    check_run(config, workers, executor, shard, recycle)  # the cell first: a bad one fails fast
    cell, objects = load_inputs(config)
    # the sensors in the cell's order, None for all: one choice, one dataset
    config = replace(config, sensors=check_sensors(cell, config.sensors))
    everything = plan(config, [o.id for o in objects.objects])
    tasks = shard_of(everything, shard)
    prepare(out, manifest(config, everything), overwrite)
    folder = out / split_of(config)
    todo = [t for t in tasks if not _done(folder, t)]
    part = f" (shard {shard[0]}/{shard[1]})" if shard[1] > 1 else ""
    log(
        f"generate: {len(tasks)} samples{part}, {len(tasks) - len(todo)} already done, "
        f"{workers} worker(s), executor {executor}"
    )
    progress = _Progress(len(todo), log)

    def done(made: Made) -> None:
        progress.step()
        if on_sample is not None:
            on_sample(made)

    try:
        if todo:
            units(cell)  # calibrated once here, read from disk by the workers on this machine
            execute(
                config, todo, folder, workers, executor, ray_address, recycle, done, (cell, objects)
            )
    finally:
        progress.close()
    scenes = sorted({t.scene_id for t in tasks})
    for scene_id in scenes:
        assemble_scene(folder / f"{scene_id:06d}")
    whole = config.distractors or not config.subset  # distractors: any object of the set
    used = [o for o in objects.objects if whole or o.id in config.subset]
    export_models(ObjectSet(objects.name, objects.file, tuple(used)), out)
    return {"samples": len(tasks), "made": len(todo), "scenes": len(scenes)}

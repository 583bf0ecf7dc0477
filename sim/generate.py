"""Synthetic datasets (paper §IV-A, §V): many sensed samples in BOP format.

``objects`` sets hold one scene per object with ``samples`` resting poses
spread evenly over the lighting presets (§IV-A: 30 per object, 10 per
preset); ``tables`` sets hold one scene per table of separated objects
(§V). Every sample has its own seed, derived from the dataset seed and the
sample's (scene, image) ids, so the files are the same whatever the number
of workers; with ``randomise`` its conditions (:mod:`sim.randomise`) are
drawn from a child of that seed (:func:`conditions_of`), so the rest of the
sample draws as without. A sample is complete once its entry file is written
(:mod:`sim.output`); a re-run of the same command makes only the missing
ones, and a dataset's manifest refuses a re-run with other arguments.

A run can be split: ``shard=(i, n)`` makes every n-th sample of the plan from
the i-th, so that a batch scheduler's array job makes a dataset in n
folders, which :func:`merge_shards` joins into the files of one run. Worker
processes are replaced after ``recycle`` samples and leave when the run
that started them dies. Ray workers write nothing to the dataset's disk:
each sample's files come back to the driver (:func:`sim.output.pack_sample`),
so the nodes need the inputs (the cell and object files, at the same paths
and with the same contents, which each worker checks) but no shared disk.
"""

from __future__ import annotations

import hashlib
import json
import os
import resource
import shutil
import socket
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from sim.defaults import ORPHAN_POLL, RECYCLE_AFTER
from sim.output import SAMPLES, assemble_scene, pack_sample, unpack_sample, write_sample
from texrel.bop import read_json, write_json
from texrel.dataset_info import DATASET_INFO, DatasetInfo, write_dataset_info
from texrel.errors import TexrelError
from texrel.workers import limit_threads

__all__ = [
    "EXECUTORS",
    "GenerateConfig",
    "Made",
    "Task",
    "Worker",
    "check_run",
    "conditions_of",
    "generate",
    "merge_shards",
    "plan",
    "shard_of",
]

MANIFEST = "manifest.json"
# how a sample's seeds drive placement, rendering and sensing: a dataset made by
# another generator version is not continued (2: one generator per sample, placement
# first, then the sensors' seed; scipy's uniform rotations; 3: sensor effects;
# 4: spectral colour; 5: amodal masks; 6: the cell's fixtures in view; 7: the table's
# finish, pile tables, randomised conditions)
GENERATOR_VERSION = 7


@dataclass(frozen=True)
class GenerateConfig:
    """Everything that decides a dataset's content (and so its manifest).

    ``kind`` is ``objects`` (one scene per object, ``samples`` images over the
    lighting presets) or ``tables`` (one scene per table of ``per_table``
    objects in ``layout``, :data:`sim.placement.layouts.LAYOUTS`, presets in turn,
    plus ``distractors`` objects of the set outside ``subset``: parts a model
    trained on ``subset`` has never seen). ``effects_off`` names the cell's
    sensor effects (:data:`sim.sensor_specs.EFFECTS`) switched off for this run;
    ``randomise`` draws each sample's conditions from the cell's
    ``[randomise]`` ranges (:mod:`sim.randomise`).
    """

    scene: str
    objects: str
    kind: str
    seed: int
    lighting: tuple[str, ...]
    backend: str = "raycast"
    samples: int = 30
    subset: tuple[int, ...] = ()
    tables: int = 0
    per_table: tuple[int, int] = (3, 6)
    effects_off: tuple[str, ...] = ()
    layout: str = "separated"
    distractors: int = 0
    randomise: bool = False


@dataclass(frozen=True)
class Task:
    """One sample to make: image ``im_id`` of scene ``scene_id``."""

    scene_id: int
    im_id: int
    lighting: str
    obj_ids: tuple[int, ...] = ()  # objects of a single-object scene, else drawn per table


@dataclass(frozen=True)
class Made:
    """A finished sample, where it was made and its worker's peak memory."""

    scene_id: int
    im_id: int
    node: str  # the host, or the Ray node id
    pid: int  # the worker process
    peak_rss: int  # bytes, the worker process's peak resident set so far


EXECUTORS = ("local", "ray")


def _check_int(name: str, value, least: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < least:
        raise TexrelError(f"{name} must be an integer >= {least}, got {value!r}")


def check_run(
    config: GenerateConfig,
    workers: int = 1,
    executor: str = "local",
    shard: tuple[int, int] = (0, 1),
    recycle: int = RECYCLE_AFTER,
) -> None:
    """Raise TexrelError, naming the bad value, unless the run can be made:
    known kind, backend, executor and lighting presets of the cell, counts >= 1,
    a shard ``(i, n)`` with 0 <= i < n."""
    from sim.cell import check_lighting
    from sim.config import load_cell
    from sim.placement.layouts import LAYOUTS
    from sim.render import BACKENDS
    from sim.sensor_specs import EFFECTS

    if config.kind not in ("objects", "tables"):
        raise TexrelError(f"kind must be objects or tables, got {config.kind!r}")
    if config.backend not in BACKENDS:
        raise TexrelError(f"unknown backend {config.backend!r}; choose from {list(BACKENDS)}")
    if executor not in EXECUTORS:
        raise TexrelError(f"executor must be one of {list(EXECUTORS)}, got {executor!r}")
    _check_int("seed", config.seed, 0)
    _check_int("workers", workers, 1)
    _check_int("recycle", recycle, 1)
    index, count = shard
    _check_int("shard count", count, 1)
    _check_int("shard index", index, 0)
    if index >= count:
        raise TexrelError(f"shard index must be below the shard count, got {index}/{count}")
    check_lighting(load_cell(config.scene), config.lighting)
    unknown = sorted(set(config.effects_off) - set(EFFECTS))
    if unknown:
        raise TexrelError(f"unknown effects {unknown}; the cell's effects are {list(EFFECTS)}")
    if config.kind == "objects" and config.samples < 1:
        raise TexrelError(f"samples must be >= 1, got {config.samples}")
    lo, hi = config.per_table
    if config.kind == "tables" and (config.tables < 1 or not 1 <= lo <= hi):
        raise TexrelError(
            f"tables must be >= 1 and objects per table 1 <= lo <= hi, "
            f"got {config.tables} tables of {lo}-{hi}"
        )
    if config.distractors < 0 or (config.distractors and config.kind != "tables"):
        raise TexrelError(
            f"distractors must be >= 0 and on tables, got {config.distractors} on {config.kind}"
        )
    if config.layout not in LAYOUTS:
        raise TexrelError(f"layout must be one of {list(LAYOUTS)}, got {config.layout!r}")
    if config.layout != "separated" and (config.kind != "tables" or lo < 2):
        raise TexrelError(
            f"a {config.layout} layout needs tables of at least 2 objects, got {config.kind} "
            f"of {lo}-{hi}"
        )


def plan(config: GenerateConfig, ids: list[int]) -> list[Task]:
    """The samples of a dataset, in a fixed order; ``ids`` are the set's object ids."""
    presets = config.lighting
    missing = sorted(set(config.subset) - set(ids))
    if missing:
        raise TexrelError(f"{config.objects}: no objects with ids {missing}")
    if config.distractors and not set(ids) - set(config.subset or ids):
        raise TexrelError(
            f"distractors {config.distractors}: {config.objects} has no objects outside the "
            "subset to draw them from"
        )
    if config.kind == "objects":
        if config.samples % len(presets):
            raise TexrelError(
                f"--samples {config.samples} is not a multiple of the {len(presets)} presets"
            )
        per = config.samples // len(presets)
        chosen = [i for i in ids if not config.subset or i in config.subset]
        return [
            Task(obj, k * per + j, preset, (obj,))
            for obj in chosen
            for k, preset in enumerate(presets)
            for j in range(per)
        ]
    return [Task(t, 0, presets[t % len(presets)]) for t in range(config.tables)]


def shard_of(tasks: list[Task], shard: tuple[int, int]) -> list[Task]:
    """The samples of shard ``(i, n)``: every n-th of the plan from the i-th.

    Each sample draws from its own seed, so the shards of a plan together make
    the same files as one run, however they are scheduled."""
    index, count = shard
    return tasks[index::count]


def _seeds(config: GenerateConfig, task: Task) -> np.random.SeedSequence:
    return np.random.SeedSequence([config.seed, task.scene_id, task.im_id])


def conditions_of(config: GenerateConfig, cell, task: Task):
    """The randomised conditions of sample ``task`` (None unless
    ``config.randomise``), drawn from the first child of its seed.

    Parameters
    ----------
    config : GenerateConfig
    cell : CellSpec
        The run's cell (its ``randomise`` ranges and ``task.lighting`` preset).
    task : Task

    Returns
    -------
    Conditions or None
    """
    from sim.randomise import draw_conditions

    if not config.randomise:
        return None
    rng = np.random.default_rng(_seeds(config, task).spawn(1)[0])
    return draw_conditions(cell.randomise, cell, cell.lighting[task.lighting], rng)


class Worker:
    """Makes samples in one process: the cell, the objects, a renderer and physics."""

    def __init__(self, config: GenerateConfig, threads: int | None = None):
        from sim.config import load_cell
        from sim.objects import load_objects
        from sim.placement.physics import Placer
        from sim.render import create_renderer

        if threads:  # the worker's share of the cores, at most its own node's
            limit_threads(min(threads, len(os.sched_getaffinity(0))))
        self.config = config
        self.cell = load_cell(config.scene).without(config.effects_off)
        self.objects = load_objects(config.objects)
        self.renderer = create_renderer(config.backend)  # raycast: on the threads above
        self.placer = Placer()

    def specs(self, task: Task, rng: np.random.Generator):
        if task.obj_ids:
            return [self.objects.get(i) for i in task.obj_ids]
        pool = [
            o for o in self.objects.objects if not self.config.subset or o.id in self.config.subset
        ]
        lo, hi = self.config.per_table
        n = int(rng.integers(lo, hi + 1))
        chosen = [pool[i] for i in rng.choice(len(pool), size=min(n, len(pool)), replace=False)]
        if self.config.distractors:
            others = [o for o in self.objects.objects if o not in pool]
            k = min(self.config.distractors, len(others))
            chosen += [others[i] for i in rng.choice(len(others), size=k, replace=False)]
        return chosen

    def make(self, task: Task):
        """The sample's Shot: placed, rendered and sensed from its own seed."""
        from sim.cell import capture

        rng = np.random.default_rng(_seeds(self.config, task))
        specs = self.specs(task, rng)
        return capture(
            self.cell,
            specs,
            task.lighting,
            self.renderer,
            rng,
            self.placer,
            layout=self.config.layout,
            conditions=conditions_of(self.config, self.cell, task),
        )

    def run(self, task: Task, folder: Path) -> None:
        """Make one sample and write it into ``folder`` (its scene folder)."""
        write_sample(folder, task.im_id, self.make(task))


def _sha256(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _versions() -> dict:
    import cv2
    import open3d
    import pybullet  # noqa: F401  (its version is not exposed; the wheel pins it)

    import texrel

    return {
        "texrel": texrel.__version__,
        "numpy": np.__version__,
        "open3d": open3d.__version__,
        "opencv": cv2.__version__,
        "python": sys.version.split()[0],
    }


def manifest(config: GenerateConfig, tasks: list[Task]) -> dict:
    """What a dataset is made of: its arguments, input hashes, versions and counts."""
    return {
        "generator": GENERATOR_VERSION,
        "config": asdict(config),
        "hashes": {"scene": _sha256(config.scene), "objects": _sha256(config.objects)},
        "versions": _versions(),
        "counts": {"scenes": len({t.scene_id for t in tasks}), "samples": len(tasks)},
    }


def dataset_info(m: dict) -> DatasetInfo:
    """What texrel reads of a manifest ``m`` (texrel's ``dataset_info.json``):
    the generator, its arguments and versions; the seed; the effects off; and
    the design, every argument but those and the input paths."""
    config = m["config"]
    design = {k: v for k, v in config.items() if k not in ("effects_off", "scene", "objects")}
    made_by = {"tool": "texrel-sim", **{k: m[k] for k in ("generator", "config", "versions")}}
    return DatasetInfo(made_by, config["seed"], tuple(config["effects_off"]), design)


def _identity(m: dict) -> dict:
    """What must match for a re-run to continue a dataset: everything but the
    input paths (their contents are hashed), as JSON would hold it."""
    m = json.loads(json.dumps(m))
    m["config"].pop("scene"), m["config"].pop("objects")
    return m


def split_of(config: GenerateConfig) -> str:
    """BOP split folder: ``train`` for object sets, ``test`` for tables."""
    return "train" if config.kind == "objects" else "test"


def _done(folder: Path, task: Task) -> bool:
    return (folder / f"{task.scene_id:06d}" / SAMPLES / f"{task.im_id:06d}.json").exists()


def _made(task: Task, node: str) -> Made:
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: KiB
    return Made(task.scene_id, task.im_id, node, os.getpid(), peak)


_WORKER: Worker | None = None


def _watch_parent(parent: int) -> None:
    """Leave when the process that started this one is gone (a killed run)."""

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(ORPHAN_POLL)
        os._exit(1)

    threading.Thread(target=watch, name="texrel-parent-watch", daemon=True).start()


def _init(config: GenerateConfig, threads: int, parent: int) -> None:
    global _WORKER
    _watch_parent(parent)
    _WORKER = Worker(config, threads)


def _run(task: Task, folder: str) -> Made:
    _WORKER.run(task, Path(folder) / f"{task.scene_id:06d}")
    return _made(task, socket.gethostname())


def _check_inputs(config: GenerateConfig, hashes: dict[str, str], node: str) -> None:
    for key in ("scene", "objects"):
        path = getattr(config, key)
        if not Path(path).is_file():
            raise TexrelError(f"node {node}: {path}: missing (every node needs the inputs)")
        if _sha256(path) != hashes[key]:
            raise TexrelError(f"node {node}: {path}: differs from the driver's copy")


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


def _execute(config, todo, folder, workers, executor, ray_address, recycle, done) -> None:
    threads = max(1, len(os.sched_getaffinity(0)) // workers)
    if executor == "ray":
        _execute_ray(config, todo, folder, workers, ray_address, recycle, threads, done)
    elif workers == 1:
        worker = Worker(config)
        for task in todo:
            worker.run(task, folder / f"{task.scene_id:06d}")
            done(_made(task, socket.gethostname()))
    else:
        jobs = [(_run, (t, str(folder))) for t in todo]
        for made in _recycled_pool(jobs, workers, recycle, _init, (config, threads, os.getpid())):
            done(made)


def _recycled_pool(jobs, workers: int, recycle: int, initializer=None, initargs=()):
    """Results of ``fn(*args)`` for every (fn, args) of ``jobs``, in completion
    order, from ``workers`` spawned processes that each run at most ``recycle``
    jobs: a fresh pool per batch of ``workers * recycle`` jobs (the executor's
    own replacement of retired workers can stall, CPython gh-115634; a batch
    never needs one)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    batch = workers * recycle
    for start in range(0, len(jobs), batch):
        with ProcessPoolExecutor(
            workers,
            mp_context=multiprocessing.get_context("spawn"),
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
    hashes = {"scene": _sha256(config.scene), "objects": _sha256(config.objects)}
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


def _prepare(out: Path, wanted: dict, overwrite: bool) -> None:
    """Make ``out`` ready for the dataset ``wanted`` describes (its manifest)."""
    target = out / MANIFEST
    if target.exists():
        if _identity(read_json(target)) != _identity(wanted):
            if not overwrite:
                raise TexrelError(
                    f"{out}: holds a dataset made with other arguments; "
                    "use --overwrite to replace it"
                )
            shutil.rmtree(out)
    elif out.exists() and any(out.iterdir()) and not overwrite:
        raise TexrelError(f"{out}: not empty and not a texrel dataset; use --overwrite")
    elif out.exists() and overwrite:
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    write_json(target, wanted)
    write_dataset_info(out, dataset_info(wanted))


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
        folders with :func:`merge_shards`.
    recycle : int
        Samples a worker process makes before a fresh one replaces it (with
        more than one worker, or Ray).
    on_sample : callable or None
        Called with a :class:`Made` for every sample made, in completion order.

    Returns
    -------
    dict of counts: ``samples`` (of this shard), ``made`` (this run), ``scenes``.
    """
    from sim.objects import ObjectSet, export_models, load_objects

    out = Path(out)
    check_run(config, workers, executor, shard, recycle)  # the cell first: a bad one fails fast
    objects = load_objects(config.objects)
    everything = plan(config, [o.id for o in objects.objects])
    tasks = shard_of(everything, shard)
    _prepare(out, manifest(config, everything), overwrite)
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
            _calibrate(config)  # once here, read from disk by the workers on this machine
            _execute(config, todo, folder, workers, executor, ray_address, recycle, done)
    finally:
        progress.close()
    scenes = sorted({t.scene_id for t in tasks})
    for scene_id in scenes:
        assemble_scene(folder / f"{scene_id:06d}")
    whole = config.distractors or not config.subset  # distractors: any object of the set
    used = [o for o in objects.objects if whole or o.id in config.subset]
    export_models(ObjectSet(objects.name, objects.file, tuple(used)), out)
    return {"samples": len(tasks), "made": len(todo), "scenes": len(scenes)}


def _calibrate(config: GenerateConfig) -> None:
    """Calibrate the workers' cell (:func:`sim.calibration.units`), so that its
    estimates are on disk before they start."""
    from sim.calibration import units
    from sim.config import load_cell

    units(load_cell(config.scene).without(config.effects_off))


ASSEMBLED = ("scene_camera_", "scene_gt_")  # scene files built from the samples' entries


def merge_shards(shards, out, overwrite: bool = False) -> dict:
    """Join shard folders of one dataset into ``out``: the files one run makes.

    Parameters
    ----------
    shards : sequence of str or Path
        Folders made by :func:`generate` with ``shard=(i, n)`` for one config.
    out : str or Path
        The merged dataset (created; refused if it holds another dataset,
        unless ``overwrite``).
    overwrite : bool

    Returns
    -------
    dict of counts: ``samples`` (in the merged folder), ``missing`` (of the
    plan, still to make: re-run ``generate`` on ``out``), ``scenes``.
    """
    shards, out = [Path(f) for f in shards], Path(out)
    if not shards:
        raise TexrelError("merge-shards needs at least one shard folder")
    manifests = [read_json(f / MANIFEST) for f in shards]
    for f, m in zip(shards[1:], manifests[1:], strict=True):
        if _identity(m) != _identity(manifests[0]):
            raise TexrelError(f"{f}: a shard of another dataset than {shards[0]}")
    if any(f.resolve() == out.resolve() for f in shards):
        raise TexrelError(f"{out}: is one of the shards; merge into a new folder")
    files: dict[Path, Path] = {}
    for f in shards:
        for path in sorted(f.rglob("*")):
            rel = path.relative_to(f)
            skip = rel.name in (MANIFEST, DATASET_INFO) or rel.name.startswith(ASSEMBLED)
            if not path.is_file() or skip:
                continue
            if rel in files and files[rel].read_bytes() != path.read_bytes():
                raise TexrelError(f"{path}: differs from {files[rel]}")
            files.setdefault(rel, path)
    _prepare(out, manifests[0], overwrite)
    entries = [r for r in files if r.parent.name == SAMPLES]
    for rel in sorted(files, key=lambda r: r.parent.name == SAMPLES):  # entries go last
        target = out / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(files[rel], target)
    scenes = sorted({r.parent.parent for r in entries})
    for scene in scenes:
        assemble_scene(out / scene)
    total = manifests[0]["counts"]["samples"]
    return {"samples": len(entries), "missing": total - len(entries), "scenes": len(scenes)}

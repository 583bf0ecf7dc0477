"""The plan of a dataset (paper §IV-A, §V): its config, its samples, shards and seeds.

``objects`` sets hold one scene per object with ``samples`` resting poses
spread evenly over the lighting presets (§IV-A: 30 per object, 10 per
preset); ``tables`` sets hold one scene per table of separated objects
(§V). Every sample has its own seed, derived from the dataset seed and the
sample's (scene, image) ids (:func:`seed_of`), so the files are the same
whatever the number of workers; with ``randomise`` its conditions
(:mod:`sim.randomise`) are drawn from a child of that seed
(:func:`conditions_of`), so the rest of the sample draws as without.

A run can be split: ``shard=(i, n)`` makes every n-th sample of the plan from
the i-th (:func:`shard_of`), so that a batch scheduler's array job makes a
dataset in n folders, which :func:`sim.generate.manifest.merge_shards` joins
into the files of one run.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.defaults import RECYCLE_AFTER
from texrel.errors import TexrelError

__all__ = [
    "GenerateConfig",
    "Task",
    "check_run",
    "conditions_of",
    "plan",
    "seed_of",
    "shard_of",
]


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
    ``[randomise]`` ranges (:mod:`sim.randomise`); ``sensors`` names the
    sensors rendered and written (:mod:`sim.sensor_names`, in the cell's
    order; None: every one).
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
    sensors: tuple[str, ...] | None = None


@dataclass(frozen=True)
class Task:
    """One sample to make: image ``im_id`` of scene ``scene_id``."""

    scene_id: int
    im_id: int
    lighting: str
    obj_ids: tuple[int, ...] = ()  # objects of a single-object scene, else drawn per table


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
    known kind, backend, executor, lighting presets and sensors of the cell,
    counts >= 1, a shard ``(i, n)`` with 0 <= i < n."""
    from sim.cell import check_lighting
    from sim.config import load_cell
    from sim.generate.executors import EXECUTORS
    from sim.placement.layouts import LAYOUTS
    from sim.render import BACKENDS
    from sim.sensor_names import check_sensors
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
    cell = load_cell(config.scene)
    check_lighting(cell, config.lighting)
    check_sensors(cell, config.sensors)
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


def seed_of(config: GenerateConfig, task: Task) -> np.random.SeedSequence:
    """The seed sample ``task`` draws from: the dataset seed and its (scene, image) ids."""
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
    rng = np.random.default_rng(seed_of(config, task).spawn(1)[0])
    return draw_conditions(cell.randomise, cell, cell.lighting[task.lighting], rng)

"""One process's maker of samples: placed, rendered and sensed from each sample's seed.

A :class:`Worker` holds what a process loads once (the cell, the objects, a
renderer and physics) and makes any sample of the plan
(:class:`sim.generate.plan.Task`) from its own seed
(:func:`sim.generate.plan.seed_of`), so that the files do not depend on which
worker made them.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from sim.generate.plan import GenerateConfig, Task, conditions_of, seed_of
from sim.output import write_sample
from texrel.workers import limit_tasks, limit_threads

__all__ = ["Worker", "load_inputs"]


def load_inputs(config: GenerateConfig):
    """The run's cell (its ``effects_off`` switched off) and object set, read
    from their files and validated."""
    from sim.config import load_cell
    from sim.objects import load_objects

    return load_cell(config.scene).without(config.effects_off), load_objects(config.objects)


class Worker:
    """Makes samples in one process: the cell, the objects, a renderer and physics.

    ``inputs`` are the cell and the object set as :func:`load_inputs` gives
    them, when the process that starts the worker has them validated already
    (a worker on this machine); None reads them from the files.
    """

    def __init__(self, config: GenerateConfig, threads: int | None = None, inputs=None):
        from sim.placement.physics import Placer
        from sim.render import create_renderer

        if threads:  # the worker's share of the cores, at most its own node's
            share = min(threads, len(os.sched_getaffinity(0)))
            limit_threads(share)
            limit_tasks(share)  # its captures' cameras at once
        self.config = config
        self.cell, self.objects = inputs or load_inputs(config)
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

        rng = np.random.default_rng(seed_of(self.config, task))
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
            sensors=self.config.sensors,
        )

    def run(self, task: Task, folder: Path) -> None:
        """Make one sample and write it into ``folder`` (its scene folder)."""
        write_sample(folder, task.im_id, self.make(task))

"""Synthetic datasets (paper §IV-A, §V): many sensed samples in BOP format.

:mod:`~sim.generate.plan` (the config, its checks, the samples, shards and
seeds), :mod:`~sim.generate.worker` (one sample made in one process),
:mod:`~sim.generate.executors` (local processes or Ray),
:mod:`~sim.generate.manifest` (what a dataset is made of; shards joined) and
:mod:`~sim.generate.run` (:func:`~sim.generate.run.generate`, which makes or
finishes a dataset).
"""

__all__: list[str] = []

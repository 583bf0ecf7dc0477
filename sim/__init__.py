"""sim: the simulated work cell that produces texrel's data types with ground truth.

Scene descriptions (``scenes/*.toml``) load into frozen specs
(:mod:`sim.config` reads a cell into :mod:`sim.cell_spec` and
:mod:`sim.sensor_specs`); the later stages place objects, render, model the
sensors and write datasets. ``sim`` depends on ``texrel``, never the reverse.
"""

__all__: list[str] = []

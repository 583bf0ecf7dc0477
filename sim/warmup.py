"""Compile every numba kernel once into numba's cache beside its source:
``make setup`` runs ``python -m sim.warmup``.

Each kernel compiles on its first call (``cache=True``), ≈ 20 s of one core
for a sample's kernels, in every process that finds no cached copy: in a
fresh clone that is every pytest worker, every generation worker and every
``texrel`` command run before one of them has written the cache. texrel's
own warm-up (:mod:`texrel.warmup`) compiles the recognition kernels; one
sample of the default cell generated compiles the simulator's.
"""

import tempfile
from pathlib import Path

from sim.generate.plan import GenerateConfig
from sim.generate.run import generate
from sim.workcell import SCENES
from texrel import warmup


def main() -> None:
    warmup.main()
    config = GenerateConfig(
        str(SCENES / "workcell.toml"),
        str(SCENES / "objects100.toml"),
        "objects",
        0,
        ("standard",),
        samples=1,
        subset=(1,),
    )
    with tempfile.TemporaryDirectory() as tmp:
        generate(config, Path(tmp) / "d", log=lambda _: None)


if __name__ == "__main__":
    main()

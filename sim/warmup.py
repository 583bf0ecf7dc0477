"""Compile every numba kernel once into numba's cache beside its source:
``make setup`` runs ``python -m sim.warmup``.

Each kernel compiles on its first call (``cache=True``), ≈ 20 s of one core
for a sample's kernels, in every process that finds no cached copy: in a
fresh clone that is every pytest worker, every generation worker and every
``texrel`` command run before one of them has written the cache. One sample
of the default cell generated, described and voted on by a two-sample forest
compiles them all once, here.
"""

import tempfile
from pathlib import Path

import numpy as np

from sim.generate import GenerateConfig, generate
from texrel.dataset import BopDataset
from texrel.recognize import Settings, describe
from texrel.training import train

ROOT = Path(__file__).parents[1]


def main() -> None:
    config = GenerateConfig(
        str(ROOT / "scenes" / "workcell.toml"),
        str(ROOT / "scenes" / "objects100.toml"),
        "objects",
        0,
        ("standard",),
        samples=1,
        subset=(1,),
    )
    with tempfile.TemporaryDirectory() as tmp:
        generate(config, Path(tmp) / "d", log=lambda _: None)
        (sample,) = BopDataset(Path(tmp) / "d", "train")
        x = describe(sample.capture, Settings())
    X = np.stack([x, x[::-1]])
    train(X, np.array([1, 2]), Settings()).votes(X)


if __name__ == "__main__":
    main()

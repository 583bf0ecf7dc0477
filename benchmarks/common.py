"""What the benchmarks share: the default scene of five placed objects, a
small generation config and a timer."""

import time
from pathlib import Path

import numpy as np

from sim.cell import workspace
from sim.config import load_cell
from sim.generate import GenerateConfig
from sim.objects import load_objects
from sim.placement import Placer, place_table
from sim.render import RenderScene, SceneObject

ROOT = Path(__file__).parents[1]
IDS = (1, 52, 60, 70, 75)  # block, striped can, printed tray, duck, lego brick


def median_time(fn, repeats: int = 7) -> float:
    """Median wall time (s) of ``repeats`` calls of ``fn``."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def default_scene(lighting: str = "standard") -> RenderScene:
    """The five objects of ``IDS`` at rest on the default cell's table (seed 0)."""
    cell = load_cell(ROOT / "scenes" / "workcell.toml")
    objects = load_objects(ROOT / "scenes" / "objects100.toml")
    specs = [objects.get(i) for i in IDS]
    with Placer() as placer:
        poses, _ = place_table(placer, specs, workspace(cell), np.random.default_rng(0))
    placed = tuple(SceneObject(s, p) for s, p in zip(specs, poses, strict=True))
    return RenderScene(cell, cell.lighting[lighting], placed)


def objects_config(subset: tuple[int, ...], samples: int) -> GenerateConfig:
    """Single-object samples of ``subset`` from the default cell and object
    set over the three lighting presets (seed 0)."""
    return GenerateConfig(
        str(ROOT / "scenes" / "workcell.toml"),
        str(ROOT / "scenes" / "objects100.toml"),
        "objects",
        0,
        ("standard", "dark", "bright"),
        samples=samples,
        subset=subset,
    )

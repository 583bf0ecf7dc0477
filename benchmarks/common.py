"""What the benchmarks share: the default scene of five placed objects, a
small generation config and set, an experiment runner and a timer. Every
benchmark runs texrel's default library threads, as its CLI does."""

import contextlib
import io
import json
import time
from pathlib import Path

import numpy as np

from sim.cell import workspace
from sim.config import load_cell
from sim.generate.plan import GenerateConfig
from sim.generate.run import generate
from sim.objects import load_objects
from sim.placement.layouts import place_table
from sim.placement.physics import Placer
from sim.render import RenderScene, SceneObject
from texrel.cli import main as texrel
from texrel.defaults import THREADS
from texrel.workers import limit_threads

ROOT = Path(__file__).parents[1]
limit_threads(THREADS)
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


def small_set(folder: Path) -> Path:
    """Objects 1-6, 12 samples each over the three presets, generated into ``folder``."""
    generate(objects_config(tuple(range(1, 7)), 12), folder, log=lambda _: None)
    return folder


def run_experiment(data: Path, out: Path, jobs: int, quick: bool) -> tuple[float, dict]:
    """Wall seconds and ``results.json`` of ``texrel experiment paper`` into ``out``."""
    argv = ["experiment", "paper", "--data", str(data), "--out", str(out)]
    argv += ["--jobs", str(jobs)] + (["--quick"] if quick else [])
    t0 = time.perf_counter()
    progress = io.StringIO()
    with contextlib.redirect_stderr(progress), contextlib.redirect_stdout(io.StringIO()):
        code = texrel(argv)
    if code != 0:
        raise SystemExit(f"texrel {' '.join(argv)} exited {code}: {progress.getvalue()[-500:]}")
    seconds = time.perf_counter() - t0
    return seconds, json.loads((out / "results.json").read_text())

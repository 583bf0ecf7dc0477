"""Sensor-model speed of one capture of the default cell; prints JSON figures.

A capture is the 9 cameras of the cell (3 Kinects, 3 stereo pairs) rendered
with the raycast backend, then sensed: projector visibility and interference
for the Kinects, Kinect depth noise, and the colour response of all nine.
Target (issue: sensor models): rendered and sensed in <= 0.5 s. Rendering
alone, in the same process, is the baseline.
"""

import json
import time
from pathlib import Path

import numpy as np

from sim.cell import sense, workspace
from sim.config import load_cell
from sim.objects import load_objects
from sim.placement import Placer, place_table
from sim.render import RenderScene, SceneObject, create_renderer

ROOT = Path(__file__).parents[1]
IDS = (1, 52, 60, 70, 75)


def median_time(fn, repeats=7):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main():
    cell = load_cell(ROOT / "scenes" / "workcell.toml")
    objects = load_objects(ROOT / "scenes" / "objects100.toml")
    specs = [objects.get(i) for i in IDS]
    with Placer() as placer:
        poses, _ = place_table(placer, specs, workspace(cell), np.random.default_rng(0))
    placed = tuple(SceneObject(s, p) for s, p in zip(specs, poses, strict=True))
    scene = RenderScene(cell, cell.lighting["standard"], placed)
    renderer = create_renderer("raycast")
    cams = cell.cameras()

    def render():
        return {c.name: renderer.render(scene, c) for c in cams}

    renders = render()
    sense(scene, renders, renderer, 0)  # compile kernels
    t_render = median_time(render)
    t_sense = median_time(lambda: sense(scene, renders, renderer, 1))
    t_capture = median_time(lambda: sense(scene, render(), renderer, 2))
    print(
        json.dumps(
            {
                "cameras": len(cams),
                "render_s": round(t_render, 4),
                "sense_s": round(t_sense, 4),
                "capture_s": round(t_capture, 4),
                "sense_over_render": round(t_sense / t_render, 2),
                "target_capture_s": 0.5,
            }
        )
    )


if __name__ == "__main__":
    main()

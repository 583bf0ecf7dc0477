"""Cost of the sensor effects in one capture of the default cell; prints JSON figures.

A capture is the 9 cameras of the cell (3 Kinects, 3 stereo pairs) rendered
with the raycast backend (each unit's true geometry), then sensed: projector
visibility and interference for the Kinects, Kinect depth, and the colour
response of all nine. It is timed with every effect of the cell on
(calibration error, structured light, IR dropout, exposure limit, Bayer,
lens) and with every effect off, in the same process, on the same scene,
and with every effect on for the three Kinects alone (``--sensors
kinect1,kinect2,kinect3``: the other units' projectors still shine). A
capture is :func:`sim.cell.photograph`: the cameras rendered and sensed at
once on the process's task threads (``task_threads``, one library thread
each); ``render_s`` and ``sense_s`` are the two stages apart.
Targets: a Kinect-only capture within 0.5 s, a full one within 1.0 s
(every effect on), all on at most 1.3x all off.
"""

import dataclasses
import json
from functools import partial

from common import default_scene, median_time

from sim.calibration import units
from sim.cell import photograph, sense
from sim.render import create_renderer
from sim.sensor_names import kept_cameras
from sim.sensor_specs import EFFECTS
from texrel.workers import run_chains, task_threads


def _capture_time(scene, renderer, sensors=None) -> dict:
    built = units(scene.cell)
    keep = kept_cameras(scene.cell, sensors)

    def render():
        jobs = [[partial(renderer.render, scene, built[n].true)] for n in keep]
        return dict(zip(keep, run_chains(jobs), strict=True))

    renders = render()
    renderer.prepare(scene)
    sense(scene, renders, renderer, 0, built, sensors)  # compile kernels, fill lens caches
    return {
        "render_s": median_time(render),
        "sense_s": median_time(lambda: sense(scene, renders, renderer, 1, built, sensors)),
        "capture_s": median_time(lambda: photograph(scene, renderer, 2, built, sensors)),
    }


def main():
    on = default_scene()
    off = dataclasses.replace(on, cell=on.cell.without(EFFECTS))
    renderer = create_renderer("raycast")
    t_off = _capture_time(off, renderer)
    t_on = _capture_time(on, renderer)
    kinects = [h.kinect.name for h in on.cell.heads]
    t_kinects = _capture_time(on, renderer, kinects)
    print(
        json.dumps(
            {
                "cameras": len(on.cell.cameras()),
                "task_threads": task_threads(),
                "effects": list(EFFECTS),
                "all_off": {k: round(v, 4) for k, v in t_off.items()},
                "all_on": {k: round(v, 4) for k, v in t_on.items()},
                "kinects_only_all_on": {k: round(v, 4) for k, v in t_kinects.items()},
                "kinects_only_over_full": round(t_kinects["capture_s"] / t_on["capture_s"], 3),
                "capture_on_over_off": round(t_on["capture_s"] / t_off["capture_s"], 3),
                "sense_on_over_off": round(t_on["sense_s"] / t_off["sense_s"], 3),
                "target_on_over_off": 1.3,
                "target_kinects_only_capture_s": 0.5,
                "target_full_capture_s": 1.0,
            }
        )
    )


if __name__ == "__main__":
    main()

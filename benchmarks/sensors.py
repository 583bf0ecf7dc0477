"""Cost of the sensor effects in one capture of the default cell; prints JSON figures.

A capture is the 9 cameras of the cell (3 Kinects, 3 stereo pairs) rendered
with the raycast backend (each unit's true geometry), then sensed: projector
visibility and interference for the Kinects, Kinect depth, and the colour
response of all nine. It is timed with every effect of the cell on
(calibration error, structured light, IR dropout, exposure limit, Bayer,
lens) and with every effect off, in the same process, on the same scene.
Targets: all on at most 1.3x all off; a capture within 0.5 s.
"""

import dataclasses
import json

from common import default_scene, median_time

from sim.calibration import units
from sim.cell import sense
from sim.render import create_renderer
from sim.sensor_specs import EFFECTS


def _capture_time(scene, renderer) -> dict:
    built = units(scene.cell)

    def render():
        return {n: renderer.render(scene, u.true) for n, u in built.items()}

    renders = render()
    renderer.prepare(scene)
    sense(scene, renders, renderer, 0)  # compile kernels, fill lens caches
    return {
        "render_s": median_time(render),
        "sense_s": median_time(lambda: sense(scene, renders, renderer, 1)),
        "capture_s": median_time(lambda: sense(scene, render(), renderer, 2)),
    }


def main():
    on = default_scene()
    off = dataclasses.replace(on, cell=on.cell.without(EFFECTS))
    renderer = create_renderer("raycast")
    t_off = _capture_time(off, renderer)
    t_on = _capture_time(on, renderer)
    print(
        json.dumps(
            {
                "cameras": len(on.cell.cameras()),
                "effects": list(EFFECTS),
                "all_off": {k: round(v, 4) for k, v in t_off.items()},
                "all_on": {k: round(v, 4) for k, v in t_on.items()},
                "capture_on_over_off": round(t_on["capture_s"] / t_off["capture_s"], 3),
                "sense_on_over_off": round(t_on["sense_s"] / t_off["sense_s"], 3),
                "target_on_over_off": 1.3,
                "target_capture_s": 0.5,
            }
        )
    )


if __name__ == "__main__":
    main()

"""Sensor-model speed of one capture of the default cell; prints JSON figures.

A capture is the 9 cameras of the cell (3 Kinects, 3 stereo pairs) rendered
with the raycast backend, then sensed: projector visibility and interference
for the Kinects, Kinect depth noise, and the colour response of all nine.
Target (issue: sensor models): rendered and sensed in <= 0.5 s. Rendering
alone, in the same process, is the baseline.
"""

import json

from common import default_scene, median_time

from sim.cell import sense
from sim.render import create_renderer


def main():
    scene = default_scene()
    cell = scene.cell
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

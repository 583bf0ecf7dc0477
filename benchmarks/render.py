"""Render speed of one 640x480 view of a 5-object scene, per backend; prints JSON.

Targets: raycast at least 4x faster than pybullet's
TinyRenderer per view with shading and shadows; the three RGBD views of a
capture in <= 150 ms with raycast. pybullet, rendered in the same process
on the same scene, is the baseline of the ratio. Spectral colour: a
raycast view in the spectral model takes at most 1.2x one in the RGB model,
the same scene rendered in the same run.
"""

import json

import numpy as np
from common import IDS, default_scene, median_time

from sim.lighting import light_samples
from sim.render import RenderScene, create_renderer
from sim.render.mitsuba import choose_variant


def main():
    scene = default_scene()
    cell, placed = scene.cell, scene.objects
    cam = cell.rgbd_cameras()[0]
    rgbd = cell.rgbd_cameras()
    figures = {"scene_objects": len(IDS), "lighting": "standard", "width": 640, "height": 480}
    per_view = {}
    for name, options, repeats in (
        ("raycast", {}, 20),
        ("pybullet", {}, 10),
        ("mitsuba", {"spp": 16}, 3),
    ):
        renderer = create_renderer(name, **options)
        renderer.render(scene, cam)  # build the scene, compile kernels
        per_view[name] = median_time(lambda r=renderer: r.render(scene, cam), repeats)
        figures[f"{name}_s_per_view"] = round(per_view[name], 4)
    rgb_cell = cell.with_colour(model="rgb")
    rgb_scene = RenderScene(rgb_cell, rgb_cell.lighting["standard"], placed)
    raycast = create_renderer("raycast")
    raycast.render(rgb_scene, cam)
    figures["colour_model"] = cell.colour.model
    figures["raycast_rgb_model_s_per_view"] = round(
        median_time(lambda: raycast.render(rgb_scene, cam), 20), 4
    )
    figures["spectral_over_rgb"] = round(
        per_view["raycast"] / figures["raycast_rgb_model_s_per_view"], 3
    )
    figures["target_spectral_over_rgb"] = 1.2
    raycast.render(scene, cam)
    figures["raycast_3_rgbd_views_s"] = round(
        median_time(lambda: [raycast.render(scene, c) for c in rgbd], 10), 4
    )

    def fresh_capture():  # a new scene each time: scene build included
        new = RenderScene(cell, cell.lighting["standard"], placed)
        return [raycast.render(new, c) for c in rgbd]

    figures["raycast_3_rgbd_views_new_scene_s"] = round(median_time(fresh_capture, 10), 4)
    out = raycast.render(scene, cam)
    hits = int(np.isfinite(out.depth).sum())
    lights = len(light_samples(scene.lighting).positions)
    # every pixel casts a primary ray; every hit answers one visibility query per
    # light sample (most by the culling-box test, the rest by a shadow ray)
    figures["raycast_primary_rays_per_view"] = cam.width * cam.height
    figures["raycast_shadow_queries_per_view"] = hits * lights
    figures["raycast_rays_per_s"] = round(
        (cam.width * cam.height + hits * lights) / per_view["raycast"]
    )
    figures["raycast_speedup_over_pybullet"] = round(per_view["pybullet"] / per_view["raycast"], 2)
    figures["mitsuba_variant"] = choose_variant(cell.colour.model)
    figures["target_speedup"] = 4.0
    figures["target_3_views_s"] = 0.15
    print(json.dumps(figures))


if __name__ == "__main__":
    main()

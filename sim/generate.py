"""Rendered scenes written to disk: BOP multi-sensor files and a contact sheet.

One scene, one image per sensor: ``<root>/<split>/<scene:06d>/`` holds, for
every camera of the cell, ``rgb_<sensor>/`` (linear radiance through a fixed
exposure and the sRGB curve), ``depth_<sensor>/`` (clean planar depth),
``mask_visib_<sensor>/`` (one mask per object) and the three scene JSON
files; ``<root>/models/`` holds the objects' BOP models. Files are staged in
a temporary folder and moved into place at the end, so an interrupted run
leaves the output folder as it was.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import numpy as np

from sim.defaults import EXPOSURE, PREVIEW_WIDTH
from sim.objects import ObjectSet, export_models
from sim.render import RenderOutput, RenderScene
from sim.render.scene import silhouettes
from texrel.bop import camera_entry, gt_entries, gt_info_entries, write_depth, write_json, write_png
from texrel.camera import Camera
from texrel.colour import linear_to_srgb

__all__ = ["contact_sheet", "to_srgb8", "write_scene"]


def to_srgb8(rgb: np.ndarray, exposure: float = EXPOSURE) -> np.ndarray:
    """(H, W, 3) linear radiance -> uint8 sRGB through a fixed exposure."""
    return np.rint(linear_to_srgb(rgb * exposure) * 255).astype(np.uint8)


def _palette(n: int) -> np.ndarray:
    rng = np.random.default_rng(12345)  # fixed colours per instance index
    colours = rng.integers(64, 256, (n + 1, 3), dtype=np.uint8)
    colours[0] = 0
    return colours


def contact_sheet(cameras, outputs: dict[str, RenderOutput]) -> np.ndarray:
    """(rows, cols, 3) uint8: per camera a row of colour, depth (colour-mapped) and instances."""
    import cv2
    from matplotlib import colormaps

    tiles = []
    n = max((int(o.instances.max()) for o in outputs.values()), default=0)
    palette, cmap = _palette(n), colormaps["viridis"]
    for cam in cameras:
        out = outputs[cam.name]
        valid = np.isfinite(out.depth)
        lo, hi = (np.nanmin(out.depth), np.nanmax(out.depth)) if valid.any() else (0.0, 1.0)
        depth = cmap((np.nan_to_num(out.depth, nan=hi) - lo) / max(hi - lo, 1e-9))[..., :3] * 255
        depth[~valid] = 0
        row = [to_srgb8(out.rgb), depth.astype(np.uint8), palette[out.instances]]
        h = round(cam.height * PREVIEW_WIDTH / cam.width)
        row = [cv2.resize(t, (PREVIEW_WIDTH, h), interpolation=cv2.INTER_AREA) for t in row]
        for t, label in zip(row, (cam.name, "depth", "instances"), strict=True):
            cv2.putText(
                t, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA
            )
        tiles.append(np.hstack(row))
    return np.vstack(tiles)


def _write_sensor(folder: Path, cam: Camera, out: RenderOutput, full, objects, lighting) -> None:
    s = cam.name
    write_png(folder / f"rgb_{s}" / "000000.png", to_srgb8(out.rgb))
    write_depth(folder / f"depth_{s}" / "000000.png", out.depth)
    for k in range(len(objects)):
        mask = (out.instances == k + 1).astype(np.uint8) * 255
        write_png(folder / f"mask_visib_{s}" / f"000000_{k:06d}.png", mask)
    write_json(
        folder / f"scene_camera_{s}.json", {"0": {**camera_entry(cam), "lighting": lighting}}
    )
    write_json(folder / f"scene_gt_{s}.json", {"0": gt_entries(cam, objects)})
    write_json(
        folder / f"scene_gt_info_{s}.json", {"0": gt_info_entries(full, out.instances, out.depth)}
    )


def write_scene(
    root, objects: ObjectSet, scene: RenderScene, cameras, outputs: dict[str, RenderOutput]
) -> Path:
    """Write one rendered scene in BOP's multi-sensor layout under ``root``.

    Parameters
    ----------
    root : str or Path
        Dataset folder; created if missing.
    objects : ObjectSet
        The set the scene's objects come from (their models are written).
    scene : RenderScene
    cameras : sequence of Camera
    outputs : dict camera name -> RenderOutput

    Returns
    -------
    Path of the scene folder.
    """
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    placed = [(o.spec.id, o.world_from_object) for o in scene.objects]
    used = ObjectSet(
        objects.name, objects.file, tuple({o.spec.id: o.spec for o in scene.objects}.values())
    )
    with tempfile.TemporaryDirectory(dir=root, prefix=".staging-") as tmp:
        stage = Path(tmp)
        folder = stage / "test" / "000000"
        for cam in cameras:
            full = silhouettes(scene, cam)
            _write_sensor(folder, cam, outputs[cam.name], full, placed, scene.lighting.name)
        export_models(used, stage / "models")
        write_png(stage / "preview.png", contact_sheet(cameras, outputs))
        for item in stage.iterdir():
            target = root / item.name
            if target.is_dir():
                shutil.rmtree(target)
            item.replace(target)
    return root / "test" / "000000"

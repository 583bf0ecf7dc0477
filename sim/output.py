"""Sensed scenes written to disk: BOP multi-sensor files and a contact sheet.

One scene, one image per sensor: ``<root>/test/000000/`` holds, for every
camera of the cell, ``rgb_<sensor>/`` (the camera's colour image),
``depth_<sensor>/`` (a Kinect's noisy depth), ``depth_gt_<sensor>/`` (the
clean planar depth), ``mask_visib_<sensor>/`` (one mask per object) and the
three scene JSON files. Images, depth and masks are as the lens delivers
them; ``scene_camera`` holds each camera's calibrated geometry (and its
``dist_coeffs``; for a randomised sample, the ``conditions`` it was taken
under, :meth:`sim.randomise.Conditions.record`), ``scene_gt`` the exact
poses in the true camera frames.
``<root>/models/`` holds the objects' BOP models and ``<root>/preview.png``
a contact sheet. Files are staged in a temporary
folder inside ``<root>`` and moved into place only when all are written, so
a run that fails while writing leaves the output folder untouched (the final
moves themselves are one rename per top-level entry).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from sim.cell import Shot
from sim.defaults import PREVIEW_WIDTH
from sim.objects import ObjectSet, export_models
from sim.render import RenderOutput
from sim.render.scene import silhouettes
from sim.sensors.lens import distort, lens_maps
from texrel.bop import (
    camera_entry,
    gt_entries,
    gt_info_entries,
    image_path,
    mask_path,
    read_json,
    scene_json_path,
    write_bytes,
    write_checker,
    write_depth,
    write_json,
    write_png,
)
from texrel.capture import Capture
from texrel.errors import TexrelError
from texrel.stereo import sgbm_depth

__all__ = [
    "SAMPLES",
    "assemble_scene",
    "check_writable",
    "contact_sheet",
    "pack_sample",
    "preview_rows",
    "unpack_sample",
    "write_sample",
    "write_scene",
]

SAMPLES = ".samples"  # per-sample JSON entries inside a scene folder; each marks one done


def _palette(n: int) -> np.ndarray:
    rng = np.random.default_rng(12345)  # fixed colours per instance index
    colours = rng.integers(64, 256, (n + 1, 3), dtype=np.uint8)
    colours[0] = 0
    return colours


def _depth_tile(depth: np.ndarray) -> np.ndarray:
    from matplotlib import colormaps

    valid = np.isfinite(depth)
    lo, hi = (np.nanmin(depth), np.nanmax(depth)) if valid.any() else (0.0, 1.0)
    tile = colormaps["viridis"]((np.nan_to_num(depth, nan=hi) - lo) / max(hi - lo, 1e-9))
    tile = (tile[..., :3] * 255).astype(np.uint8)
    tile[~valid] = 0
    return tile


def contact_sheet(rows) -> np.ndarray:
    """A grid of labelled thumbnails.

    Parameters
    ----------
    rows : sequence of sequences of (label, image)
        Images are (H, W, 3) uint8 colour, (H, W) float depth (colour-mapped,
        NaN black) or (H, W) int instance maps (one colour per instance).

    Returns
    -------
    (rows, cols, 3) uint8
    """
    import cv2

    n = max((int(im.max()) for row in rows for _, im in row if im.dtype == np.int32), default=0)
    palette = _palette(n)
    out = []
    for row in rows:
        tiles = []
        for label, im in row:
            if im.dtype == np.int32:
                im = palette[im]
            elif im.ndim == 2:
                im = _depth_tile(im)
            h = round(im.shape[0] * PREVIEW_WIDTH / im.shape[1])
            tile = cv2.resize(
                np.ascontiguousarray(im), (PREVIEW_WIDTH, h), interpolation=cv2.INTER_AREA
            )
            cv2.putText(
                tile, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA
            )
            tiles.append(tile)
        out.append(np.hstack(tiles))
    return np.vstack(out)


def write_sample(folder: Path, im_id: int, shot: Shot) -> None:
    """Write one sample (image ``im_id`` of every sensor) into a BOP scene folder.

    Images go in first, each renamed into place when complete; the sample's
    JSON entries go last, to ``.samples/<im_id:06d>.json``, which marks it
    complete (see :func:`assemble_scene`).
    """
    scene, renders, capture = shot.scene, shot.renders, shot.capture
    placed = [(o.spec.id, o.world_from_object) for o in scene.objects]
    entries = {}
    for view in capture.views:
        s, render, unit = view.name, renders[view.name], shot.units[view.name]
        true = unit.true  # the ground truth is exact: the geometry that took the image
        maps = lens_maps(true.K, unit.lens, true.width, true.height)
        instances = shot.truth.masks[s]
        write_png(image_path(folder, "rgb", s, im_id), view.rgb)
        if view.depth is not None:
            write_depth(image_path(folder, "depth", s, im_id), view.depth)
        exact = unit.deliver_depth(distort(render.depth, maps, True))
        write_depth(image_path(folder, "depth_gt", s, im_id), exact)
        depth = view.depth if view.depth is not None else exact
        full = silhouettes(scene, true)
        if len(full):
            full = np.stack([unit.deliver(distort(m, maps, True), True) for m in full])
        for k in range(len(placed)):
            write_png(mask_path(folder, s, im_id, k), (instances == k + 1).astype(np.uint8) * 255)
            write_png(mask_path(folder, s, im_id, k, amodal=True), full[k].astype(np.uint8) * 255)
        extra = dict(view.metadata)
        if shot.conditions is not None:
            extra["conditions"] = shot.conditions.record(scene.cell, scene.lighting)
        entries[s] = {
            "camera": camera_entry(view.camera, kind=view.kind, lighting=capture.lighting, **extra),
            "gt": gt_entries(unit.delivered, placed),
            "gt_info": gt_info_entries(full, instances, depth),
        }
    if capture.checker is not None:
        write_checker(folder, capture.checker)
    write_json(folder / SAMPLES / f"{im_id:06d}.json", entries)


def pack_sample(im_id: int, shot: Shot) -> dict[str, bytes]:
    """The files :func:`write_sample` writes, by path relative to the scene
    folder, made in a temporary folder: what a worker that cannot reach the
    dataset's disk sends back (:func:`unpack_sample` writes them)."""
    with tempfile.TemporaryDirectory(prefix="texrel-sample-") as tmp:
        write_sample(Path(tmp), im_id, shot)
        return {
            p.relative_to(tmp).as_posix(): p.read_bytes()
            for p in sorted(Path(tmp).rglob("*"))
            if p.is_file()
        }


def unpack_sample(folder: Path, files: dict[str, bytes]) -> None:
    """Write a packed sample into scene folder ``folder``: each file atomically,
    the sample's entry under ``.samples/`` (which marks it complete) last."""
    for name in sorted(files, key=lambda n: n.startswith(f"{SAMPLES}/")):
        write_bytes(Path(folder) / name, files[name])


def assemble_scene(folder: Path) -> None:
    """Build the scene's ``scene_camera_<s>``, ``scene_gt_<s>`` and
    ``scene_gt_info_<s>`` JSON files from its complete samples, in image order."""
    files = sorted((folder / SAMPLES).glob("*.json"))
    samples = {int(f.stem): read_json(f) for f in files}
    sensors = sorted({s for entry in samples.values() for s in entry})
    for s in sensors:
        for key, name in (
            ("camera", "scene_camera"),
            ("gt", "scene_gt"),
            ("gt_info", "scene_gt_info"),
        ):
            table = {str(i): samples[i][s][key] for i in sorted(samples) if s in samples[i]}
            write_json(scene_json_path(folder, name, s), table)


def preview_rows(capture: Capture, renders: dict[str, RenderOutput]) -> list:
    """Contact-sheet rows: per camera, what the sensor delivers, its depth and the
    instances (stereo depth reconstructed by SGBM on the left camera)."""
    pairs = {left.name: right for left, right in capture.stereo_pairs().values()}
    rows = []
    for view in capture.views:
        if view.depth is not None:
            depth, label = view.depth, "kinect depth"
        elif view.name in pairs:
            depth, label = sgbm_depth(view, pairs[view.name]), "SGBM depth"
        else:
            depth, label = renders[view.name].depth, "true depth"
        rows.append(
            [(view.name, view.rgb), (label, depth), ("instances", renders[view.name].instances)]
        )
    return rows


def check_writable(root) -> None:
    """Raise TexrelError unless ``root`` is, or can be made as, a writable folder
    (nothing is created: a bad output is refused before any work is done)."""
    root = Path(root)
    existing = next(p for p in (root, *root.parents) if p.exists())
    if not existing.is_dir() or not os.access(existing, os.W_OK | os.X_OK):
        raise TexrelError(f"{root}: cannot be written ({existing} is not a writable folder)")


def write_scene(root, objects: ObjectSet, shot: Shot) -> Path:
    """Write one sensed scene in BOP's multi-sensor layout under ``root``.

    Parameters
    ----------
    root : str or Path
        Dataset folder; created if missing.
    objects : ObjectSet
        The set the scene's objects come from (their models are written).
    shot : Shot
        The placed scene, its clean renderings and what the sensors delivered.

    Returns
    -------
    Path of the scene folder.
    """
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    unique = {o.spec.id: o.spec for o in shot.scene.objects}
    used = ObjectSet(objects.name, objects.file, tuple(unique.values()))
    with tempfile.TemporaryDirectory(dir=root, prefix=".staging-") as tmp:
        stage = Path(tmp)
        folder = stage / "test" / "000000"
        write_sample(folder, 0, shot)
        assemble_scene(folder)
        export_models(used, stage)
        write_png(stage / "preview.png", contact_sheet(preview_rows(shot.capture, shot.renders)))
        for item in stage.iterdir():
            target = root / item.name
            if target.is_dir():
                shutil.rmtree(target)
            item.replace(target)
    return root / "test" / "000000"

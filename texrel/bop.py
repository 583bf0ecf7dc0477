"""BOP files (the BOP toolkit's formats): the paths, JSON, images, models and scene entries.

This module reads and writes every BOP file but two: the pose results CSV
(:mod:`texrel.bop_results`) and the extension's ``dataset_info.json``
(:mod:`texrel.dataset_info`).

Layout of a dataset (BOP's multi-sensor layout; a classic single-sensor
dataset has the same names without ``_<sensor>``)::

    models/obj_<id:06d>.ply, models/models_info.json
    <split>/<scene>/rgb_<sensor>/<im>.png          colour, 8-bit
    <split>/<scene>/depth_<sensor>/<im>.png        uint16, x depth_scale = mm, 0 invalid
    <split>/<scene>/mask_<sensor>/<im>_<k>.png         amodal: the whole silhouette, occluded or not
    <split>/<scene>/mask_visib_<sensor>/<im>_<k>.png   the visible part
    <split>/<scene>/scene_camera_<sensor>.json     cam_K, depth_scale, cam_R_w2c, cam_t_w2c
    <split>/<scene>/scene_gt_<sensor>.json         obj_id, cam_R_m2c, cam_t_m2c
    <split>/<scene>/scene_gt_info_<sensor>.json    bbox_obj, bbox_visib, px_count_*, visib_fract

(ids zero-padded to six digits).

Models are PLY meshes in millimetres, ASCII or binary, with or without
normals (computed from the faces when absent), vertex colours or texture
coordinates (colours sampled from the texture image), read and written
through trimesh. Pose results are BOP's CSV
``scene_id,im_id,obj_id,score,R,t,time`` (R row-major, t in mm;
:mod:`texrel.bop_results`).

**The extension texrel reads** (all optional; plain BOP falls back):

- a camera entry's ``kind``: ``rgbd`` (the default), ``stereo-left`` or
  ``stereo-right``; stereo cameras pair up by name, ``<pair>_left`` with
  ``<pair>_right``, and need no depth images;
- a camera entry's ``lighting``, the name of the light the image was taken
  under (default ``unknown``), and ``exposure`` (the signal per unit
  radiance auto exposure chose; the simulator adds ``exposure_time`` and
  ``gain``);
- a camera entry's ``dist_coeffs``: the lens's Brown–Conrady coefficients in
  OpenCV's order (k1, k2, p1, p2, k3); images, depth and masks are then as
  the lens delivered them, and the reader undistorts them (default: an ideal
  pinhole);
- a camera entry's ``conditions``: what the image was taken under, as a
  JSON object (a randomised simulated set records its drawn light,
  spectrum, table and head jitter there); its numbers and texts, nested
  keys joined by dots, group the robustness report
  (:meth:`texrel.dataset.BopDataset.read_conditions`);
- ``scene_checker.json`` in a scene folder: the ColorChecker's
  ``world_from_checker`` (16 floats, row-major, metres) and ``scale``; without
  it colours cannot be calibrated;
- pose results are given in the frame of the scene's first RGBD sensor in
  name order (the only sensor of a classic dataset).
- ``dataset_info.json`` at the dataset's root, what made the dataset
  (:mod:`texrel.dataset_info`);
- a ``models_info.json`` entry's ``ir_reflectance``: the object's
  reflectance at the depth sensor's near-infrared wavelength (0-1; a
  structured-light sensor loses depth on surfaces near 0, e.g. carbon-black
  plastic); ``texrel sensor-stats --ir-black R`` leaves the objects declared
  below ``R`` out of its object statistics.

Every file is written to a temporary name and renamed when complete, so an
interrupted write leaves no half-written file.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from texrel.camera import Camera, invert_pose
from texrel.capture import CheckerGeometry
from texrel.errors import TexrelError

__all__ = [
    "CHECKER_FILE",
    "DEPTH_SCALE",
    "MeshModel",
    "camera_entry",
    "camera_from_entry",
    "gt_entries",
    "gt_info_entries",
    "image_path",
    "mask_path",
    "model_info",
    "model_path",
    "models_info_path",
    "pose_from_gt",
    "read_checker",
    "read_depth",
    "read_image",
    "read_json",
    "read_model_ply",
    "scene_json_path",
    "scene_sensors",
    "write_bytes",
    "write_checker",
    "write_depth",
    "write_json",
    "write_model_ply",
    "write_png",
]

DEPTH_SCALE = 0.1  # mm per depth PNG unit: 0.1 mm steps up to 6.5 m
CHECKER_FILE = "scene_checker.json"

# ---------------------------------------------------------------- paths


def _suffix(sensor: str) -> str:
    return f"_{sensor}" if sensor else ""


def scene_json_path(folder, name: str, sensor: str) -> Path:
    """``<folder>/<name>_<sensor>.json`` (``<name>.json`` for sensor ``""``);
    ``name`` is ``scene_camera``, ``scene_gt`` or ``scene_gt_info``."""
    return Path(folder) / f"{name}{_suffix(sensor)}.json"


def scene_sensors(folder) -> list[str]:
    """The sensor names of a scene folder, from its ``scene_camera_<sensor>.json``
    files, in name order; ``[""]`` for a classic single-sensor scene."""
    folder = Path(folder)
    names = sorted(p.name[len("scene_camera_") : -5] for p in folder.glob("scene_camera_*.json"))
    if names:
        return names
    if not scene_json_path(folder, "scene_camera", "").exists():
        raise TexrelError(f"{folder / 'scene_camera.json'}: missing (no camera file in the scene)")
    return [""]


def image_path(folder, channel: str, sensor: str, im_id: int) -> Path:
    """An image of a scene folder; ``channel`` is ``rgb``, ``depth`` or another
    per-sensor image folder (``depth_gt``)."""
    return Path(folder) / f"{channel}{_suffix(sensor)}" / f"{im_id:06d}.png"


def mask_path(folder, sensor: str, im_id: int, k: int, amodal: bool = False) -> Path:
    """The visible mask of ground-truth instance ``k`` (0-based) of an image,
    or with ``amodal`` its whole silhouette (BOP's ``mask``), occluded or not."""
    channel = "mask" if amodal else "mask_visib"
    return Path(folder) / f"{channel}{_suffix(sensor)}" / f"{im_id:06d}_{k:06d}.png"


def model_path(root, obj_id: int) -> Path:
    """``<root>/models/obj_<id:06d>.ply``."""
    return Path(root) / "models" / f"obj_{obj_id:06d}.ply"


def models_info_path(root) -> Path:
    """``<root>/models/models_info.json``."""
    return Path(root) / "models" / "models_info.json"


# ---------------------------------------------------------------- files


def write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (a temporary file renamed into place)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes files private; datasets are shared
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def write_json(path, obj) -> None:
    """Write ``obj`` as indented JSON, atomically."""
    write_bytes(path, (json.dumps(obj, indent=2) + "\n").encode())


def read_json(path) -> dict:
    """A JSON file; a missing or malformed file raises TexrelError naming it."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise TexrelError(f"{path}: missing") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise TexrelError(f"{path}: not valid JSON ({exc})") from None


def write_png(path, image: np.ndarray) -> None:
    """Write an RGB uint8 (H, W, 3), grey uint8 or uint16 (H, W) image as PNG, atomically."""
    import cv2

    image = np.asarray(image)
    if image.ndim == 3:
        image = image[..., ::-1]  # OpenCV writes BGR
    ok, data = cv2.imencode(".png", image)
    if not ok:
        raise TexrelError(f"{path}: cannot encode a {image.dtype} {image.shape} image as PNG")
    write_bytes(path, data.tobytes())


def read_image(path, colour: bool = True) -> np.ndarray:
    """An 8-bit image: (H, W, 3) uint8 RGB, or (H, W) uint8 grey with ``colour`` False."""
    import cv2

    path = Path(path)
    if not path.is_file():
        raise TexrelError(f"{path}: missing")
    image = cv2.imread(str(path), cv2.IMREAD_COLOR if colour else cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise TexrelError(f"{path}: not a readable image")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB) if colour else image


def write_depth(path, depth: np.ndarray, depth_scale: float = DEPTH_SCALE) -> None:
    """Write planar depth (H, W) float metres, NaN invalid, as BOP's uint16 PNG."""
    mm = np.asarray(depth, dtype=np.float64) * 1000.0 / depth_scale
    if np.nanmin(mm, initial=0.0) < 0:
        raise TexrelError(f"{path}: negative depth {np.nanmin(depth):.4f} m")
    if np.nanmax(mm, initial=0.0) >= 65535:
        raise TexrelError(f"{path}: depth beyond {65535 * depth_scale / 1000:.2f} m does not fit")
    write_png(path, np.where(np.isfinite(mm), np.rint(mm), 0).astype(np.uint16))


def read_depth(path, depth_scale: float = DEPTH_SCALE) -> np.ndarray:
    """Read a BOP depth PNG into (H, W) float32 metres, NaN where 0."""
    import cv2

    if not Path(path).is_file():
        raise TexrelError(f"{path}: missing")
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if raw is None or raw.dtype != np.uint16 or raw.ndim != 2:
        raise TexrelError(f"{path}: not a 16-bit depth PNG")
    depth = raw.astype(np.float32) * np.float32(depth_scale / 1000.0)
    depth[raw == 0] = np.nan
    return depth


# ---------------------------------------------------------------- models


@dataclass(frozen=True, eq=False)
class MeshModel:
    """An object model: ``pts`` (n, 3) float64 mm, unit ``normals`` (n, 3),
    ``colors`` (n, 3) uint8 sRGB or None (the file has none), ``faces`` (m, 3) int64."""

    pts: np.ndarray
    normals: np.ndarray
    colors: np.ndarray | None
    faces: np.ndarray

    def trimesh(self):
        """The model as a ``trimesh.Trimesh`` (vertex colours when it has them)."""
        import trimesh

        return trimesh.Trimesh(
            self.pts,
            self.faces,
            vertex_normals=self.normals,
            vertex_colors=self.colors,
            process=False,
        )


def write_model_ply(path, vertices, faces, normals, colours=None) -> None:
    """Write a BOP model as binary little-endian PLY.

    Parameters
    ----------
    path : str or Path
    vertices : (n, 3) float, mm.
    faces : (m, 3) int, vertex indices.
    normals : (n, 3) float, unit vertex normals.
    colours : (n, 3) uint8 or None
        sRGB vertex colours; None writes geometry only.
    """
    import trimesh

    vertices, normals, faces = np.asarray(vertices), np.asarray(normals), np.asarray(faces)
    n, m = len(vertices), len(faces)
    shapes = [vertices.shape, normals.shape] + ([] if colours is None else [np.shape(colours)])
    if any(s != (n, 3) for s in shapes):
        raise TexrelError(f"{path}: vertices, normals and colours must all be ({n}, 3)")
    if faces.shape != (m, 3) or (m and (faces.min() < 0 or faces.max() >= n)):
        raise TexrelError(f"{path}: faces must be (m, 3) indices below {n}")
    mesh = trimesh.Trimesh(
        vertices, faces, vertex_normals=normals, vertex_colors=colours, process=False
    )
    data = trimesh.exchange.ply.export_ply(mesh, encoding="binary", vertex_normal=True)
    write_bytes(path, data)


def read_model_ply(path) -> MeshModel:
    """Read a BOP model (any PLY mesh: ASCII or binary; normals, vertex
    colours and texture coordinates optional).

    Vertex normals missing from the file are computed from the faces; a
    textured model's colours are its texture sampled at the vertices (the
    ``TextureFile`` comment names the image, beside the model).
    """
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise TexrelError(f"{path}: missing model")
    try:
        mesh = trimesh.load(path, file_type="ply", process=False, force="mesh")
    except (ValueError, IndexError, KeyError, TypeError) as exc:
        raise TexrelError(f"{path}: not a readable PLY mesh ({exc})") from None
    if not isinstance(mesh, trimesh.Trimesh) or not len(mesh.faces):
        raise TexrelError(f"{path}: not a PLY mesh with faces")
    colors = None
    visual = mesh.visual
    if visual.kind == "vertex":
        colors = np.asarray(visual.vertex_colors)[:, :3].copy()
    elif visual.kind == "texture" and getattr(visual.material, "image", None) is not None:
        colors = np.asarray(visual.to_color().vertex_colors)[:, :3].copy()
    return MeshModel(
        np.asarray(mesh.vertices, np.float64),
        np.asarray(mesh.vertex_normals, np.float64),
        colors,
        np.asarray(mesh.faces, np.int64),
    )


def model_info(
    vertices, diameter: float, symmetries: dict | None = None, ir_reflectance: float | None = None
) -> dict:
    """One entry of BOP's models_info.json.

    Parameters
    ----------
    vertices : (n, 3) float, mm.
    diameter : float
        Largest vertex-to-vertex distance (mm).
    symmetries : dict, optional
        ``symmetries_discrete`` (list of 16-float row-major 4×4, t in mm)
        and/or ``symmetries_continuous`` (list of ``{axis, offset}``).
    ir_reflectance : float, optional
        The near-infrared reflectance (texrel's extension).
    """
    v = np.asarray(vertices, dtype=np.float64)
    lo, size = v.min(axis=0), np.ptp(v, axis=0)
    info = {"diameter": float(diameter)}
    for i, k in enumerate("xyz"):
        info[f"min_{k}"], info[f"size_{k}"] = float(lo[i]), float(size[i])
    info.update(symmetries or {})
    if ir_reflectance is not None:
        info["ir_reflectance"] = float(ir_reflectance)
    return info


# ---------------------------------------------------------------- scene entries


def _pose(R, t_mm) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.asarray(R, np.float64).reshape(3, 3)
    T[:3, 3] = np.asarray(t_mm, np.float64) / 1000.0
    return T


def camera_entry(
    camera: Camera,
    depth_scale: float = DEPTH_SCALE,
    kind: str | None = None,
    lighting: str | None = None,
    **extra,
) -> dict:
    """One image's entry of ``scene_camera_<sensor>.json`` (t in mm), with
    texrel's optional ``kind``, ``lighting`` and ``extra`` keys (``exposure``,
    ``dist_coeffs``)."""
    T = camera.camera_from_world
    entry = {
        "cam_K": camera.K.ravel().tolist(),
        "depth_scale": depth_scale,
        "cam_R_w2c": T[:3, :3].ravel().tolist(),
        "cam_t_w2c": (T[:3, 3] * 1000.0).tolist(),
        "width": camera.width,
        "height": camera.height,
    }
    optional = {"kind": kind, "lighting": lighting, **extra}
    return entry | {k: v for k, v in optional.items() if v is not None}


def camera_from_entry(entry: dict, name: str, width: int, height: int) -> tuple[Camera, float]:
    """The camera of a ``scene_camera`` entry and its depth scale (mm per unit).

    Without ``cam_R_w2c`` / ``cam_t_w2c`` the camera frame is the world frame.
    Raises KeyError or ValueError on a malformed entry (the caller names the file).
    """
    K = np.asarray(entry["cam_K"], np.float64).reshape(3, 3)
    R = entry.get("cam_R_w2c", np.eye(3).ravel().tolist())
    t = entry.get("cam_t_w2c", [0.0, 0.0, 0.0])
    camera = Camera(name, K, width, height, invert_pose(_pose(R, t)))
    return camera, float(entry.get("depth_scale", 1.0))


def gt_entries(camera: Camera, objects) -> list[dict]:
    """One image's entry of ``scene_gt_<sensor>.json``.

    Parameters
    ----------
    camera : Camera
    objects : sequence of (obj_id, world_from_object (4, 4) in metres)
    """
    out = []
    for obj_id, world_from_object in objects:
        T = camera.camera_from_world @ world_from_object
        out.append(
            {
                "obj_id": int(obj_id),
                "cam_R_m2c": T[:3, :3].ravel().tolist(),
                "cam_t_m2c": (T[:3, 3] * 1000.0).tolist(),
            }
        )
    return out


def pose_from_gt(gt: dict) -> np.ndarray:
    """(4, 4) camera_from_object of a ``scene_gt`` instance entry, metres."""
    return _pose(gt["cam_R_m2c"], gt["cam_t_m2c"])


def _bbox(mask: np.ndarray) -> list[int]:
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return [-1, -1, -1, -1]
    return [
        int(xs.min()),
        int(ys.min()),
        int(xs.max() - xs.min() + 1),
        int(ys.max() - ys.min() + 1),
    ]


def gt_info_entries(full: np.ndarray, instances: np.ndarray, depth: np.ndarray) -> list[dict]:
    """One image's entry of ``scene_gt_info_<sensor>.json``.

    Parameters
    ----------
    full : (n, H, W) bool, each object's silhouette as if alone in the scene.
    instances : (H, W) int, visible instance map (k = object k, 1-based).
    depth : (H, W) float, the sensor's depth (NaN invalid) for ``px_count_valid``.
    """
    out = []
    for k, alone in enumerate(full, start=1):
        visib = instances == k
        n_all = int(alone.sum())
        out.append(
            {
                "bbox_obj": _bbox(alone),
                "bbox_visib": _bbox(visib),
                "px_count_all": n_all,
                "px_count_valid": int((alone & np.isfinite(depth)).sum()),
                "px_count_visib": int(visib.sum()),
                "visib_fract": float(visib.sum() / n_all) if n_all else 0.0,
            }
        )
    return out


def write_checker(folder, checker: CheckerGeometry) -> None:
    """A scene's ``scene_checker.json`` (texrel's extension)."""
    write_json(
        Path(folder) / CHECKER_FILE,
        {"world_from_checker": checker.world_from_checker.ravel().tolist(), "scale": checker.scale},
    )


def read_checker(folder) -> CheckerGeometry | None:
    """A scene's checker geometry, None when the scene has no ``scene_checker.json``."""
    path = Path(folder) / CHECKER_FILE
    if not path.exists():
        return None
    data = read_json(path)
    try:
        return CheckerGeometry(np.asarray(data["world_from_checker"]).reshape(4, 4), data["scale"])
    except (KeyError, ValueError, TypeError) as exc:
        raise TexrelError(f"{path}: bad checker entry ({exc})") from None

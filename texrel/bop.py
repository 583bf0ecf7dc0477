"""BOP files (the BOP toolkit's formats): models, images and their ground truth.

Models are PLY meshes in millimetres with per-vertex normals and colours,
named ``models/obj_<id:06d>.ply``, and ``models/models_info.json`` gives
each model's diameter, bounding box and symmetries. Images follow BOP's
multi-sensor layout: ``<scene>/{rgb,depth,mask_visib}_<sensor>/`` with
``scene_camera_<sensor>.json``, ``scene_gt_<sensor>.json`` and
``scene_gt_info_<sensor>.json``; depth is uint16 PNG, value × depth_scale =
millimetres, 0 = invalid. Every file is written to a temporary name and
renamed when complete, so an interrupted write leaves no half-written file.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

from texrel.camera import Camera
from texrel.errors import TexrelError

__all__ = [
    "DEPTH_SCALE",
    "camera_entry",
    "gt_entries",
    "gt_info_entries",
    "model_info",
    "read_depth",
    "read_model_ply",
    "write_depth",
    "write_json",
    "write_model_ply",
    "write_png",
]

DEPTH_SCALE = 0.1  # mm per depth PNG unit: 0.1 mm steps up to 6.5 m

_VERTEX = np.dtype(
    [
        ("x", "<f4"),
        ("y", "<f4"),
        ("z", "<f4"),
        ("nx", "<f4"),
        ("ny", "<f4"),
        ("nz", "<f4"),
        ("red", "u1"),
        ("green", "u1"),
        ("blue", "u1"),
    ]
)
_FACE = np.dtype([("n", "u1"), ("v", "<i4", (3,))])


def _atomic_write(path: Path, data: bytes) -> None:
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
    _atomic_write(Path(path), (json.dumps(obj, indent=2) + "\n").encode())


def write_model_ply(path, vertices, faces, normals, colours=None) -> None:
    """Write a BOP model as binary little-endian PLY.

    Parameters
    ----------
    path : str or Path
    vertices : (n, 3) float, mm.
    faces : (m, 3) int, vertex indices.
    normals : (n, 3) float, unit vertex normals.
    colours : (n, 3) uint8 or None
        sRGB vertex colours; None writes geometry only (renderer input, which
        :func:`read_model_ply` does not read back).
    """
    vertices, normals, faces = np.asarray(vertices), np.asarray(normals), np.asarray(faces)
    n, m = len(vertices), len(faces)
    shapes = [vertices.shape, normals.shape] + ([] if colours is None else [np.shape(colours)])
    if any(s != (n, 3) for s in shapes):
        raise TexrelError(f"{path}: vertices, normals and colours must all be ({n}, 3)")
    if faces.shape != (m, 3) or (m and (faces.min() < 0 or faces.max() >= n)):
        raise TexrelError(f"{path}: faces must be (m, 3) indices below {n}")
    dtype = _VERTEX if colours is not None else np.dtype(_VERTEX.descr[:6])
    v = np.empty(n, dtype)
    for i, k in enumerate("xyz"):
        v[k], v[f"n{k}"] = vertices[:, i], normals[:, i]
    if colours is not None:
        v["red"], v["green"], v["blue"] = np.asarray(colours).T
    f = np.empty(m, _FACE)
    f["n"], f["v"] = 3, faces
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment texrel BOP model (mm)\n"
        f"element vertex {n}\n"
        + "".join(f"property float {k}\n" for k in ("x", "y", "z", "nx", "ny", "nz"))
        + (
            ""
            if colours is None
            else "property uchar red\nproperty uchar green\nproperty uchar blue\n"
        )
        + f"element face {m}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    _atomic_write(Path(path), header.encode() + v.tobytes() + f.tobytes())


def read_model_ply(path) -> dict[str, np.ndarray]:
    """Read a PLY written by :func:`write_model_ply`.

    Returns
    -------
    dict with ``pts`` (n, 3) float64 mm, ``normals`` (n, 3) float64,
    ``colors`` (n, 3) uint8 and ``faces`` (m, 3) int64.
    """
    data = Path(path).read_bytes()
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply\n") or end < 0:
        raise TexrelError(f"{path}: not a PLY file")
    header = data[:end].decode("ascii", "replace").splitlines()
    if "format binary_little_endian 1.0" not in header:
        raise TexrelError(f"{path}: only binary little-endian PLY is supported")
    counts = {ln.split()[1]: int(ln.split()[2]) for ln in header if ln.startswith("element")}
    body = data[end + len(b"end_header\n") :]
    n, m = counts.get("vertex", 0), counts.get("face", 0)
    if len(body) != n * _VERTEX.itemsize + m * _FACE.itemsize:
        raise TexrelError(f"{path}: truncated or not written by texrel ({len(body)} body bytes)")
    v = np.frombuffer(body, _VERTEX, n)
    f = np.frombuffer(body, _FACE, m, offset=n * _VERTEX.itemsize)
    return {
        "pts": np.column_stack([v["x"], v["y"], v["z"]]).astype(np.float64),
        "normals": np.column_stack([v["nx"], v["ny"], v["nz"]]).astype(np.float64),
        "colors": np.column_stack([v["red"], v["green"], v["blue"]]),
        "faces": f["v"].astype(np.int64),
    }


def model_info(vertices, diameter: float, symmetries: dict | None = None) -> dict:
    """One entry of BOP's models_info.json.

    Parameters
    ----------
    vertices : (n, 3) float, mm.
    diameter : float
        Largest vertex-to-vertex distance (mm).
    symmetries : dict, optional
        ``symmetries_discrete`` (list of 16-float row-major 4×4, t in mm)
        and/or ``symmetries_continuous`` (list of ``{axis, offset}``).
    """
    v = np.asarray(vertices, dtype=np.float64)
    lo, size = v.min(axis=0), np.ptp(v, axis=0)
    info = {"diameter": float(diameter)}
    for i, k in enumerate("xyz"):
        info[f"min_{k}"], info[f"size_{k}"] = float(lo[i]), float(size[i])
    info.update(symmetries or {})
    return info


def write_png(path, image: np.ndarray) -> None:
    """Write an RGB uint8 (H, W, 3), grey uint8 or uint16 (H, W) image as PNG, atomically."""
    import cv2

    image = np.asarray(image)
    if image.ndim == 3:
        image = image[..., ::-1]  # OpenCV writes BGR
    ok, data = cv2.imencode(".png", image)
    if not ok:
        raise TexrelError(f"{path}: cannot encode a {image.dtype} {image.shape} image as PNG")
    _atomic_write(Path(path), data.tobytes())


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

    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if raw is None or raw.dtype != np.uint16 or raw.ndim != 2:
        raise TexrelError(f"{path}: not a 16-bit depth PNG")
    depth = raw.astype(np.float32) * np.float32(depth_scale / 1000.0)
    depth[raw == 0] = np.nan
    return depth


def camera_entry(camera: Camera, depth_scale: float = DEPTH_SCALE) -> dict:
    """One image's entry of ``scene_camera_<sensor>.json`` (t in mm)."""
    T = camera.camera_from_world
    return {
        "cam_K": camera.K.ravel().tolist(),
        "depth_scale": depth_scale,
        "cam_R_w2c": T[:3, :3].ravel().tolist(),
        "cam_t_w2c": (T[:3, 3] * 1000.0).tolist(),
        "width": camera.width,
        "height": camera.height,
    }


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


# ---------------------------------------------------------------- reading


def read_json(path) -> dict:
    """A JSON file; a missing or malformed file raises TexrelError naming it."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise TexrelError(f"{path}: missing") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise TexrelError(f"{path}: not valid JSON ({exc})") from None


def _read_image(path: Path, flags) -> np.ndarray:
    import cv2

    if not path.is_file():
        raise TexrelError(f"{path}: missing")
    image = cv2.imread(str(path), flags)
    if image is None:
        raise TexrelError(f"{path}: not a readable image")
    return image

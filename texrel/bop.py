"""BOP files: object models and their info (the BOP toolkit's formats).

Models are PLY meshes in millimetres with per-vertex normals and colours,
named ``models/obj_<id:06d>.ply``, and ``models/models_info.json`` gives
each model's diameter, bounding box and symmetries. Every file is written
to a temporary name and renamed when complete, so an interrupted write
leaves no half-written file behind.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

from texrel.errors import TexrelError

__all__ = ["model_info", "read_model_ply", "write_json", "write_model_ply"]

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
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def write_json(path, obj) -> None:
    """Write ``obj`` as indented JSON, atomically."""
    _atomic_write(Path(path), (json.dumps(obj, indent=2) + "\n").encode())


def write_model_ply(path, vertices, faces, normals, colours) -> None:
    """Write a BOP model as binary little-endian PLY.

    Parameters
    ----------
    path : str or Path
    vertices : (n, 3) float, mm.
    faces : (m, 3) int, vertex indices.
    normals : (n, 3) float, unit vertex normals.
    colours : (n, 3) uint8, sRGB vertex colours.
    """
    vertices, normals = np.asarray(vertices), np.asarray(normals)
    faces, colours = np.asarray(faces), np.asarray(colours)
    n, m = len(vertices), len(faces)
    if vertices.shape != (n, 3) or normals.shape != (n, 3) or colours.shape != (n, 3):
        raise TexrelError(f"{path}: vertices, normals and colours must all be ({n}, 3)")
    if faces.shape != (m, 3) or (m and (faces.min() < 0 or faces.max() >= n)):
        raise TexrelError(f"{path}: faces must be (m, 3) indices below {n}")
    v = np.empty(n, _VERTEX)
    for i, k in enumerate("xyz"):
        v[k], v[f"n{k}"] = vertices[:, i], normals[:, i]
    v["red"], v["green"], v["blue"] = colours.T
    f = np.empty(m, _FACE)
    f["n"], f["v"] = 3, faces
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment texrel BOP model (mm)\n"
        f"element vertex {n}\n"
        + "".join(f"property float {k}\n" for k in ("x", "y", "z", "nx", "ny", "nz"))
        + "property uchar red\nproperty uchar green\nproperty uchar blue\n"
        f"element face {m}\nproperty list uchar int vertex_indices\nend_header\n"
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

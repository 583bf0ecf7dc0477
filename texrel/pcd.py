"""Organised point clouds of a real RGBD camera as one-view captures (paper §III-B).

A Kinect's organised cloud (PCL's PCD: ``x y z`` in metres in the colour
camera's frame, NaN where the sensor gave no depth, colour as ``rgb`` or
``rgba``, optionally a ``label`` per point) is one RGBD view: the pinhole
intrinsics follow from the points themselves (``u = fx·x/z + cx`` holds for
every valid point of an organised cloud), the depth is the points' z, and
the world frame is the table's: the dominant plane's normal up (towards the
camera), the origin where the optical axis meets the table, x along the
camera's x projected onto it. Labels follow the Object Segmentation
Database's convention (Richtsfeld et al. 2012): 0 no label, 1–9 the table,
``10·k + j`` (k ≥ 2) part j of object k; each part becomes an instance of
the ground-truth map.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from texrel.camera import Camera, invert_pose
from texrel.capture import Capture, View
from texrel.defaults import PCD_INTRINSICS_TOLERANCE, PCD_TABLE_SHARE, PLANE_DISTANCE
from texrel.errors import TexrelError
from texrel.table import fit_plane

__all__ = ["Scan", "read_pcd", "scan_from_points"]

TABLE_LABELS = range(1, 10)  # the database's table parts
FIRST_OBJECT_LABEL = 20  # the database's first object part


@dataclass(frozen=True, eq=False)
class Scan:
    """One organised cloud read as a capture.

    Attributes
    ----------
    capture : Capture
        One ``rgbd`` view named after the file's stem, lighting ``"real"``.
    parts : (H, W) int32
        Ground-truth instance map: 0 no object, k the pixels of ``labels[k - 1]``;
        all zero without labels.
    labels : tuple of int
        The file's label of each instance (``label // 10`` is its object).
    table : (H, W) bool
        Pixels labelled as the table; all False without labels.
    source : str
        The file read.
    """

    capture: Capture
    parts: np.ndarray
    labels: tuple[int, ...]
    table: np.ndarray
    source: str

    @property
    def view(self) -> View:
        """The scan's one view."""
        return self.capture.views[0]


def _intrinsics(xyz: np.ndarray, where: str) -> np.ndarray:
    """(3, 3) K of an organised (H, W, 3) cloud, fitted to its valid points."""
    ok = np.isfinite(xyz).all(axis=2) & (xyz[..., 2] > 0)
    if ok.sum() < 100:
        raise TexrelError(f"{where}: fewer than 100 points with depth")
    v, u = np.nonzero(ok)
    x, y, z = (xyz[ok][:, i] for i in range(3))
    K = np.eye(3)
    for axis, (coord, pix) in enumerate(((x, u), (y, v))):
        A = np.stack([coord / z, np.ones_like(z)], axis=1)
        (f, c), *_ = np.linalg.lstsq(A, pix.astype(np.float64), rcond=None)
        err = np.abs(A @ (f, c) - pix)
        if not f > 0 or np.percentile(err, 99) > PCD_INTRINSICS_TOLERANCE:
            raise TexrelError(
                f"{where}: not an organised pinhole cloud (pixel {'uv'[axis]} misses by "
                f"{np.percentile(err, 99):.2f} px at the 99th percentile)"
            )
        K[axis, axis], K[axis, 2] = f, c
    return K


def _table_frame(pts: np.ndarray, where: str) -> np.ndarray:
    """(4, 4) camera_from_world of the table's frame, from (n, 3) camera-frame points."""
    normal, d = fit_plane(pts, np.random.default_rng(0))
    share = np.mean(np.abs(pts @ normal + d) <= PLANE_DISTANCE)
    if share < PCD_TABLE_SHARE:
        raise TexrelError(
            f"{where}: no table plane (the best plane holds {share:.0%} of the points, "
            f"needs {PCD_TABLE_SHARE:.0%})"
        )
    if d < 0:  # the normal points towards the camera at the origin
        normal, d = -normal, -d
    axis = np.array([0.0, 0.0, 1.0])
    if abs(normal @ axis) < 1e-6:
        raise TexrelError(f"{where}: no table plane (the dominant plane is seen edge on)")
    origin = axis * (-d / (normal @ axis))  # where the optical axis meets the table
    ex = np.array([1.0, 0.0, 0.0]) - normal[0] * normal
    ex /= np.linalg.norm(ex)
    T = np.eye(4)
    T[:3, :3] = np.stack([ex, np.cross(normal, ex), normal], axis=1)
    T[:3, 3] = origin
    return T


def scan_from_points(xyz, rgb, label=None, name: str = "kinect", source: str = "") -> Scan:
    """A :class:`Scan` from an organised cloud's arrays.

    Parameters
    ----------
    xyz : (H, W, 3) float
        Camera-frame points (m), NaN where there is no depth.
    rgb : (H, W, 3) uint8
    label : (H, W) int or None
    name : str
        The view's camera name.
    source : str
        Named in errors (the file).
    """
    where = source or name
    xyz = np.asarray(xyz, np.float64)
    if xyz.ndim != 3 or xyz.shape[2] != 3 or min(xyz.shape[:2]) < 2:
        raise TexrelError(f"{where}: not an organised cloud (shape {xyz.shape})")
    h, w = xyz.shape[:2]
    K = _intrinsics(xyz, where)
    ok = np.isfinite(xyz).all(axis=2) & (xyz[..., 2] > 0)
    camera_from_world = _table_frame(xyz[ok], where)
    depth = np.where(ok, xyz[..., 2], np.nan).astype(np.float32)
    camera = Camera(name, K, w, h, invert_pose(camera_from_world))
    view = View(camera, np.ascontiguousarray(rgb, np.uint8), depth, "rgbd")
    parts = np.zeros((h, w), np.int32)
    table = np.zeros((h, w), bool)
    labels: tuple[int, ...] = ()
    if label is not None:
        label = np.asarray(label).astype(np.int64)
        table = np.isin(label, TABLE_LABELS)
        labels = tuple(int(v) for v in np.unique(label[label >= FIRST_OBJECT_LABEL]))
        for k, v in enumerate(labels, 1):
            parts[label == v] = k
    return Scan(Capture((view,), "real"), parts, labels, table, source)


def _colour(values: np.ndarray, kind: str) -> np.ndarray:
    """(n, 3) uint8 from PCL's packed colour: ``rgba`` as uint32, ``rgb`` as the
    float32 that holds the same bits."""
    if kind == "rgb":
        packed = values.astype(np.float32).view(np.uint32)
    else:
        packed = np.nan_to_num(values).astype(np.uint32)
    shifts = np.array([16, 8, 0], np.uint32)
    return ((packed[:, None] >> shifts) & 0xFF).astype(np.uint8)


def read_pcd(path) -> Scan:
    """Read an organised PCD (``x y z``, ``rgb`` or ``rgba``, optional ``label``).

    Raises
    ------
    TexrelError
        Naming the file: not readable as PCD, not organised, no x y z or
        colour, no table plane.
    """
    from pypcd4 import PointCloud

    path = Path(path)
    try:
        cloud = PointCloud.from_path(path)
    except OSError:
        raise
    except Exception as exc:  # pypcd4 raises bare or validation errors on a bad header
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise TexrelError(f"{path}: not a readable PCD file ({first})") from None
    meta = cloud.metadata
    fields = tuple(meta.fields)
    missing = [f for f in ("x", "y", "z") if f not in fields]
    if missing:
        raise TexrelError(f"{path}: lacks the fields {missing} (has {list(fields)})")
    colour = next((f for f in ("rgba", "rgb") if f in fields), None)
    if colour is None:
        raise TexrelError(f"{path}: has no rgb or rgba field (has {list(fields)})")
    if meta.height < 2:
        raise TexrelError(f"{path}: not an organised cloud (HEIGHT {meta.height})")
    h, w = meta.height, meta.width
    wanted = ("x", "y", "z", colour) + (("label",) if "label" in fields else ())
    data = cloud.numpy(wanted)
    xyz = data[:, :3].reshape(h, w, 3)
    rgb = _colour(data[:, 3], colour).reshape(h, w, 3)
    label = data[:, 4].reshape(h, w) if len(wanted) == 5 else None
    return scan_from_points(xyz, rgb, label, path.stem, str(path))

"""3D texlets (paper §III-D) and their fusion over views.

Image positions are sampled on a grid (every ``TEXLET_STRIDE`` px) within
the object's pixels; at each, a plane is fitted (principal components) to
the 3D points of the surrounding (2r + 1)² window that belong to the object.
The texlet is the points' centroid, the plane normal turned towards the
camera, and the window's mean colour. Windows with too few points, or not
flat enough (smallest over largest eigenvalue above ``TEXLET_FLATNESS``), give
no texlet. With the defaults an object seen by three Kinects at about 1 m
has several hundred to a few thousand texlets.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from texrel.capture import View
from texrel.defaults import TEXLET_FLATNESS, TEXLET_MIN_POINTS, TEXLET_RADIUS, TEXLET_STRIDE

__all__ = ["Texlets", "extract", "fuse"]


@dataclass(frozen=True, eq=False)
class Texlets:
    """Texlets in the world frame: ``pts`` (n, 3) m, unit ``normals`` (n, 3),
    ``rgb`` (n, 3) sRGB in [0, 1]."""

    pts: np.ndarray
    normals: np.ndarray
    rgb: np.ndarray

    def __len__(self) -> int:
        return len(self.pts)


def extract(
    view: View,
    mask: np.ndarray,
    rgb: np.ndarray | None = None,
    stride: int = TEXLET_STRIDE,
    radius: int = TEXLET_RADIUS,
    points: np.ndarray | None = None,
) -> Texlets:
    """Texlets of one view.

    Parameters
    ----------
    view : View
        An RGBD view (or a stereo view carrying reconstructed depth).
    mask : (H, W) bool
        The object's pixels.
    rgb : (H, W, 3) uint8, optional
        Colours to use (e.g. calibrated); default the view's own.
    stride, radius : int
        Grid step and window radius in pixels.
    points : (H, W, 3) float, optional
        The view's back-projected depth, when the caller has it already.

    Returns
    -------
    Texlets
    """
    pts = view.points() if points is None else points
    valid = mask & np.isfinite(pts[..., 0])
    h, w = mask.shape
    rows, cols = np.nonzero(valid[radius : h - radius : stride, radius : w - radius : stride])
    rows, cols = rows * stride + radius, cols * stride + radius
    if len(rows) == 0:  # the object is not seen in this view
        return Texlets(np.empty((0, 3)), np.empty((0, 3)), np.empty((0, 3)))
    # the windows lie in the object's bounding box: only it is read
    top, left = rows.min() - radius, cols.min() - radius
    box = np.s_[top : rows.max() + radius + 1, left : cols.max() + radius + 1]
    colour = (view.rgb if rgb is None else rgb)[box].astype(np.float64) / 255.0
    size = 2 * radius + 1
    win = lambda a: sliding_window_view(a, (size, size), axis=(0, 1))  # noqa: E731
    r0, c0 = rows - radius - top, cols - radius - left
    ok = win(valid[box])[r0, c0].reshape(len(rows), -1)
    p = np.moveaxis(win(np.nan_to_num(pts[box])), 2, -1)[r0, c0].reshape(len(rows), -1, 3)
    c = np.moveaxis(win(colour), 2, -1)[r0, c0].reshape(len(rows), -1, 3)
    count = ok.sum(axis=1)
    enough = count >= TEXLET_MIN_POINTS
    ok, p, c, count = ok[enough], p[enough], c[enough], count[enough]
    weight = ok[..., None].astype(np.float64)
    centroid = (p * weight).sum(axis=1) / count[:, None]
    d = (p - centroid[:, None]) * weight
    cov = np.einsum("nki,nkj->nij", d, d) / count[:, None, None]
    vals, vecs = np.linalg.eigh(cov)
    flat = vals[:, 0] <= TEXLET_FLATNESS * np.maximum(vals[:, 2], 1e-12)
    normals = vecs[flat, :, 0]
    centroid = centroid[flat]
    towards = view.camera.centre - centroid
    normals *= np.sign(np.einsum("ij,ij->i", normals, towards))[:, None]
    mean_rgb = (c[flat] * weight[flat]).sum(axis=1) / count[flat][:, None]
    return Texlets(centroid, normals, mean_rgb)


def fuse(parts) -> Texlets:
    """One set of texlets from several views (all already in the world frame)."""
    parts = list(parts)
    if not parts:
        return Texlets(np.empty((0, 3)), np.empty((0, 3)), np.empty((0, 3)))
    return Texlets(*(np.vstack([getattr(t, k) for t in parts]) for k in ("pts", "normals", "rgb")))

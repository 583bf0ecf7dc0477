"""The workspace of the cell (paper §III-B, Fig. 1b).

The workspace is the part of the table top (the plane z = 0) that every RGBD
camera sees within its depth range and that the robot can reach. It is
sampled on a regular grid; its area, centroid and the radius of the largest
disc centred at the origin that lies inside it follow from that grid and from
a bisection on circles.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from texrel.camera import Camera
from texrel.defaults import DISC_ANGLES, DISC_TOL, GRID_STEP

__all__ = ["Workspace", "compute_workspace", "sees"]


def sees(camera: Camera, points_world: np.ndarray, z_range: tuple[float, float]) -> np.ndarray:
    """Which points fall in the camera's image within its depth range.

    Parameters
    ----------
    camera : Camera
    points_world : (n, 3) float
    z_range : (near, far) metres of planar depth.

    Returns
    -------
    (n,) bool
    """
    uv, z = camera.project(points_world)
    return camera.in_image(uv) & (z >= z_range[0]) & (z <= z_range[1])


def _inside(xy, cameras, z_ranges, table_size, reach_centre, reach_radius) -> np.ndarray:
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    inside = (np.abs(xy[:, 0]) <= table_size[0] / 2) & (np.abs(xy[:, 1]) <= table_size[1] / 2)
    inside &= np.hypot(*(xy - np.asarray(reach_centre)).T) <= reach_radius
    pts = np.column_stack([xy, np.zeros(len(xy))])
    for cam, z_range in zip(cameras, z_ranges, strict=True):
        inside &= sees(cam, pts, z_range)
    return inside


@dataclass(frozen=True, eq=False)
class Workspace:
    """The sampled workspace.

    Attributes
    ----------
    cameras : tuple of Camera
    z_ranges : tuple of (near, far), one per camera.
    table_size : (sx, sy) metres, table centred at the origin.
    reach_centre : (2,) robot base on the table (x, y).
    reach_radius : float
    mask : (ny, nx) bool
        Grid samples inside the workspace; sample (i, j) lies at
        ``(xs[j], ys[i])``.
    xs, ys : (nx,), (ny,) float64 grid coordinates.
    """

    cameras: tuple[Camera, ...]
    z_ranges: tuple[tuple[float, float], ...]
    table_size: tuple[float, float]
    reach_centre: tuple[float, float]
    reach_radius: float
    mask: np.ndarray
    xs: np.ndarray
    ys: np.ndarray

    @property
    def step(self) -> float:
        """Grid spacing in metres."""
        return float(self.xs[1] - self.xs[0])

    @property
    def area(self) -> float:
        """Workspace area in m²."""
        return float(self.mask.sum()) * self.step**2

    @property
    def centroid(self) -> np.ndarray:
        """(2,) float64 centroid (x, y) of the workspace, NaN when empty."""
        if not self.mask.any():
            return np.full(2, np.nan)
        i, j = np.nonzero(self.mask)
        return np.array([self.xs[j].mean(), self.ys[i].mean()])

    def contains(self, xy) -> np.ndarray:
        """Exact membership test of table points.

        Parameters
        ----------
        xy : (n, 2) float

        Returns
        -------
        (n,) bool
        """
        return _inside(
            xy, self.cameras, self.z_ranges, self.table_size, self.reach_centre, self.reach_radius
        )

    def disc_radius(self) -> float:
        """Radius (m) of the largest disc centred at the origin inside the workspace.

        Circles are tested on a 1 mm ladder of radii, then the first failing
        step is refined by bisection to ``DISC_TOL``.
        """
        angles = np.linspace(0.0, 2 * np.pi, DISC_ANGLES, endpoint=False)
        ring = np.column_stack([np.cos(angles), np.sin(angles)])

        def circle_inside(r: float) -> bool:
            return bool(self.contains(r * ring).all())

        if not self.contains([[0.0, 0.0]])[0]:
            return 0.0
        r_max = float(np.hypot(*self.table_size)) / 2
        good = 0.0
        for r in np.arange(0.001, r_max, 0.001):
            if not circle_inside(r):
                bad = r
                break
            good = r
        else:
            return good
        while bad - good > DISC_TOL:
            mid = (good + bad) / 2
            good, bad = (mid, bad) if circle_inside(mid) else (good, mid)
        return good


def compute_workspace(
    cameras: Sequence[Camera],
    z_ranges: Sequence[tuple[float, float]],
    table_size: tuple[float, float],
    reach_centre: tuple[float, float],
    reach_radius: float,
    step: float = GRID_STEP,
) -> Workspace:
    """Sample the workspace on a grid over the table.

    Parameters
    ----------
    cameras : sequence of Camera
        The RGBD cameras that must all see a point.
    z_ranges : sequence of (near, far)
        Depth range (m) of each camera.
    table_size : (sx, sy)
        Table top extent (m), centred at the origin.
    reach_centre : (x, y)
        Robot base position on the table plane (m).
    reach_radius : float
        Robot reach (m).
    step : float
        Grid spacing (m).

    Returns
    -------
    Workspace
    """
    sx, sy = table_size
    xs = np.arange(-sx / 2 + step / 2, sx / 2, step)
    ys = np.arange(-sy / 2 + step / 2, sy / 2, step)
    gx, gy = np.meshgrid(xs, ys)
    args = (
        tuple(cameras),
        tuple((float(near), float(far)) for near, far in z_ranges),
        (float(sx), float(sy)),
        (float(reach_centre[0]), float(reach_centre[1])),
        float(reach_radius),
    )
    mask = _inside(np.column_stack([gx.ravel(), gy.ravel()]), *args).reshape(gx.shape)
    mask.setflags(write=False)
    return Workspace(*args, mask=mask, xs=xs, ys=ys)

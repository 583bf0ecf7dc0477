import numpy as np
import pytest

from texrel.camera import Camera
from texrel.workspace import compute_workspace

FOCAL, W, H, HEIGHT = 500.0, 640, 480, 1.0
K = np.array([[FOCAL, 0.0, 319.5], [0.0, FOCAL, 239.5], [0.0, 0.0, 1.0]])
# Half-extents of one footprint on the table: pixel edges at u = -0.5 and W - 0.5.
HALF_X, HALF_Y = HEIGHT * (W / 2) / FOCAL, HEIGHT * (H / 2) / FOCAL  # 0.64, 0.48


def down_camera(name, x, y):
    """A camera HEIGHT above (x, y) looking straight down; image x = world x."""
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = [x, y, HEIGHT]
    return Camera(name, K, W, H, T)


@pytest.fixture
def triangle():
    """Three cameras above the vertices of an equilateral triangle (circumradius 0.1 m)."""
    angles = np.radians([90.0, 210.0, 330.0])
    xy = 0.1 * np.column_stack([np.cos(angles), np.sin(angles)])
    return [down_camera(f"c{i}", x, y) for i, (x, y) in enumerate(xy)], xy


def test_three_cameras_above_a_triangle_cover_the_footprint_intersection(triangle):
    cams, xy = triangle
    ws = compute_workspace(cams, [(0.5, 4.0)] * 3, (3.0, 3.0), (0.0, 0.0), 10.0)
    # The footprints are axis-aligned rectangles: their intersection is one too.
    x0, x1 = xy[:, 0].max() - HALF_X, xy[:, 0].min() + HALF_X
    y0, y1 = xy[:, 1].max() - HALF_Y, xy[:, 1].min() + HALF_Y
    area = (x1 - x0) * (y1 - y0)  # 1.10680 * 0.81 m
    assert ws.area == pytest.approx(area, rel=5e-3)
    assert np.allclose(ws.centroid, [(x0 + x1) / 2, (y0 + y1) / 2], atol=2e-3)
    assert ws.disc_radius() == pytest.approx(min(-x0, x1, -y0, y1), abs=1e-4)  # 0.38 m


def test_reach_limits_the_workspace_to_a_disc(triangle):
    cams, _ = triangle
    ws = compute_workspace(cams, [(0.5, 4.0)] * 3, (3.0, 3.0), (0.0, 0.0), 0.3)
    assert ws.area == pytest.approx(np.pi * 0.3**2, rel=5e-3)
    assert ws.disc_radius() == pytest.approx(0.3, abs=1e-4)
    off = compute_workspace(cams, [(0.5, 4.0)] * 3, (3.0, 3.0), (0.25, 0.0), 0.3)
    assert off.disc_radius() == pytest.approx(0.05, abs=1e-4)


def test_the_table_and_the_depth_range_bound_the_workspace(triangle):
    cams, _ = triangle
    small = compute_workspace(cams, [(0.5, 4.0)] * 3, (0.4, 0.2), (0.0, 0.0), 10.0)
    assert small.area == pytest.approx(0.4 * 0.2, rel=1e-2)
    far = compute_workspace(cams, [(1.5, 4.0)] * 3, (3.0, 3.0), (0.0, 0.0), 10.0)
    assert far.area == 0.0 and far.disc_radius() == 0.0
    assert np.isnan(far.centroid).all()


def test_contains_agrees_with_the_grid(triangle):
    cams, _ = triangle
    ws = compute_workspace(cams, [(0.5, 4.0)] * 3, (3.0, 3.0), (0.0, 0.0), 10.0)
    assert ws.contains([[0.0, 0.0], [0.0, -0.379], [0.0, -0.381], [2.0, 0.0]]).tolist() == [
        True,
        True,
        False,
        False,
    ]

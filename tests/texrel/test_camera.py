import cv2
import numpy as np
import pytest

from texrel.camera import Camera, as_pose, invert_pose, look_at, transform_points
from texrel.errors import TexrelError

K = np.array([[580.0, 0.0, 319.5], [0.0, 575.0, 241.0], [0.0, 0.0, 1.0]])


def random_pose(rng) -> np.ndarray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    R = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, rng.uniform(-2, 2, 3)
    return T


@pytest.fixture
def camera():
    return Camera("cam", K, 640, 480, random_pose(np.random.default_rng(1)))


def test_backproject_then_project_round_trips(camera):
    rng = np.random.default_rng(2)
    depth = rng.uniform(0.5, 4.0, (480, 640))
    depth[rng.random(depth.shape) < 0.1] = np.nan
    pts = camera.backproject(depth)
    assert pts.shape == (480, 640, 3)
    assert np.array_equal(np.isnan(pts[..., 0]), np.isnan(depth))
    ok = ~np.isnan(depth)
    uv, z = camera.project(pts[ok])
    assert np.allclose(z, depth[ok], atol=1e-9, rtol=0)
    assert np.allclose(uv, camera.pixel_grid()[ok], atol=1e-7, rtol=0)


@pytest.mark.parametrize("dtype", [np.float32, np.float64, np.uint16])
def test_backproject_matches_lifting_every_pixel(camera, dtype):
    rng = np.random.default_rng(3)
    depth = rng.uniform(0.5, 4.0, (480, 640)).astype(dtype)
    if dtype != np.uint16:
        depth[rng.random(depth.shape) < 0.1] = np.nan
    pts = camera.backproject(depth)
    lifted = camera.lift(camera.pixel_grid().reshape(-1, 2), depth.astype(np.float64).ravel())
    assert pts.dtype == np.float64
    assert np.allclose(pts.reshape(-1, 3), lifted, atol=1e-12, rtol=0, equal_nan=True)


def test_project_then_lift_round_trips_to_a_nanometre(camera):
    rng = np.random.default_rng(3)
    pts_cam = np.column_stack([rng.uniform(-1, 1, (500, 2)), rng.uniform(0.3, 5, 500)])
    pts = transform_points(camera.world_from_camera, pts_cam)
    uv, z = camera.project(pts)
    assert np.abs(camera.lift(uv, z) - pts).max() < 1e-9


def test_project_matches_opencv(camera):
    rng = np.random.default_rng(4)
    pts_cam = np.column_stack([rng.uniform(-1, 1, (100, 2)), rng.uniform(0.5, 3, 100)])
    pts = transform_points(camera.world_from_camera, pts_cam)
    T = camera.camera_from_world
    rvec, _ = cv2.Rodrigues(T[:3, :3])
    ref, _ = cv2.projectPoints(pts, rvec, T[:3, 3], camera.K, None)
    uv, _ = camera.project(pts)
    assert np.allclose(uv, ref.reshape(-1, 2), atol=1e-6)


def test_points_behind_the_camera_project_to_nan(camera):
    pts = transform_points(camera.world_from_camera, [[0.0, 0.0, -1.0], [0.1, 0.0, 1.0]])
    uv, z = camera.project(pts)
    assert np.isnan(uv[0]).all() and z[0] < 0
    assert np.isfinite(uv[1]).all()


def test_in_image_bounds_are_pixel_edges(camera):
    uv = np.array([[-0.5, -0.5], [639.5, 479.5], [-0.51, 0.0], [0.0, 479.6], [np.nan, 1.0]])
    assert camera.in_image(uv).tolist() == [True, True, False, False, False]


def test_look_at_points_the_axis_at_the_target_upright():
    T = look_at([1.0, 0.5, 1.2], [0.1, -0.2, 0.0])
    as_pose(T)
    cam = Camera("c", K, 640, 480, T)
    d = np.array([0.1, -0.2, 0.0]) - [1.0, 0.5, 1.2]
    assert np.allclose(cam.axis, d / np.linalg.norm(d))
    assert T[2, 1] < 0  # image "down" (camera y) points down in the world
    assert abs(T[2, 0]) < 1e-12  # image rows are horizontal
    uv, _ = cam.project([[0.1, -0.2, 0.0]])
    assert np.allclose(uv, [[319.5, 241.0]])


def test_look_at_straight_down_is_a_valid_pose():
    T = look_at([0.2, 0.3, 1.0], [0.2, 0.3, 0.0])
    as_pose(T)
    assert np.allclose(T[:3, 2], [0.0, 0.0, -1.0])


def test_invert_pose(camera):
    assert np.allclose(camera.camera_from_world @ camera.world_from_camera, np.eye(4))
    assert np.allclose(invert_pose(invert_pose(camera.world_from_camera)), camera.world_from_camera)


def test_arrays_are_read_only(camera):
    with pytest.raises(ValueError):
        camera.K[0, 0] = 1.0
    with pytest.raises(ValueError):
        camera.world_from_camera[0, 3] = 1.0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"K": np.eye(3)[:2]}, "K must be 3x3"),
        ({"K": np.diag([-1.0, 1.0, 1.0])}, "focal lengths"),
        ({"K": np.array([[500, 0, 1], [0, 500, 1], [0, 1, 1.0]])}, "upper triangular"),
        ({"K": np.full((3, 3), np.nan)}, "non-finite"),
        ({"width": 0}, "width"),
        ({"height": 480.5}, "height"),
        ({"width": True}, "width"),
        ({"world_from_camera": np.eye(3)}, "4x4"),
        ({"world_from_camera": np.diag([1.0, 1.0, -1.0, 1.0])}, "determinant"),
        ({"world_from_camera": np.diag([1.0, 2.0, 1.0, 1.0])}, "orthonormal"),
        ({"world_from_camera": np.vstack([np.eye(4)[:3], [0, 0, 1, 1]])}, "bottom row"),
    ],
)
def test_bad_cameras_are_rejected(kwargs, match):
    args = {"name": "c", "K": K, "width": 640, "height": 480, "world_from_camera": np.eye(4)}
    args.update(kwargs)
    with pytest.raises(TexrelError, match=match):
        Camera(**args)


def test_backproject_rejects_a_wrong_depth_shape(camera):
    with pytest.raises(TexrelError, match="depth shape"):
        camera.backproject(np.ones((10, 10)))

"""Organised PCDs read as one-view captures: intrinsics, table frame, labels, bad files."""

from pathlib import Path

import numpy as np
import pytest
from pypcd4 import PointCloud

from texrel.cli import main
from texrel.errors import TexrelError
from texrel.pcd import read_pcd, scan_from_points

OSD = Path(__file__).parents[1] / "data" / "osd"


def _write(path, fields, columns, types, width, height):
    cloud = PointCloud.from_points(np.stack(columns, axis=1), fields, types)
    cloud.metadata.width, cloud.metadata.height = width, height
    cloud.save(path)
    return path


def _plane_cloud(K, height, tilt_deg, h=120, w=160):
    """An organised cloud of a table plane seen from ``height`` m above it,
    tilted ``tilt_deg`` from the vertical: (h, w, 3) camera-frame points."""
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    t = np.radians(tilt_deg)
    # the table's normal in the camera frame: towards the camera, tilted about x
    normal = np.array([0.0, -np.sin(t), -np.cos(t)])
    z = height / -(rays @ normal)
    return rays * z[..., None]


def test_the_database_scans_have_the_kinect_intrinsics_and_lie_on_their_table():
    scan = read_pcd(OSD / "learn0.pcd")
    cam = scan.view.camera
    # the database's clouds are registered to the Kinect's colour camera:
    # f = 525 px, centre (319.5, 239.5) (PCL's and OpenNI's default for it)
    np.testing.assert_allclose(
        cam.K[[0, 1, 0, 1], [0, 1, 2, 2]], [525, 525, 319.5, 239.5], atol=0.05
    )
    pts = scan.view.points()
    table_z = pts[scan.table][:, 2]
    assert np.median(np.abs(table_z)) < 0.003  # the labelled table is the plane z = 0
    assert cam.centre[2] > 0.3  # the camera looks down from above it
    labels = np.unique(scan.parts[scan.parts > 0])
    assert len(labels) == len(scan.labels) and all(v >= 20 for v in scan.labels)
    # labels cover only points with depth; every labelled object stands on the table
    assert np.isfinite(scan.view.depth[scan.parts > 0]).all()
    for k in labels:
        assert np.nanpercentile(pts[scan.parts == k][:, 2], 90) > 0.01


def test_intrinsics_and_table_frame_are_recovered_from_a_synthetic_cloud():
    K = np.array([[300.0, 0, 80.5], [0, 310.0, 59.0], [0, 0, 1]])
    xyz = _plane_cloud(K, 0.8, 40.0)
    rgb = np.full(xyz.shape, 128, np.uint8)
    scan = scan_from_points(xyz, rgb, name="cam")
    np.testing.assert_allclose(scan.view.camera.K, K, atol=1e-6)
    cam = scan.view.camera
    assert cam.centre[2] == pytest.approx(0.8, abs=1e-6)
    # the camera's axis is 40 degrees from the world's down direction
    assert np.degrees(np.arccos(-cam.world_from_camera[2, 2])) == pytest.approx(40.0, abs=1e-4)
    assert np.abs(scan.view.points()[..., 2]).max() < 1e-6


def test_packed_rgb_and_rgba_decode_alike(tmp_path):
    K = np.array([[100.0, 0, 15.5], [0, 100.0, 11.5], [0, 0, 1]])
    xyz = _plane_cloud(K, 0.7, 30.0, 24, 32)
    x, y, z = (xyz[..., i].ravel().astype(np.float32) for i in range(3))
    colour = np.array([(200 << 16) | (100 << 8) | 50] * x.size, np.uint32)
    a = _write(
        tmp_path / "a.pcd",
        ("x", "y", "z", "rgba"),
        (x, y, z, colour),
        (np.float32,) * 3 + (np.uint32,),
        32,
        24,
    )
    b = _write(
        tmp_path / "b.pcd",
        ("x", "y", "z", "rgb"),
        (x, y, z, colour.view(np.float32)),
        (np.float32,) * 4,
        32,
        24,
    )
    for path in (a, b):
        assert (read_pcd(path).view.rgb == [200, 100, 50]).all()


def test_bad_clouds_name_the_file(tmp_path):
    K = np.array([[100.0, 0, 15.5], [0, 100.0, 11.5], [0, 0, 1]])
    xyz = _plane_cloud(K, 0.7, 30.0, 24, 32)
    x, y, z = (xyz[..., i].ravel().astype(np.float32) for i in range(3))
    rgba = np.zeros(x.size, np.uint32)
    f4, u4 = (np.float32,) * 3, (np.uint32,)
    flat = _write(
        tmp_path / "flat.pcd", ("x", "y", "z", "rgba"), (x, y, z, rgba), f4 + u4, x.size, 1
    )
    with pytest.raises(TexrelError, match=r"flat\.pcd: not an organised cloud"):
        read_pcd(flat)
    noz = _write(tmp_path / "noz.pcd", ("x", "y", "rgba"), (x, y, rgba), f4[:2] + u4, 32, 24)
    with pytest.raises(TexrelError, match=r"noz\.pcd: lacks the fields \['z'\]"):
        read_pcd(noz)
    rng = np.random.default_rng(0)
    # points on their pixels' rays but at random depths: organised, no plane
    depth = rng.uniform(0.5, 3.0, (24, 32, 1))
    scattered = ((xyz / xyz[..., 2:3]) * depth).reshape(-1, 3).astype(np.float32)
    noplane = _write(
        tmp_path / "noplane.pcd", ("x", "y", "z", "rgba"), (*scattered.T, rgba), f4 + u4, 32, 24
    )
    with pytest.raises(TexrelError, match=r"noplane\.pcd: no table plane"):
        read_pcd(noplane)
    # a shuffled cloud is no pinhole image
    order = rng.permutation(x.size)
    shuffled = _write(
        tmp_path / "shuffled.pcd",
        ("x", "y", "z", "rgba"),
        (x[order], y[order], z[order], rgba),
        f4 + u4,
        32,
        24,
    )
    with pytest.raises(TexrelError, match=r"shuffled\.pcd: not an organised pinhole cloud"):
        read_pcd(shuffled)


@pytest.mark.parametrize("name", ["flat", "noz", "noplane", "garbage"])
def test_the_cli_refuses_a_bad_cloud_on_one_line(tmp_path, capsys, name):
    K = np.array([[100.0, 0, 15.5], [0, 100.0, 11.5], [0, 0, 1]])
    xyz = _plane_cloud(K, 0.7, 30.0, 24, 32)
    x, y, z = (xyz[..., i].ravel().astype(np.float32) for i in range(3))
    rgba = np.zeros(x.size, np.uint32)
    f4, u4 = (np.float32,) * 3, (np.uint32,)
    path = tmp_path / f"{name}.pcd"
    if name == "flat":
        _write(path, ("x", "y", "z", "rgba"), (x, y, z, rgba), f4 + u4, x.size, 1)
    elif name == "noz":
        _write(path, ("x", "y", "rgba"), (x, y, rgba), f4[:2] + u4, 32, 24)
    elif name == "noplane":
        depth = np.random.default_rng(1).uniform(0.5, 3.0, (24, 32, 1))
        pts = ((xyz / xyz[..., 2:3]) * depth).reshape(-1, 3).astype(np.float32)
        _write(path, ("x", "y", "z", "rgba"), (*pts.T, rgba), f4 + u4, 32, 24)
    else:
        path.write_text("not a point cloud\n")
    out = tmp_path / "out"
    assert main(["sensor-stats", "--data", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("texrel sensor-stats: error: ") and str(path) in err
    assert "\n" not in err and "Traceback" not in err
    assert not out.exists()  # nothing half-written

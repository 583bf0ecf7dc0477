import json

import numpy as np
import pytest
import trimesh

from texrel.bop import model_info, read_model_ply, write_json, write_model_ply
from texrel.errors import TexrelError


@pytest.fixture
def model():
    mesh = trimesh.creation.icosphere(2, 30.0)
    rng = np.random.default_rng(0)
    colours = rng.integers(0, 256, (len(mesh.vertices), 3), dtype=np.uint8)
    return mesh, colours


def test_ply_round_trip(tmp_path, model):
    mesh, colours = model
    path = tmp_path / "models" / "obj_000001.ply"
    write_model_ply(path, mesh.vertices, mesh.faces, mesh.vertex_normals, colours)
    back = read_model_ply(path)
    assert np.allclose(back["pts"], mesh.vertices, atol=1e-5)
    assert np.allclose(back["normals"], mesh.vertex_normals, atol=1e-6)
    assert np.array_equal(back["colors"], colours)
    assert np.array_equal(back["faces"], mesh.faces)
    assert [p.name for p in path.parent.iterdir()] == ["obj_000001.ply"]  # no temp files left


def test_ply_is_readable_by_trimesh(tmp_path, model):
    mesh, colours = model
    path = tmp_path / "obj.ply"
    write_model_ply(path, mesh.vertices, mesh.faces, mesh.vertex_normals, colours)
    other = trimesh.load(path, process=False)
    assert np.allclose(other.vertices, mesh.vertices, atol=1e-5)
    assert np.array_equal(other.faces, mesh.faces)
    assert np.array_equal(other.visual.vertex_colors[:, :3], colours)


def test_bad_models_are_rejected(tmp_path, model):
    mesh, colours = model
    with pytest.raises(TexrelError, match="faces must be"):
        write_model_ply(
            tmp_path / "x.ply", mesh.vertices, mesh.faces + 10**6, mesh.vertex_normals, colours
        )
    with pytest.raises(TexrelError, match="must all be"):
        write_model_ply(
            tmp_path / "x.ply", mesh.vertices, mesh.faces, mesh.vertex_normals, colours[:-1]
        )
    assert not (tmp_path / "x.ply").exists()
    path = tmp_path / "cut.ply"
    write_model_ply(path, mesh.vertices, mesh.faces, mesh.vertex_normals, colours)
    path.write_bytes(path.read_bytes()[:-7])
    with pytest.raises(TexrelError, match="truncated"):
        read_model_ply(path)
    (tmp_path / "text.ply").write_text("hello")
    with pytest.raises(TexrelError, match="not a PLY"):
        read_model_ply(tmp_path / "text.ply")


def test_model_info_follows_bop(tmp_path):
    box = trimesh.creation.box([80.0, 60.0, 40.0])
    sym = {"symmetries_discrete": [[-1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]]}
    info = model_info(box.vertices, 107.7, sym)
    assert info["diameter"] == 107.7
    assert (info["min_x"], info["min_y"], info["min_z"]) == (-40.0, -30.0, -20.0)
    assert (info["size_x"], info["size_y"], info["size_z"]) == (80.0, 60.0, 40.0)
    assert info["symmetries_discrete"] == sym["symmetries_discrete"]
    write_json(tmp_path / "models_info.json", {"1": info})
    assert json.loads((tmp_path / "models_info.json").read_text())["1"] == info


def test_depth_png_round_trip(tmp_path):
    import cv2

    from texrel.bop import DEPTH_SCALE, read_depth, write_depth

    rng = np.random.default_rng(1)
    depth = rng.uniform(0.4, 4.0, (48, 64)).astype(np.float32)
    depth[5:9, 5:9] = np.nan
    write_depth(tmp_path / "d.png", depth)
    raw = cv2.imread(str(tmp_path / "d.png"), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == np.uint16 and (raw[5:9, 5:9] == 0).all()
    back = read_depth(tmp_path / "d.png")
    ok = np.isfinite(depth)
    assert np.array_equal(np.isfinite(back), ok)
    assert np.abs(back[ok] - depth[ok]).max() <= DEPTH_SCALE / 2000 + 1e-7
    with pytest.raises(TexrelError, match="does not fit"):
        write_depth(tmp_path / "far.png", np.full((2, 2), 7.0))


def test_png_round_trip_keeps_rgb_order(tmp_path):
    import cv2

    from texrel.bop import write_png

    img = np.zeros((4, 6, 3), np.uint8)
    img[..., 0] = 200  # red
    write_png(tmp_path / "c.png", img)
    assert np.array_equal(cv2.imread(str(tmp_path / "c.png"))[..., ::-1], img)


def test_camera_and_gt_entries_round_trip_poses():
    from texrel.bop import camera_entry, gt_entries
    from texrel.camera import Camera, look_at

    K = np.array([[580.0, 0, 319.5], [0, 580.0, 239.5], [0, 0, 1]])
    cam = Camera("k", K, 640, 480, look_at([0.5, 0.6, 0.8], [0, 0, 0]))
    obj = look_at([0.1, -0.05, 0.02], [0.4, 0.3, -0.2])  # any rigid pose

    entry = camera_entry(cam)
    R_w2c = np.array(entry["cam_R_w2c"]).reshape(3, 3)
    t_w2c = np.array(entry["cam_t_w2c"]) / 1000
    assert np.allclose(R_w2c @ cam.centre + t_w2c, 0, atol=1e-12)
    (gt,) = gt_entries(cam, [(7, obj)])
    R = np.array(gt["cam_R_m2c"]).reshape(3, 3)
    t = np.array(gt["cam_t_m2c"]) / 1000
    assert gt["obj_id"] == 7
    assert np.allclose(R, R_w2c @ obj[:3, :3])
    assert np.allclose(t, R_w2c @ obj[:3, 3] + t_w2c)

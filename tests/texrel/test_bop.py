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
    assert np.allclose(back.pts, mesh.vertices, atol=1e-5)
    assert np.allclose(back.normals, mesh.vertex_normals, atol=1e-6)
    assert np.array_equal(back.colors, colours)
    assert np.array_equal(back.faces, mesh.faces)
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
    with pytest.raises(TexrelError, match=r"cut\.ply: not a readable PLY mesh"):
        read_model_ply(path)
    (tmp_path / "text.ply").write_text("hello")
    with pytest.raises(TexrelError, match=r"text\.ply: not a readable PLY mesh"):
        read_model_ply(tmp_path / "text.ply")
    with pytest.raises(TexrelError, match=r"none\.ply: missing"):
        read_model_ply(tmp_path / "none.ply")


def test_reads_an_ascii_ply_without_normals_or_colours(tmp_path):
    """A hand-written ASCII PLY, as some BOP datasets ship: a unit square in mm."""
    path = tmp_path / "obj_000003.ply"
    path.write_text(
        "ply\nformat ascii 1.0\nelement vertex 4\n"
        "property float x\nproperty float y\nproperty float z\n"
        "element face 2\nproperty list uchar int vertex_indices\nend_header\n"
        "0 0 0\n10 0 0\n10 10 0\n0 10 0\n3 0 1 2\n3 0 2 3\n"
    )
    model = read_model_ply(path)
    assert model.colors is None
    assert np.array_equal(model.pts, [[0, 0, 0], [10, 0, 0], [10, 10, 0], [0, 10, 0]])
    assert np.array_equal(model.faces, [[0, 1, 2], [0, 2, 3]])
    assert np.allclose(model.normals, [0, 0, 1])  # from the faces' winding


def test_a_textured_ply_gets_its_texture_as_vertex_colours(tmp_path):
    """BOP's textured models (e.g. YCB-V) carry texture_u / texture_v and name
    their image in a TextureFile comment."""
    import cv2

    image = np.zeros((2, 2, 3), np.uint8)
    image[:, 0] = (0, 0, 255)  # left column red (OpenCV writes BGR)
    image[:, 1] = (255, 0, 0)  # right column blue
    cv2.imwrite(str(tmp_path / "obj_000004.png"), image)
    path = tmp_path / "obj_000004.ply"
    path.write_text(
        "ply\nformat ascii 1.0\ncomment TextureFile obj_000004.png\nelement vertex 3\n"
        "property float x\nproperty float y\nproperty float z\n"
        "property float texture_u\nproperty float texture_v\n"
        "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
        "0 0 0 0.1 0.5\n10 0 0 0.9 0.5\n0 10 0 0.1 0.6\n3 0 1 2\n"
    )
    model = read_model_ply(path)
    assert np.array_equal(model.colors, [[255, 0, 0], [0, 0, 255], [255, 0, 0]])


def test_results_csv_round_trip_and_bad_rows(tmp_path):
    from texrel.bop_results import PoseRow, read_results, write_results

    R = trimesh.transformations.rotation_matrix(0.3, [0.2, 0.5, 1.0])[:3, :3]
    rows = [PoseRow(1, 2, 7, 0.5, R, np.array([10.0, -20.5, 900.25]), 0.125)]
    write_results(tmp_path / "r.csv", rows)
    lines = (tmp_path / "r.csv").read_text().splitlines()
    assert lines[0] == "scene_id,im_id,obj_id,score,R,t,time"  # bop_toolkit's header
    (back,) = read_results(tmp_path / "r.csv")
    assert (back.scene_id, back.im_id, back.obj_id, back.score, back.time) == (1, 2, 7, 0.5, 0.125)
    assert np.allclose(back.R, R, atol=1e-8) and np.allclose(back.t, rows[0].t)
    (tmp_path / "bad.csv").write_text(lines[0] + "\n1,2,7,0.5,1 0 0,1 2 3,0.1\n")
    with pytest.raises(TexrelError, match=r"bad\.csv: line 2: bad result row"):
        read_results(tmp_path / "bad.csv")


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

import json

import numpy as np
import pytest
import trimesh
from scipy.spatial.distance import pdist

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
    info = model_info(box.vertices, float(pdist(box.vertices).max()), sym)
    assert info["diameter"] == pytest.approx(np.sqrt(80**2 + 60**2 + 40**2))
    assert (info["min_x"], info["min_y"], info["min_z"]) == (-40.0, -30.0, -20.0)
    assert (info["size_x"], info["size_y"], info["size_z"]) == (80.0, 60.0, 40.0)
    assert info["symmetries_discrete"] == sym["symmetries_discrete"]
    write_json(tmp_path / "models_info.json", {"1": info})
    assert json.loads((tmp_path / "models_info.json").read_text())["1"] == info

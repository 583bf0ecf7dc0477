"""Tables (kind "tables"): separated, touching, occluding and piled
objects, distractors, and the masks and visible fractions of their ground
truth."""

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

from sim.generate.plan import GenerateConfig
from sim.generate.run import generate
from texrel.bop import mask_path, model_path, read_image
from texrel.dataset import BopDataset

ROOT = Path(__file__).parents[2]
SCENE, OBJECTS = ROOT / "scenes" / "workcell.toml", ROOT / "scenes" / "objects100.toml"


def _tables(root: Path, seed: int, lighting=("standard",), **kw) -> BopDataset:
    """Tables of the default cell and object set generated into ``root``."""
    config = GenerateConfig(str(SCENE), str(OBJECTS), "tables", seed, lighting, **kw)
    generate(config, root, log=lambda _: None)
    return BopDataset(root, "test")


def _amodal_masks_hold_visible_ones(data: BopDataset, scene: int) -> None:
    """Every sensor's amodal masks (BOP's mask_<sensor>) contain its visible
    ones, and hold the pixels scene_gt_info counts as the whole silhouette."""
    folder = data.root / "test" / f"{scene:06d}"
    for sensor in data.sensors(scene):
        info = json.loads((folder / f"scene_gt_info_{sensor}.json").read_text())["0"]
        for k, entry in enumerate(info):
            visib = read_image(mask_path(folder, sensor, 0, k), False) > 0
            whole = read_image(mask_path(folder, sensor, 0, k, amodal=True), False) > 0
            assert not (visib & ~whole).any(), (sensor, k)
            assert whole.sum() == entry["px_count_all"] and visib.sum() == entry["px_count_visib"]


def test_tables_hold_separated_objects(tmp_path):
    data = _tables(tmp_path / "t", 1, ("standard", "bright"), tables=2, per_table=(2, 3))
    samples = list(data)
    assert [s.scene_id for s in samples] == [0, 1]
    assert [s.capture.lighting for s in samples] == ["standard", "bright"]
    for sample in samples:
        assert 2 <= len(sample.truth.objects) <= 3
        xy = np.array([o.world_from_object[:2, 3] for o in sample.truth.objects])
        gaps = np.linalg.norm(xy[:, None] - xy[None], axis=2)[np.triu_indices(len(xy), 1)]
        assert gaps.min() > 0.03  # separated clusters (§V)
    for scene in (0, 1):
        _amodal_masks_hold_visible_ones(data, scene)


def test_distractors_come_from_outside_the_subset(tmp_path):
    data = _tables(
        tmp_path / "t", 3, tables=1, per_table=(2, 2), subset=(1, 2, 3, 4, 5), distractors=2
    )
    (sample,) = data
    ids = [o.obj_id for o in sample.truth.objects]
    assert len(ids) == 4 and len(set(ids)) == 4 and sum(i > 5 for i in ids) == 2
    assert all(model_path(tmp_path / "t", i).is_file() for i in ids)


def _apart(a: trimesh.Trimesh, b: trimesh.Trimesh) -> tuple[float, float]:
    """Least distance and deepest penetration between two meshes, from each
    one's vertices and 5000 points sampled on it to the other (trimesh's
    signed distance, > 0 inside)."""
    sd = []
    for p, q in ((a, b), (b, a)):
        pts = np.vstack([p.vertices, trimesh.sample.sample_surface(p, 5000, seed=0)[0]])
        sd.append(trimesh.proximity.signed_distance(q, pts))
    sd = np.concatenate(sd)
    return float(-sd.max() if sd.max() <= 0 else 0.0), float(max(sd.max(), 0.0))


@pytest.mark.parametrize("layout", ["touching", "occluding"])
def test_touching_and_occluding_tables(tmp_path, layout):
    root = tmp_path / "t"
    data = _tables(root, 2, tables=2, per_table=(2, 3), layout=layout)
    for scene in (0, 1):
        folder = root / "test" / f"{scene:06d}"
        gt = json.loads((folder / "scene_gt_kinect1.json").read_text())["0"]
        meshes = []
        for entry in gt:  # models (mm) in the camera frame
            T = np.eye(4)
            T[:3, :3] = np.reshape(entry["cam_R_m2c"], (3, 3))
            T[:3, 3] = entry["cam_t_m2c"]
            meshes.append(trimesh.load(model_path(root, entry["obj_id"])).apply_transform(T))
        pairs = [(i, j) for i in range(len(gt)) for j in range(i + 1, len(gt))]
        apart = {(i, j): _apart(meshes[i], meshes[j]) for i, j in pairs}
        assert max(deep for _, deep in apart.values()) <= 1.0, apart  # mm
        visib = [
            entry["visib_fract"]
            for sensor in data.sensors(scene)
            for entry in json.loads((folder / f"scene_gt_info_{sensor}.json").read_text())["0"]
        ]
        if layout == "touching":
            assert min(d for d, _ in apart.values()) <= 2.0, apart
        else:
            assert min(d for d, _ in apart.values()) > 2.0, apart
            assert min(visib) < 0.7, visib
        _amodal_masks_hold_visible_ones(data, scene)


def _world_meshes(root: Path, folder: Path, sensor: str) -> list[trimesh.Trimesh]:
    """The models (mm) in their ground-truth poses in the world, from one
    sensor's scene_gt and its scene_camera (exact without calibration error)."""
    gt = json.loads((folder / f"scene_gt_{sensor}.json").read_text())["0"]
    cam = json.loads((folder / f"scene_camera_{sensor}.json").read_text())["0"]
    cam_from_world = np.eye(4)
    cam_from_world[:3, :3] = np.reshape(cam["cam_R_w2c"], (3, 3))
    cam_from_world[:3, 3] = cam["cam_t_w2c"]
    meshes = []
    for entry in gt:
        T = np.eye(4)
        T[:3, :3] = np.reshape(entry["cam_R_m2c"], (3, 3))
        T[:3, 3] = entry["cam_t_m2c"]
        mesh = trimesh.load(model_path(root, entry["obj_id"]))
        meshes.append(mesh.apply_transform(np.linalg.inv(cam_from_world) @ T))
    return meshes


def test_pile_tables_rest_objects_on_others(tmp_path):
    root = tmp_path / "t"
    data = _tables(  # without calibration error scene_camera is the true geometry
        root, 4, tables=1, per_table=(3, 3), layout="pile", effects_off=("calibration_error",)
    )
    folder = root / "test" / "000000"
    meshes = _world_meshes(root, folder, "kinect1")
    assert min(m.vertices[:, 2].min() for m in meshes) > -1.0  # nothing sinks into the table
    pairs = [(i, j) for i in range(3) for j in range(i + 1, 3)]
    apart = {p: _apart(meshes[p[0]], meshes[p[1]]) for p in pairs}
    assert max(deep for _, deep in apart.values()) <= 1.0, apart  # mm
    resting = [
        k
        for k, m in enumerate(meshes)
        if m.vertices[:, 2].min() > 2.0  # mm above the table ...
        and min(apart[tuple(sorted((k, j)))][0] for j in range(3) if j != k) <= 2.0  # ... on one
    ]
    assert resting, [m.vertices[:, 2].min() for m in meshes]
    _amodal_masks_hold_visible_ones(data, 0)

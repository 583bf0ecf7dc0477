"""texrel on a plain BOP dataset made without the simulator.

Three RGBD sensors named cam_a, cam_b and cam_c, models as ASCII PLY without
colours or normals, no lighting labels and no colour checker: the files are
written here with OpenCV, json and trimesh alone (as another tool would write
them), the images rendered by casting rays at Open3D meshes. ``texrel
train``, ``evaluate``, ``recognize`` and ``pose`` run on it and the poses
are scored against its ground truth.
"""

import json

import cv2
import numpy as np
import open3d as o3d
import pytest
import trimesh

from texrel.camera import look_at
from texrel.cli import main

SENSORS = ("cam_a", "cam_b", "cam_c")
K = np.array([[580.0, 0.0, 319.5], [0.0, 580.0, 239.5], [0.0, 0.0, 1.0]])
W, H = 640, 480
LIGHT = np.array([0.3, -0.2, 1.0]) / np.linalg.norm([0.3, -0.2, 1.0])
# obj_id: (mesh in its own frame, mm; albedo)
OBJECTS = {
    1: (trimesh.creation.box((90.0, 50.0, 40.0)), (0.80, 0.15, 0.12)),
    2: (trimesh.creation.cylinder(30.0, 70.0, sections=48), (0.15, 0.70, 0.25)),
    3: (trimesh.creation.box((60.0, 60.0, 110.0)), (0.15, 0.25, 0.80)),
}
FLIPS = [np.diag(d) for d in ([1, 1, 1, 1], [1, -1, -1, 1], [-1, 1, -1, 1], [-1, -1, 1, 1])]


def _cameras():
    out = {}
    for k, name in enumerate(SENSORS):
        a = np.radians(90 + 120 * k)
        eye = [0.75 * np.cos(a), 0.75 * np.sin(a), 0.65]
        out[name] = look_at(eye, [0.0, 0.0, 0.0])
    return out


def _rays(world_from_camera):
    """Per pixel, the origin and the world direction whose camera z is 1
    (so the ray parameter of a hit is its planar depth)."""
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    d = np.stack([u, v, np.ones_like(u)], axis=-1).reshape(-1, 3) @ np.linalg.inv(K).T
    d = d @ world_from_camera[:3, :3].T
    o = np.broadcast_to(world_from_camera[:3, 3], d.shape)
    return np.hstack([o, d]).astype(np.float32)


def _pose(x, y, yaw, half_height):
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T[:3, 3] = [x, y, half_height / 1000.0]
    return T


def _render(placed, rng):
    """Per sensor: rgb (H, W, 3) uint8, depth (H, W) uint16 mm, instances (H, W)."""
    scene = o3d.t.geometry.RaycastingScene()
    table = trimesh.creation.box((1.4, 1.4, 0.02))
    table.apply_translation((0.0, 0.0, -0.01))
    meshes = [(table, (0.55, 0.55, 0.52))]
    for obj_id, T in placed:
        mesh, albedo = OBJECTS[obj_id]
        world = mesh.copy()
        world.apply_scale(0.001)
        world.apply_transform(T)
        meshes.append((world, albedo))
    for m, _ in meshes:
        scene.add_triangles(
            o3d.core.Tensor(m.vertices.astype(np.float32)),
            o3d.core.Tensor(m.faces.astype(np.uint32)),
        )
    albedo = np.array([a for _, a in meshes])
    out = {}
    for name, world_from_camera in _cameras().items():
        hit = scene.cast_rays(o3d.core.Tensor(_rays(world_from_camera)))
        t = hit["t_hit"].numpy().reshape(H, W)
        ids = hit["geometry_ids"].numpy().reshape(H, W).astype(np.int64)
        n = hit["primitive_normals"].numpy().reshape(H, W, 3)
        ok = np.isfinite(t)
        shade = 0.35 + 0.65 * np.clip(np.abs(n @ LIGHT), 0, 1)
        linear = np.where(ok[..., None], albedo[np.where(ok, ids, 0)] * shade[..., None], 0.0)
        srgb = np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * linear ** (1 / 2.4) - 0.055)
        noisy = srgb * 255 + rng.normal(0.0, 1.5, srgb.shape)
        rgb = np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
        depth_mm = np.where(ok, t * 1000.0 + rng.normal(0.0, 0.7, t.shape), 0.0)
        instances = np.where(ok, ids, 0)  # geometry 0 is the table, k is object k
        out[name] = (rgb, np.rint(depth_mm).astype(np.uint16), instances)
    return out


def _write_scene(folder, images):
    """BOP files of one scene: ``images`` maps im_id to its placed objects."""
    cameras = _cameras()
    tables = {name: ({}, {}) for name in SENSORS}
    rng = np.random.default_rng(int(folder.name))
    for im_id, placed in images.items():
        for name, (rgb, depth, instances) in _render(placed, rng).items():
            for sub in ("rgb", "depth", "mask_visib"):
                (folder / f"{sub}_{name}").mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(folder / f"rgb_{name}" / f"{im_id:06d}.png"), rgb[..., ::-1])
            cv2.imwrite(str(folder / f"depth_{name}" / f"{im_id:06d}.png"), depth)
            for k in range(len(placed)):
                mask = ((instances == k + 1) * 255).astype(np.uint8)
                cv2.imwrite(str(folder / f"mask_visib_{name}" / f"{im_id:06d}_{k:06d}.png"), mask)
            c_w = np.linalg.inv(cameras[name])
            tables[name][0][str(im_id)] = {
                "cam_K": K.ravel().tolist(),
                "depth_scale": 1.0,
                "cam_R_w2c": c_w[:3, :3].ravel().tolist(),
                "cam_t_w2c": (c_w[:3, 3] * 1000).tolist(),
            }
            gts = []
            for obj_id, T in placed:
                c_m = c_w @ T
                gts.append(
                    {
                        "obj_id": obj_id,
                        "cam_R_m2c": c_m[:3, :3].ravel().tolist(),
                        "cam_t_m2c": (c_m[:3, 3] * 1000).tolist(),
                    }
                )
            tables[name][1][str(im_id)] = gts
    for name, (cams, gts) in tables.items():
        (folder / f"scene_camera_{name}.json").write_text(json.dumps(cams))
        (folder / f"scene_gt_{name}.json").write_text(json.dumps(gts))


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("plain")
    (root / "models").mkdir()
    infos = {}
    for obj_id, (mesh, _) in OBJECTS.items():
        plain = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
        ply = trimesh.exchange.ply.export_ply(plain, encoding="ascii", vertex_normal=False)
        (root / "models" / f"obj_{obj_id:06d}.ply").write_bytes(ply)
        lo, size = mesh.vertices.min(axis=0), np.ptp(mesh.vertices, axis=0)
        info = {"diameter": float(np.linalg.norm(size))}
        info |= {f"min_{a}": float(lo[i]) for i, a in enumerate("xyz")}
        info |= {f"size_{a}": float(size[i]) for i, a in enumerate("xyz")}
        if obj_id == 2:
            info["symmetries_continuous"] = [{"axis": [0, 0, 1], "offset": [0, 0, 0]}]
            info["symmetries_discrete"] = [FLIPS[2].ravel().tolist()]
        else:
            info["symmetries_discrete"] = [f.ravel().tolist() for f in FLIPS[1:]]
        infos[str(obj_id)] = info
    (root / "models" / "models_info.json").write_text(json.dumps(infos))
    rng = np.random.default_rng(0)
    for obj_id, (mesh, _) in OBJECTS.items():
        half = np.ptp(mesh.vertices[:, 2]) / 2
        images = {
            im: [(obj_id, _pose(*rng.uniform(-0.1, 0.1, 2), rng.uniform(0, 2 * np.pi), half))]
            for im in range(6)
        }
        _write_scene(root / "train" / f"{obj_id:06d}", images)
    for table in range(2):
        placed = []
        for k, (obj_id, (mesh, _)) in enumerate(OBJECTS.items()):
            a = np.radians(120 * k + 40 * table)
            half = np.ptp(mesh.vertices[:, 2]) / 2
            yaw = rng.uniform(0, 2 * np.pi)
            placed.append((obj_id, _pose(0.13 * np.cos(a), 0.13 * np.sin(a), yaw, half)))
        _write_scene(root / "test" / f"{table:06d}", {0: placed})
    return root


def test_train_evaluate_recognize_and_pose_on_a_plain_bop_dataset(dataset, tmp_path, capsys):
    model = tmp_path / "model.npz"
    assert main(["train", "--data", str(dataset), "--out", str(model), "--no-calibration"]) == 0
    assert (
        "trained on 18 samples of 3 objects (0 without an object left out"
        in capsys.readouterr().out
    )
    scores = tmp_path / "scores.json"
    assert (
        main(["evaluate", "--data", str(dataset), "--model", str(model), "--out", str(scores)]) == 0
    )
    assert json.loads(scores.read_text())["accuracy"] == 1.0  # its own training samples
    capsys.readouterr()
    assert main(["recognize", "--data", str(dataset), "--scene-id", "2", "--image", "3",
                 "--model", str(model)]) == 0  # fmt: skip
    assert capsys.readouterr().out.startswith("object 2 confidence")
    for source in ("training", "mesh"):
        out = tmp_path / source
        args = ["pose", "--data", str(dataset), "--model", str(model), "--out", str(out)]
        assert main([*args, "--model-source", source]) == 0
        metrics = json.loads((out / "metrics.json").read_text())
        assert metrics["frame"] == "cam_a" and metrics["images"] == 2
        assert metrics["recognition_accuracy"] == 1.0, source
        assert metrics["pose"]["recall"] >= 5 / 6, (source, metrics["pose"])
        parts = [metrics[k] for k in ("ar_vsd", "ar_mssd", "ar_mspd")]
        assert metrics["ar"] == pytest.approx(np.mean(parts)) and metrics["ar"] >= 0.75, parts
        # results.csv holds the poses in cam_a's frame: check them against scene_gt_cam_a
        rows = (out / "results.csv").read_text().splitlines()[1:]
        assert len(rows) == 6
        for row in rows:
            scene, im, obj, _, _, t, _ = row.split(",")
            gts = json.loads((dataset / "test" / f"{int(scene):06d}" / "scene_gt_cam_a.json")
                             .read_text())[im]  # fmt: skip
            (gt,) = [g for g in gts if g["obj_id"] == int(obj)]
            t_err = np.linalg.norm(np.array(t.split(), float) - gt["cam_t_m2c"])
            assert t_err < 10.0, (source, obj, t_err)


def test_a_plain_dataset_without_a_checker_asks_for_no_calibration(dataset, tmp_path, capsys):
    assert main(["train", "--data", str(dataset), "--out", str(tmp_path / "m.npz")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "needs the checker's geometry (scene_checker.json)" in err[0]
    assert not (tmp_path / "m.npz").exists()

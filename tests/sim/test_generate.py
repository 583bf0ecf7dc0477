import dataclasses
import hashlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import cv2
import numpy as np
import pytest

from sim.cell import capture
from sim.config import load_cell
from sim.generate.executors import _check_inputs, _recycled_pool
from sim.generate.manifest import merge_shards, sha256
from sim.generate.plan import GenerateConfig, plan
from sim.generate.run import generate
from sim.generate.worker import Worker, load_inputs
from sim.objects import load_objects
from sim.output import assemble_scene, write_sample
from sim.render import create_renderer
from texrel.bop import (
    DEPTH_SCALE,
    write_depth,
    write_json,
    write_png,
)
from texrel.camera import undistort
from texrel.dataset import BopDataset
from texrel.errors import TexrelError

ROOT = Path(__file__).parents[2]
SCENE, OBJECTS = ROOT / "scenes" / "workcell.toml", ROOT / "scenes" / "objects100.toml"
TINY = GenerateConfig(
    scene=str(SCENE),
    objects=str(OBJECTS),
    kind="objects",
    seed=3,
    lighting=("standard", "dark"),
    samples=2,
    subset=(4, 52),
)


def hashes(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("one") / "data"
    counts = generate(TINY, out, workers=1, log=lambda _: None)
    assert counts == {"samples": 4, "made": 4, "scenes": 2}
    return out


def test_plan_spreads_samples_over_the_presets():
    tasks = plan(
        GenerateConfig(
            str(SCENE),
            str(OBJECTS),
            "objects",
            0,
            ("standard", "dark", "bright"),
            samples=30,
            subset=(1, 2),
        ),
        list(range(1, 101)),
    )
    assert len(tasks) == 60 and {t.scene_id for t in tasks} == {1, 2}
    per = [
        sum(t.lighting == p and t.scene_id == 1 for t in tasks)
        for p in ("standard", "dark", "bright")
    ]
    assert per == [10, 10, 10] and sorted(t.im_id for t in tasks if t.scene_id == 1) == list(
        range(30)
    )
    with pytest.raises(TexrelError, match="not a multiple"):
        plan(
            GenerateConfig(str(SCENE), str(OBJECTS), "objects", 0, ("standard", "dark"), samples=3),
            [1],
        )


def test_write_then_read_round_trips(tmp_path):
    cell = load_cell(SCENE)
    objects = load_objects(OBJECTS)
    specs = [objects.get(1), objects.get(52)]
    renderer = create_renderer("raycast")
    shot = capture(cell, specs, "dark", renderer, np.random.default_rng(0))
    truth = shot.truth
    folder = tmp_path / "train" / "000007"
    write_sample(folder, 5, shot)
    assemble_scene(folder)
    sample = BopDataset(tmp_path, "train").read(7, 5)
    assert sample.capture.lighting == "dark"
    back = {v.name: v for v in sample.capture.views}
    for taken in shot.capture.views:
        # the lens effect is on: the dataset holds the calibration's coefficients
        # and the reader undoes them; rectified stereo views carry none
        unit = shot.units[taken.name]
        if unit.rectify is None:
            assert taken.metadata["dist_coeffs"] == unit.lens_estimate.tolist()
        else:
            assert "dist_coeffs" not in taken.metadata
        view, got = taken.undistorted(), back[taken.name]
        assert got.kind == view.kind and np.array_equal(got.rgb, view.rgb)
        assert np.allclose(got.camera.K, view.camera.K)
        assert np.allclose(got.camera.world_from_camera, view.camera.world_from_camera, atol=1e-9)
        if view.depth is None:
            assert got.depth is None
        else:
            assert np.array_equal(np.isnan(got.depth), np.isnan(view.depth))
            ok = np.isfinite(view.depth)
            assert np.abs(got.depth[ok] - view.depth[ok]).max() <= DEPTH_SCALE / 2000 + 1e-6
        mask = truth.masks[view.name]  # a rectified view is delivered undistorted
        if "dist_coeffs" in taken.metadata:
            mask = undistort(mask, view.camera.K, taken.metadata["dist_coeffs"], True)
        assert np.array_equal(sample.truth.masks[view.name], mask)
    # scene_gt is exact in the true camera frames; the world pose read back is
    # the first sensor's view of it through its calibration
    first = shot.units[sorted(back)[0]]
    seen = first.calibrated.world_from_camera @ first.true.camera_from_world
    for a, b in zip(sample.truth.objects, truth.objects, strict=True):
        assert a.obj_id == b.obj_id
        assert np.abs(a.world_from_object - seen @ b.world_from_object).max() < 1e-6
    assert np.allclose(sample.capture.checker.centres, shot.capture.checker.centres)
    stereo = BopDataset(tmp_path, "train").read(7, 5, ("stereo-left", "stereo-right"), False)
    assert {v.name for v in stereo.capture.views} == {
        v.name for v in shot.capture.views if v.kind != "rgbd"
    }
    assert stereo.truth.masks == {} and len(stereo.truth.objects) == len(truth.objects)


def test_a_worker_given_the_drivers_inputs_reads_no_file():
    # the driver's validated cell and objects make the same sample as the
    # files, with the files' paths gone
    gone = dataclasses.replace(TINY, scene="/nowhere/cell.toml", objects="/nowhere/objects.toml")
    task = plan(TINY, [4, 52])[0]
    given = Worker(gone, inputs=load_inputs(TINY)).make(task)
    read = Worker(TINY).make(task)
    for a, b in zip(given.capture.views, read.capture.views, strict=True):
        assert a.name == b.name and np.array_equal(a.rgb, b.rgb)
        if a.depth is None:
            assert b.depth is None
        else:
            assert np.array_equal(a.depth, b.depth, equal_nan=True)
    with pytest.raises(TexrelError, match=re.escape("/nowhere/cell.toml")):
        Worker(gone)


def test_files_do_not_depend_on_the_number_of_workers(reference, tmp_path):
    made = []
    generate(TINY, tmp_path / "two", workers=2, log=lambda _: None, on_sample=made.append)
    assert hashes(tmp_path / "two") == hashes(reference)
    assert len(made) == 4 and len({m.pid for m in made} - {os.getpid()}) == 2


def test_files_do_not_depend_on_the_recycling_of_workers(reference, tmp_path):
    made = []
    generate(
        TINY, tmp_path / "fresh", workers=2, recycle=1, log=lambda _: None, on_sample=made.append
    )
    assert hashes(tmp_path / "fresh") == hashes(reference)
    # recycled after every sample: four samples, four worker processes
    assert len({m.pid for m in made}) == 4 and os.getpid() not in {m.pid for m in made}


def test_recycled_workers_each_run_at_most_their_share():
    # eleven jobs on two workers retired after three: ProcessPoolExecutor's own
    # replacement of retired workers stalls here (CPython gh-115634)
    result = {}
    jobs = [(os.getpid, ())] * 11
    run = threading.Thread(
        target=lambda: result.update(pids=list(_recycled_pool(jobs, 2, 3))), daemon=True
    )
    run.start()
    run.join(120)
    assert not run.is_alive()
    per_process = Counter(result["pids"])
    assert sum(per_process.values()) == 11 and max(per_process.values()) <= 3


def test_workers_are_forked_from_a_server_that_has_imported_what_they_run_on():
    # each worker reports its parent: the fork server, not this process, with
    # open3d (the raycaster's, in PRELOAD) mapped before any job ran
    parents = set(_recycled_pool([(os.getppid, ())] * 2, 2, 1))
    assert len(parents) == 1 and os.getpid() not in parents
    (server,) = parents
    assert "open3d" in Path(f"/proc/{server}/maps").read_text()


def test_shards_merge_to_the_files_of_one_run(reference, tmp_path):
    shards = [tmp_path / f"shard{i}" for i in range(3)]
    for i, folder in enumerate(shards):
        counts = generate(TINY, folder, shard=(i, 3), log=lambda _: None)
        assert counts["samples"] == [2, 1, 1][i]
    # a shard holds its own samples only: every third of the plan
    entries = [sorted(p.name for p in f.glob("train/*/.samples/*.json")) for f in shards]
    assert [len(e) for e in entries] == [2, 1, 1]
    counts = merge_shards(shards[:2], tmp_path / "part")
    assert counts == {"samples": 3, "missing": 1, "scenes": 2}
    assert merge_shards(shards, tmp_path / "merged") == {"samples": 4, "missing": 0, "scenes": 2}
    assert hashes(tmp_path / "merged") == hashes(reference)
    other = tmp_path / "other"
    shutil.copytree(shards[2], other)
    manifest = json.loads((other / "manifest.json").read_text())
    manifest["config"]["seed"] = 4
    (other / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(TexrelError, match=f"{other}: a shard of another dataset"):
        merge_shards([shards[0], other], tmp_path / "refused")
    assert not (tmp_path / "refused").exists()


def test_a_node_with_other_inputs_is_named(tmp_path):
    hashes = {"scene": sha256(SCENE), "objects": sha256(OBJECTS)}
    _check_inputs(TINY, hashes, "node-a")  # the same files: nothing to say
    with pytest.raises(
        TexrelError, match=re.escape(f"node node-b: {OBJECTS}: differs from the driver")
    ):
        _check_inputs(TINY, {**hashes, "objects": "0" * 64}, "node-b")
    moved = GenerateConfig(**{**TINY.__dict__, "scene": str(tmp_path / "cell.toml")})
    with pytest.raises(TexrelError, match=r"node node-c: .*cell\.toml: missing"):
        _check_inputs(moved, hashes, "node-c")


def _descendants(pid: int) -> set[int]:
    parent = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        parent[int(stat.parent.name)] = int(fields[1])
    found, todo = set(), [pid]
    while todo:
        p = todo.pop()
        kids = {c for c, q in parent.items() if q == p} - found
        found |= kids
        todo.extend(kids)
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"


def test_a_killed_run_resumes_to_the_same_files(reference, tmp_path):
    out = tmp_path / "killed"
    cmd = [
        sys.executable,
        "-m",
        "texrel.cli",
        "generate",
        "--cell",
        str(SCENE),
        "--object-set",
        str(OBJECTS),
        "--object-ids",
        "4,52",
        "--samples",
        "2",
        "--lighting",
        "standard,dark",
        "--seed",
        "3",
        "--workers",
        "2",
        "--out",
        str(out),
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and not list(out.glob("train/*/.samples/*.json")):
        time.sleep(0.05)
    workers = _descendants(proc.pid)  # the fork server, its workers, the resource tracker
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    # the workers of a killed run leave too, their samples unfinished
    deadline = time.time() + 10
    while time.time() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.1)
    assert len(workers) >= 3 and not any(_alive(w) for w in workers)
    done = len(list(out.glob("train/*/.samples/*.json")))
    assert 1 <= done < 4
    counts = generate(TINY, out, workers=1, log=lambda _: None)
    assert counts["made"] == 4 - done
    assert hashes(out) == hashes(reference)


def test_other_arguments_are_refused_unless_overwrite(reference, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(reference, out)  # what generate(TINY, out) makes (see above)
    other = GenerateConfig(**{**TINY.__dict__, "seed": 4})
    with pytest.raises(TexrelError, match="other arguments"):
        generate(other, out, log=lambda _: None)
    assert generate(TINY, out, log=lambda _: None)["made"] == 0  # same arguments: nothing to do
    assert generate(other, out, overwrite=True, log=lambda _: None)["made"] == 4
    assert json.loads((out / "manifest.json").read_text())["config"]["seed"] == 4


def test_ray_on_two_nodes_without_a_shared_disk_gives_the_same_files(reference, tmp_path):
    cluster_utils = pytest.importorskip("ray.cluster_utils")
    # two nodes of one CPU, each staging in its own folder; the workers are never
    # told where the dataset is: their samples come back
    nodes = [tmp_path / f"node{i}" for i in range(2)]
    for folder in nodes:
        folder.mkdir()
    head, other = ({"num_cpus": 1, "env_vars": {"TMPDIR": str(f)}} for f in nodes)
    cluster = cluster_utils.Cluster(initialize_head=True, head_node_args=head)
    try:
        cluster.add_node(**other)
        cluster.wait_for_nodes()
        made = []
        out = tmp_path / "ray"
        generate(
            TINY,
            out,
            executor="ray",
            ray_address=cluster.address,
            log=lambda _: None,
            on_sample=made.append,
        )
    finally:
        cluster.shutdown()
    assert hashes(out) == hashes(reference)
    assert len({m.node for m in made}) == 2 and len(made) == 4
    assert all(not any(f.iterdir()) for f in nodes)  # no sample left behind on a node


def test_reader_names_bad_files(reference, tmp_path):
    data = tmp_path / "bad"
    shutil.copytree(reference, data)
    scene = data / "train" / "000004"
    (scene / "rgb_kinect2" / "000001.png").write_bytes(b"not a png")
    with pytest.raises(TexrelError, match=r"rgb_kinect2/000001\.png: not a readable image"):
        BopDataset(data, "train").read(4, 1)
    text = (scene / "scene_gt_stereo1_left.json").read_text()
    (scene / "scene_gt_stereo1_left.json").write_text(text[: len(text) // 2])
    with pytest.raises(TexrelError, match=r"scene_gt_stereo1_left\.json: not valid JSON"):
        BopDataset(data, "train").read(4, 0)
    other = data / "train" / "000052"
    (other / "scene_camera_kinect3.json").unlink()
    (other / "rgb_kinect3").rename(other / "rgb_kinect3_moved")
    for name in list(other.glob("scene_camera_*.json")):
        name.unlink()
    with pytest.raises(TexrelError, match=r"000052/scene_camera\.json: missing"):
        BopDataset(data, "train").read(52, 0)


def test_reader_reads_the_classic_single_sensor_layout(tmp_path):
    scene = tmp_path / "test" / "000001"
    rgb = np.zeros((48, 64, 3), np.uint8)
    rgb[..., 1] = 90
    depth = np.full((48, 64), 0.8, np.float32)
    mask = np.zeros((48, 64), np.uint8)
    mask[10:20, 10:30] = 255
    write_png(scene / "rgb" / "000000.png", rgb)
    write_depth(scene / "depth" / "000000.png", depth, 1.0)
    write_png(scene / "mask_visib" / "000000_000000.png", mask)
    K = [500.0, 0, 31.5, 0, 500.0, 23.5, 0, 0, 1]
    write_json(scene / "scene_camera.json", {"0": {"cam_K": K, "depth_scale": 1.0}})
    write_json(
        scene / "scene_gt.json",
        {
            "0": [
                {
                    "obj_id": 3,
                    "cam_R_m2c": np.eye(3).ravel().tolist(),
                    "cam_t_m2c": [10.0, 0.0, 800.0],
                }
            ]
        },
    )
    sample = BopDataset(tmp_path).read(1, 0)
    (view,) = sample.capture.views
    assert view.kind == "rgbd" and np.array_equal(view.rgb, rgb)
    assert np.allclose(view.depth, 0.8, atol=5e-4)
    assert sample.truth.objects[0].obj_id == 3
    assert np.allclose(sample.truth.objects[0].world_from_object[:3, 3], [0.01, 0, 0.8])
    assert (sample.truth.masks["camera"] == 1).sum() == 200
    assert cv2.imread(str(scene / "rgb" / "000000.png")) is not None


@pytest.mark.parametrize(
    "change, run, words",
    [
        ({"lighting": ("standard", "disco")}, {}, "unknown lighting ['disco']"),
        ({"subset": (1, 999)}, {}, "no objects with ids [999]"),
        ({"backend": "povray"}, {}, "unknown backend 'povray'"),
        ({"samples": 0}, {}, "samples must be >= 1, got 0"),
        ({}, {"workers": 0}, "workers must be an integer >= 1, got 0"),
        ({}, {"executor": "slurm"}, "executor must be one of ['local', 'ray']"),
        ({}, {"shard": (3, 3)}, "shard index must be below the shard count, got 3/3"),
        ({}, {"shard": (-1, 3)}, "shard index must be an integer >= 0, got -1"),
        ({}, {"shard": (0, 0)}, "shard count must be an integer >= 1, got 0"),
        ({}, {"recycle": 0}, "recycle must be an integer >= 1, got 0"),
        ({"effects_off": ("lens", "fog")}, {}, "unknown effects ['fog']"),
        ({"distractors": 2}, {}, "distractors must be >= 0 and on tables, got 2 on objects"),
        (
            {"kind": "tables", "tables": 1, "per_table": (2, 2), "layout": "heap"},
            {},
            "layout must be one of ['separated', 'touching', 'occluding', 'pile'], got 'heap'",
        ),
        (
            {"kind": "tables", "tables": 1, "per_table": (1, 2), "layout": "touching"},
            {},
            "a touching layout needs tables of at least 2 objects",
        ),
        (
            {"kind": "tables", "tables": 1, "distractors": -1},
            {},
            "distractors must be >= 0",
        ),
        (
            {"kind": "tables", "tables": 1, "subset": (), "distractors": 1},
            {},
            "has no objects outside the subset",
        ),
    ],
)
def test_generate_from_python_checks_its_inputs(tmp_path, change, run, words):
    config = dataclasses.replace(TINY, **change)
    with pytest.raises(TexrelError) as err:
        generate(config, tmp_path / "d", log=lambda _: None, **run)
    assert words in str(err.value) and "\n" not in str(err.value)
    assert not (tmp_path / "d").exists()


def _object_in_world_by_sensor(root: Path) -> dict[str, np.ndarray]:
    """Each sensor's view of the first object's world position: its calibrated
    camera (scene_camera) applied to the exact pose in its frame (scene_gt)."""
    sample = next(iter(BopDataset(root, "train")))
    folder = root / "train" / f"{sample.scene_id:06d}"
    out = {}
    for view in sample.capture.views:
        gt = json.loads((folder / f"scene_gt_{view.name}.json").read_text())["0"][0]
        t = view.camera.world_from_camera @ np.append(np.array(gt["cam_t_m2c"]) / 1000, 1)
        out[view.name] = t[:3]
    return out


def test_perfect_calibration_is_recorded_and_makes_the_sensors_agree(tmp_path):
    one = dataclasses.replace(TINY, samples=2, subset=(1,))
    generate(one, tmp_path / "real", log=lambda _: None)
    perfect = dataclasses.replace(one, effects_off=("calibration_error",))
    generate(perfect, tmp_path / "perfect", log=lambda _: None)
    manifest = json.loads((tmp_path / "perfect" / "manifest.json").read_text())
    assert manifest["config"]["effects_off"] == ["calibration_error"]
    for name, tol in (("perfect", (0.0, 1e-6)), ("real", (5e-4, 0.05))):
        where = np.array(list(_object_in_world_by_sensor(tmp_path / name).values()))
        spread = np.linalg.norm(where - where.mean(axis=0), axis=1).max()
        assert tol[0] <= spread <= tol[1], (name, spread)

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from texrel.cli import main
from texrel.defaults import UNKNOWN_CONFIDENCE, UNKNOWN_DISTANCE, UNKNOWN_HEIGHT

SCENE = Path(__file__).parents[1] / "scenes" / "workcell.toml"
OBJECTS = Path(__file__).parents[1] / "scenes" / "objects100.toml"


def run(*args):
    return subprocess.run(
        [sys.executable, "-m", "texrel.cli", *args], capture_output=True, text=True, timeout=120
    )


def test_check_cell_reports_a_usable_default_cell(capsys):
    assert main(["check-cell", "--cell", str(SCENE)]) == 0
    out = capsys.readouterr().out
    assert "cell usable: yes" in out and "workspace:" in out and "kinect3" in out
    # the units' misregistration, median/largest in mm, as sim.cell.check_cell reports it
    from sim.cell import check_cell
    from sim.config import load_cell

    apart = check_cell(load_cell(SCENE)).misregistration
    rows = {line.split()[0]: line.split()[-1] for line in out.splitlines()[2:11]}
    assert "apart (mm)" in out.splitlines()[1] and rows["kinect1"] == "0.0/0.0"
    mid, top = apart["kinect2"]
    assert rows["kinect2"] == f"{1000 * mid:.1f}/{1000 * top:.1f}" and 0 < mid
    # every unit within 3 mm of the first Kinect at the median (a calibrated
    # cell: published multi-sensor registrations leave 0.7-1.6 mm)
    assert max(m for m, _ in apart.values()) <= 0.003, apart
    # the calibration procedure's residuals, one line per camera, pair and Kinect
    assert "calibration: procedure, 35 board poses (8 on the table register the units)" in out
    fit = check_cell(load_cell(SCENE)).calibration.cameras["stereo2_left"]
    assert (
        f"stereo2_left    {fit['views']:>3} views, reprojection RMS {fit['rms_px']:.2f} px" in out
    )
    assert "stereo3" in out and "depth z = " in out


def test_check_cell_exits_1_on_an_unusable_cell(tmp_path, capsys):
    path = tmp_path / "cell.toml"
    text = SCENE.read_text().replace('method = "procedure"', 'method = "spread"')  # no procedure
    path.write_text(text.replace("position = [0.0, -0.44]", "position = [0.0, 0.0]"))
    assert main(["check-cell", "--cell", str(path)]) == 1
    assert "overlaps the workspace" in capsys.readouterr().out


def test_a_bad_file_gives_one_line_and_exit_2(tmp_path):
    path = tmp_path / "cell.toml"
    path.write_text(SCENE.read_text().replace("fx = 580.0", "fx = 0.0", 1))
    result = run("check-cell", "--cell", str(path))
    assert result.returncode == 2
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr
    assert f"{path}: heads[0].kinect.fx: must be > 0, got 0.0" in lines[0]


def test_threads_beyond_the_cpus_give_one_line_and_exit_2(tmp_path):
    cpus = len(os.sched_getaffinity(0))
    result = run(
        "--threads",
        str(cpus + 1),
        "train",
        "--data",
        str(tmp_path),
        "--out",
        str(tmp_path / "m.npz"),
    )
    assert result.returncode == 2 and result.stdout == ""
    assert result.stderr.strip() == (
        f"texrel train: error: threads {cpus + 1}: must be 1 to {cpus}, the CPUs of this process"
    )
    assert not (tmp_path / "m.npz").exists()


@pytest.mark.parametrize("args", [["--help"], ["check-cell", "--help"]])
def test_help(args):
    result = run(*args)
    assert result.returncode == 0 and "usage: texrel" in result.stdout


def test_objects_list_shows_the_hundred_objects(capsys):
    assert main(["objects", "list", "--object-set", str(OBJECTS)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[-1] == "100 objects" and len(out) == 102
    assert main(["objects", "list", "--object-set", str(OBJECTS), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    # the rows are the file's objects, in its order, read here with tomllib
    import tomllib

    declared = tomllib.loads(OBJECTS.read_text())["objects"]
    assert [r["id"] for r in rows] == [o["id"] for o in declared] == list(range(1, 101))
    assert [r["name"] for r in rows] == [o["name"] for o in declared]
    red = rows[0]  # the red block: a box of 80 x 60 x 40 mm, its colour as written
    assert red["size_mm"] == pytest.approx([80, 60, 40], abs=0.01)
    assert red["diameter_mm"] == pytest.approx(np.linalg.norm([80, 60, 40]), abs=0.01)
    assert red["colour"] == "#b8262b" and red["symmetry"] == "discrete"
    for r in rows:  # a diameter spans the largest extent and at most the box diagonal
        assert max(r["size_mm"]) - 0.01 <= r["diameter_mm"] <= np.linalg.norm(r["size_mm"]) + 0.01


def test_objects_list_bad_file_exits_2(tmp_path):
    path = tmp_path / "set.toml"
    path.write_text(
        '[set]\nname = "x"\n[[objects]]\nid = 1\nname = "a"\nmesh = "none.obj"\n'
        'scale = 1.0\ncolour = "#ffffff"\n'
    )
    result = run("objects", "list", "--object-set", str(path))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.strip().splitlines() == [
        f"texrel objects: error: {path}: objects[0].mesh: file not found: 'none.obj' "
        f"(looked at '{tmp_path / 'none.obj'}')"
    ]


def test_objects_export_writes_bop_models(tmp_path):
    from sim.objects import build_mesh, load_objects
    from texrel.bop import read_model_ply

    assert main(["objects", "export", "--object-set", str(OBJECTS), "--out", str(tmp_path)]) == 0
    models = tmp_path / "models"
    info = json.loads((models / "models_info.json").read_text())
    assert sorted(map(int, info)) == list(range(1, 101))
    assert len(list(models.glob("obj_*.ply"))) == 100
    # the models declare their near-infrared reflectance: the three IR-black ones
    from sim.defaults import IR_REFLECTANCE

    black = {int(k): e["ir_reflectance"] for k, e in info.items() if e["ir_reflectance"] < 0.2}
    assert black == {
        10: IR_REFLECTANCE["carbon_black"],
        25: IR_REFLECTANCE["carbon_black"],
        36: IR_REFLECTANCE["rubber"],
    }
    duck = load_objects(OBJECTS).get(70)
    ply = read_model_ply(models / "obj_000070.ply")
    mesh = build_mesh(duck)
    assert np.allclose(ply.pts, mesh.vertices[mesh.faces].reshape(-1, 3), atol=1e-4)
    assert np.all(ply.colors == [253, 170, 72])  # the duck's plain #fdaa48
    assert "symmetries_continuous" in info["4"] and "symmetries_discrete" in info["1"]


def test_objects_export_to_an_unwritable_folder_exits_2(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    result = run("objects", "export", "--object-set", str(OBJECTS), "--out", str(blocker))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_render_writes_bop_files_and_a_preview(tmp_path, capsys):
    import cv2

    from sim.config import load_cell
    from texrel.bop import read_depth

    out = tmp_path / "r"
    args = [
        "render",
        "--cell",
        str(SCENE),
        "--object-set",
        str(OBJECTS),
        "--object",
        "1",
        "--object",
        "4",
        "--seed",
        "3",
        "--out",
        str(out),
    ]
    assert main(args) == 0
    folder = out / "test" / "000000"
    cell = load_cell(SCENE)
    for cam in cell.cameras():
        s = cam.name
        rgb = cv2.imread(str(folder / f"rgb_{s}" / "000000.png"))
        assert rgb.shape == (cam.height, cam.width, 3)
        depth = read_depth(folder / f"depth_gt_{s}" / "000000.png")
        kinect = (
            read_depth(folder / f"depth_{s}" / "000000.png") if s.startswith("kinect") else None
        )
        assert (folder / f"depth_{s}").exists() == s.startswith("kinect")
        if kinect is not None:  # noisy, with holes, close to the truth where valid
            both = np.isfinite(kinect) & np.isfinite(depth)
            assert 0.5 < both.mean() and np.median(np.abs(kinect - depth)[both]) < 0.005
        gt = json.loads((folder / f"scene_gt_{s}.json").read_text())["0"]
        info = json.loads((folder / f"scene_gt_info_{s}.json").read_text())["0"]
        assert [g["obj_id"] for g in gt] == [1, 4] and len(info) == 2
        for k, g in enumerate(gt):
            mask = cv2.imread(str(folder / f"mask_visib_{s}" / f"000000_{k:06d}.png"), 0) > 0
            assert mask.sum() == info[k]["px_count_visib"] > 0
            # the object's centre, put in the camera by scene_gt, lies on its mask
            t = np.array(g["cam_t_m2c"]) / 1000
            uv = cam.K @ t / t[2]
            u, v = np.rint(uv[:2]).astype(int)
            assert mask[v - 3 : v + 4, u - 3 : u + 4].any()
            assert np.nanmin(depth[mask]) < t[2] < np.nanmax(depth[mask]) + 0.06
    assert (out / "models" / "obj_000001.ply").exists() and (out / "preview.png").exists()
    assert not list(out.glob(".staging-*"))


@pytest.mark.parametrize(
    "extra, words",
    [
        (["--object", "999"], "no object with id 999"),
        (["--object", "1", "--lighting", "disco"], "unknown lighting ['disco']"),
    ],
)
def test_render_bad_arguments_exit_2(tmp_path, extra, words):
    result = run("render", "--out", str(tmp_path / "r"), *extra)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and words in result.stderr
    assert not (tmp_path / "r").exists()


def test_render_to_an_unwritable_folder_exits_2(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    result = run("render", "--object", "1", "--out", str(blocker / "sub"))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "extra, words",
    [
        (["--lighting", "standard,disco"], "unknown lighting ['disco']"),
        (["--object-ids", "999"], "no objects with ids [999]"),
        (["--samples", "4"], "not a multiple of the 3 presets"),
    ],
)
def test_generate_bad_arguments_exit_2(tmp_path, extra, words):
    result = run("generate", "--out", str(tmp_path / "d"), "--object-ids", "1", *extra)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert words in result.stderr.strip().splitlines()[-1]
    assert not (tmp_path / "d").exists()


def test_merge_shards_of_no_dataset_exits_2_and_writes_nothing(tmp_path):
    (tmp_path / "s").mkdir()
    result = run("merge-shards", str(tmp_path / "s"), "--out", str(tmp_path / "m"))
    assert result.returncode == 2 and result.stdout == ""
    assert (
        result.stderr.strip()
        == f"texrel merge-shards: error: {tmp_path / 's' / 'manifest.json'}: missing"
    )
    assert not (tmp_path / "m").exists()


def test_generate_refuses_a_foreign_folder(tmp_path):
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "notes.txt").write_text("mine")
    result = run("generate", "--out", str(tmp_path / "d"), "--object-ids", "1", "--samples", "3")
    assert result.returncode == 2 and "not empty and not a texrel dataset" in result.stderr
    assert (tmp_path / "d" / "notes.txt").read_text() == "mine"


@pytest.mark.parametrize("verb", ["generate", "generate-tables"])
def test_generate_help(verb):
    result = run(verb, "--help")
    assert result.returncode == 0 and "--workers" in result.stdout


def test_train_evaluate_recognize(tmp_path, capsys):
    data, model, results = tmp_path / "d", tmp_path / "m.npz", tmp_path / "r.json"
    assert (
        main(
            [
                "generate",
                "--cell",
                str(SCENE),
                "--object-set",
                str(OBJECTS),
                "--object-ids",
                "1,4",
                "--samples",
                "4",
                "--lighting",
                "standard,bright",
                "--seed",
                "2",
                "--out",
                str(data),
            ]
        )
        == 0
    )
    assert (
        main(
            [
                "train",
                "--data",
                str(data),
                "--out",
                str(model),
                "--lighting",
                "standard",
                "--seed",
                "1",
            ]
        )
        == 0
    )
    assert "trained on 4 samples of 2 objects" in capsys.readouterr().out
    one = tmp_path / "one.npz"
    argv = ["train", "--data", str(data), "--out", str(one), "--lighting", "standard"]
    assert main([*argv, "--object-ids", "4"]) == 0
    assert "trained on 2 samples of 1 objects" in capsys.readouterr().out
    assert (
        main(
            [
                "evaluate",
                "--data",
                str(data),
                "--model",
                str(model),
                "--lighting",
                "bright",
                "--out",
                str(results),
            ]
        )
        == 0
    )
    scores = json.loads(results.read_text())
    # the accuracy is the trace mean of the row-normalised confusion matrix
    # (paper §IV), and the matrix counts the model's own answers on the
    # bright samples, recomputed here through the library
    from texrel.dataset import BopDataset
    from texrel.recognize import load_model
    from texrel.training import extract_features

    trained = load_model(model)
    feats = extract_features(BopDataset(data, "train"), trained.settings, {"bright"})
    found = ~np.isnan(feats["X"]).any(axis=1)
    answers = np.zeros(len(found), int)  # 0: no object found
    answers[found] = trained.classes[np.argmax(trained.votes(feats["X"][found]), axis=1)]
    labels = [int(c) for c in scores["labels"]]
    expected = np.zeros((len(labels), len(labels)), int)
    for truth, answer in zip(feats["y"], answers, strict=True):
        expected[labels.index(int(truth)), labels.index(int(answer))] += 1
    assert scores["samples"] == 4 and np.array(scores["confusion"]).tolist() == expected.tolist()
    rows = expected.sum(axis=1)
    per_class = np.diag(expected)[rows > 0] / rows[rows > 0]
    assert scores["accuracy"] == pytest.approx(per_class.mean())
    capsys.readouterr()
    assert (
        main(
            [
                "recognize",
                "--data",
                str(data),
                "--scene-id",
                "4",
                "--image",
                "0",
                "--model",
                str(model),
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    # the line says what the library answers for that capture
    answer = trained.recognise(BopDataset(data, "train").read(4, 0).capture)
    if answer.obj_id is None:
        assert out == f"unknown (confidence {answer.confidence:.2f})\n"
    else:
        cands = ", ".join(f"{o} ({c:.2f})" for o, c in answer.candidates)
        assert (
            out
            == f"object {answer.obj_id} confidence {answer.confidence:.2f}; candidates: {cands}\n"
        )
    tables, posed = tmp_path / "t", tmp_path / "p"
    args = ["--object-ids", "1,4", "--per-table", "2-2", "--seed", "3"]
    assert main(["generate-tables", "--tables", "1", "--out", str(tables), *args]) == 0
    capsys.readouterr()
    assert main(["pose", "--data", str(tables), "--model", str(model), "--out", str(posed)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert set(summary) >= {"recognition_accuracy", "recall", "median_seconds_per_object"}
    metrics = json.loads((posed / "metrics.json").read_text())
    assert metrics["images"] == 1 and metrics["clusters"] == 2 and metrics["source"] == "training"
    lines = (posed / "results.csv").read_text().splitlines()
    assert lines[0] == "scene_id,im_id,obj_id,score,R,t,time"
    for line in lines[1:]:
        fields = line.split(",")
        R = np.array(fields[4].split(), float).reshape(3, 3)
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-6) and len(fields[5].split()) == 3
    assert len(list((posed / "overlays").glob("*.png"))) == 1
    instances = json.loads((posed / "instances.json").read_text())
    info = {
        sensor: json.loads(path.read_text())["0"]
        for path in (tables / "test" / "000000").glob("scene_gt_info_kinect*.json")
        for sensor in [path.stem.removeprefix("scene_gt_info_")]
    }
    assert sorted(i["obj_id"] for i in instances) == sorted(
        g["obj_id"]
        for g in json.loads(next((tables / "test" / "000000").glob("scene_gt_*.json")).read_text())[
            "0"
        ]
    )
    # results.csv holds the clusters the open-set rule keeps, and no other
    assert metrics["false_clusters"] == 0
    assert len(lines) - 1 == sum(i["clustered"] and i["known"] for i in instances)
    for i in instances:  # the smallest visible fraction over the Kinects, BOP's scene_gt_info
        want = min(v[i["instance"] - 1]["visib_fract"] for v in info.values())
        assert i["visib_fract"] == pytest.approx(want) and i["trained"]
        if i["clustered"]:  # the open-set verdict follows from what it weighed
            weighed = (
                i["confidence"] >= UNKNOWN_CONFIDENCE
                and i["novelty"] is not None
                and i["novelty"] <= UNKNOWN_DISTANCE
                and (i["height_error"] is None or i["height_error"] <= UNKNOWN_HEIGHT)
            )
            assert i["known"] == weighed
    whole = [i for i in instances if i["trained"] and i["segmented"] and i["clustered"]]
    right = [not i["known"] for i in whole if i["recognised"]]
    assert metrics["right_flagged"] == (pytest.approx(np.mean(right)) if right else None)
    rob = tmp_path / "rob"
    capsys.readouterr()
    assert (
        main(
            [
                "experiment",
                "robustness",
                "--data",
                str(tables),
                "--model",
                str(model),
                "--out",
                str(rob),
            ]
        )
        == 0
    )
    report = json.loads((rob / "robustness.json").read_text())
    assert report["methods"] == ["euclidean", "regions"] and list(report["groups"]) == ["t"]
    for method in report["methods"]:
        figures = report["groups"]["t"][method]
        seg = json.loads((rob / "t" / method / "metrics.json").read_text())["segmentation"]
        assert figures["segmentation"] == seg and seg["method"] == method
        assert figures["pose_recall"]["n"] == 2 and figures["instances"] == 2
        assert sum(b["recognised"]["n"] for b in report["visible"][method].values()) == 2
    assert (rob / "robustness.png").stat().st_size > 0
    assert "| t | regions |" in (rob / "robustness.md").read_text()
    result = run(
        "pose", "--data", str(tables), "--model", str(tmp_path / "none.npz"), "--out", str(posed)
    )
    assert result.returncode == 2 and "none.npz: missing" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_train_bad_arguments_exit_2(tmp_path):
    result = run("train", "--data", str(tmp_path / "none"), "--out", str(tmp_path / "m.npz"))
    assert result.returncode == 2 and "missing split folder" in result.stderr
    result = run(
        "evaluate",
        "--data",
        str(tmp_path),
        "--model",
        str(tmp_path / "m.npz"),
        "--out",
        str(tmp_path / "r.json"),
    )
    assert result.returncode == 2 and "m.npz: missing" in result.stderr


@pytest.mark.parametrize(
    "verb, extra, words",
    [
        ("paper", ["--validation", "VALIDATION"], "validation.json: not valid JSON"),
        ("paper", ["--validation", "MISSING"], "none.json: missing"),
    ],
)
def test_experiment_bad_arguments_exit_2_and_write_nothing(tmp_path, verb, extra, words):
    (tmp_path / "d" / "train").mkdir(parents=True)
    (tmp_path / "validation.json").write_text("{not json")
    names = {
        "VALIDATION": str(tmp_path / "validation.json"),
        "MISSING": str(tmp_path / "none.json"),
    }
    extra = [names.get(e, e) for e in extra]
    out = tmp_path / "report"
    result = run("experiment", verb, "--data", str(tmp_path / "d"), "--out", str(out), *extra)
    assert result.returncode == 2 and result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], result.stderr
    assert not out.exists()

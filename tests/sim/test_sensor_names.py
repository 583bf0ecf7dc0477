"""Sensors on demand: ``--sensors`` keeps some of the cell's units and
changes no byte of what they deliver."""

import json
from pathlib import Path

import numpy as np
import pytest

from sim.cell import capture
from sim.generate.plan import GenerateConfig
from sim.generate.run import generate
from sim.sensor_names import check_sensors, kept_cameras, sensor_names
from texrel.cli import main
from texrel.dataset import BopDataset
from texrel.errors import TexrelError

ROOT = Path(__file__).parents[2]
SCENE, OBJECTS = ROOT / "scenes" / "workcell.toml", ROOT / "scenes" / "objects100.toml"
SENSORS = ["kinect1", "stereo1", "kinect2", "stereo2", "kinect3", "stereo3"]
ARGS = ["--cell", str(SCENE), "--object-set", str(OBJECTS), "--object-ids", "4"]
ARGS += ["--samples", "1", "--lighting", "standard", "--seed", "3"]


def files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def of(found: dict[str, bytes], camera: str) -> dict[str, bytes]:
    """The files of one camera: its images, masks and scene JSON files."""
    return {k: v for k, v in found.items() if k.endswith(f"_{camera}.json") or f"_{camera}/" in k}


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """The same tiny set with every sensor, the Kinects only and two units."""
    root = tmp_path_factory.mktemp("sensors")
    for name, extra in (
        ("all", []),
        ("kinects", ["--sensors", "kinect1,kinect2,kinect3"]),
        ("two", ["--sensors", "stereo1, kinect2"]),
    ):
        assert main(["generate", *ARGS, "--out", str(root / name), *extra]) == 0
    return root


def test_a_sensor_is_a_kinect_or_a_stereo_pair(cell):
    names = sensor_names(cell)
    assert list(names) == SENSORS
    assert names["kinect2"] == ("kinect2",)
    assert names["stereo2"] == ("stereo2_left", "stereo2_right")
    assert check_sensors(cell, ["stereo3", "kinect1"]) == ("kinect1", "stereo3")  # cell order
    assert check_sensors(cell, None) is None and check_sensors(cell, SENSORS[::-1]) is None
    assert kept_cameras(cell, ["stereo1"]) == ("stereo1_left", "stereo1_right")
    assert kept_cameras(cell) == tuple(c.name for c in cell.cameras())


@pytest.mark.parametrize(
    "names, words",
    [
        (["kinect9"], "unknown sensors ['kinect9']"),
        (["stereo1_left"], "unknown sensors ['stereo1_left']"),  # a camera, not a unit
        ([], "bad sensor list []"),
        (["kinect1", "kinect1"], "bad sensor list ['kinect1', 'kinect1']"),
    ],
)
def test_a_bad_choice_names_the_value_and_the_cells_sensors(cell, names, words):
    with pytest.raises(TexrelError) as err:
        check_sensors(cell, names)
    assert words in str(err.value) and str(SENSORS) in str(err.value)


def test_capture_refuses_an_unknown_sensor_before_any_work(cell, objects):
    with pytest.raises(TexrelError, match=r"unknown sensors \['kinect9'\]"):
        capture(
            cell, [objects.get(4)], "standard", None, np.random.default_rng(0), sensors=["kinect9"]
        )


def test_kept_sensors_deliver_the_same_bytes_and_the_others_nothing(made):
    full, kinects, two = (files(made / n / "train") for n in ("all", "kinects", "two"))
    stereo = [f"{p}_{s}" for p in ("stereo1", "stereo2", "stereo3") for s in ("left", "right")]
    for camera in ("kinect1", "kinect2", "kinect3"):
        assert of(full, camera) and of(kinects, camera) == of(full, camera), camera
    assert not any(of(kinects, camera) for camera in stereo)
    # a Kinect kept alone is still disturbed by the other Kinects' projectors
    kept = {"kinect2", "stereo1_left", "stereo1_right"}
    for camera in ("kinect1", "kinect2", "kinect3", *stereo):
        if camera in kept:
            assert of(two, camera) == of(full, camera), camera
        else:
            assert not of(two, camera), camera
    # the scene's other files (the checker's pose) are the same too
    rest = {k: v for k, v in full.items() if "scene_checker" in k}
    assert rest and all(two[k] == v for k, v in rest.items())
    sample = BopDataset(made / "kinects", "train").read(4, 0)
    assert [v.kind for v in sample.capture.views] == ["rgbd"] * 3
    assert sample.capture.stereo_pairs() == {}


def test_the_manifest_and_dataset_info_record_the_choice(made, capsys):
    for name, chosen in (("all", None), ("kinects", SENSORS[::2]), ("two", ["stereo1", "kinect2"])):
        manifest = json.loads((made / name / "manifest.json").read_text())
        info = json.loads((made / name / "dataset_info.json").read_text())
        # every sensor: no key, the manifest of a dataset made before the choice
        assert manifest["config"].get("sensors") == chosen, name
        assert info["design"].get("sensors") == chosen
        assert info["made_by"]["config"].get("sensors") == chosen
    # the same choice in another order is the same dataset; another choice is refused
    again = ["generate", *ARGS, "--out", str(made / "two")]
    assert main([*again, "--sensors", "kinect2,stereo1"]) == 0
    assert "(0 made now)" in capsys.readouterr().out
    assert main([*again, "--sensors", "kinect2"]) == 2
    assert "made with other arguments" in capsys.readouterr().err
    # naming every sensor is the default
    every = ["--sensors", ",".join(SENSORS)]
    assert main(["generate", *ARGS, "--out", str(made / "all"), *every]) == 0
    assert "(0 made now)" in capsys.readouterr().out


@pytest.mark.parametrize(
    "value, words",
    [
        ("kinect1,kinect9", "unknown sensors ['kinect9']"),
        ("", "bad sensor list []"),
        (" , ", "bad sensor list []"),
    ],
)
def test_bad_sensors_exit_2_on_one_line_and_write_nothing(tmp_path, capsys, value, words):
    out = tmp_path / "d"
    assert main(["generate", *ARGS, "--out", str(out), "--sensors", value]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and captured.out == ""
    assert lines[0].startswith("texrel generate: error: ") and words in lines[0]
    assert str(SENSORS) in lines[0]
    assert not out.exists()
    config = GenerateConfig(
        str(SCENE), str(OBJECTS), "objects", 0, ("standard",), samples=1, sensors=("kinect9",)
    )
    with pytest.raises(TexrelError, match="the cell 'workcell' has the sensors"):
        generate(config, out)
    assert not out.exists()


def test_generate_tables_takes_the_choice_too(tmp_path, capsys):
    out = tmp_path / "t"
    args = ["generate-tables", *ARGS[:4], "--tables", "1", "--per-table", "1", "--out", str(out)]
    assert main([*args, "--sensors", "kinect9"]) == 2
    assert "unknown sensors ['kinect9']" in capsys.readouterr().err and not out.exists()

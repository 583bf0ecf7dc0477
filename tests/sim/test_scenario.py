"""Scenario files (sim.scenario), given spots in the placement, and the
Workcell's tables (sim.workcell)."""

import math

import numpy as np
import pytest

from sim.cell import workspace
from sim.placement.geometry import footprint
from sim.placement.layouts import place_table
from sim.placement.physics import Placer
from sim.scenario import load_scenario
from sim.workcell import SCENES, Workcell
from texrel.camera import transform_points
from texrel.errors import ConfigError, TexrelError

GOOD = """
[scenario]
lighting = "dark"
seed = 4

[sensors]
off = ["kinect2"]

[[objects]]
id = 70
position = [0.05, -0.03]
yaw_deg = 90.0

[[objects]]
id = 1
"""


def _write(tmp_path, text, name="table.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_the_shipped_scenarios_load(cell, objects):
    for path in sorted((SCENES / "tables").glob("*.toml")):
        s = load_scenario(path, cell, objects)
        assert s.lighting in cell.lighting and len(s.obj_ids) == len(s.at) >= 1
    s = load_scenario(SCENES / "tables" / "dark_pair.toml", cell, objects)
    assert s.off == ("kinect3",) and s.vibrating == ("kinect1", "kinect2")


def test_a_scenario_reads_its_values(tmp_path, cell, objects):
    s = load_scenario(_write(tmp_path, GOOD), cell, objects)
    assert s.name == "table" and s.obj_ids == (70, 1) and s.seed == 4
    assert s.at[0] == pytest.approx((0.05, -0.03, math.pi / 2)) and s.at[1] is None
    assert s.off == ("kinect2",) and s.vibrating is None
    assert (s.layout, s.backend) == ("separated", "raycast")


@pytest.mark.parametrize(
    "old, new, key, message",
    [
        ('lighting = "dark"', 'lighting = "disco"', "scenario.lighting", "must be one of"),
        ("seed = 4", "seed = -1", "scenario.seed", "must be >= 0"),
        ("seed = 4", 'seed = 4\nlayout = "heap"', "scenario.layout", "must be one of"),
        ('off = ["kinect2"]', 'off = ["kinect9"]', "sensors.off", "unknown Kinects ['kinect9']"),
        ("id = 70", "id = 999", "objects[0].id", "object 999 is not in"),
        ("position = [0.05, -0.03]\n", "", "objects[0].yaw_deg", "needs a position"),
        ("id = 1", "id = 1\ncolour = 'red'", "objects[1].colour", "unknown key"),
        ("position = [0.05, -0.03]", "position = [0.05]", "objects[0].position", "list of 2"),
        (
            "seed = 4",
            'seed = 4\nlayout = "touching"',
            "objects[0].position",
            "only in a separated layout",
        ),
    ],
)
def test_a_bad_scenario_is_one_error_naming_file_and_key(
    tmp_path, cell, objects, old, new, key, message
):
    assert old in GOOD
    path = _write(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(ConfigError) as err:
        load_scenario(path, cell, objects)
    assert err.value.key == key and message in err.value.message
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_given_spots_are_kept_and_checked(cell, objects):
    ws = workspace(cell)
    duck, block = objects.get(70), objects.get(1)
    with Placer() as placer:
        spot = (0.05, -0.03, 0.7)
        poses, rests = place_table(
            placer, [duck, block], ws, np.random.default_rng(2), at=[spot, None]
        )
        hull = placer.hull(duck)
        centre = footprint(transform_points(poses[0], hull)).mean(axis=0)
        rested = footprint(transform_points(rests[0].world_from_object, hull)).mean(axis=0)
        # the rest moved to the spot and turned by yaw about z: its footprint's
        # vertex mean moves the same way
        c, s = math.cos(spot[2]), math.sin(spot[2])
        assert centre == pytest.approx(np.array([[c, -s], [s, c]]) @ rested + spot[:2], abs=1e-9)
        assert poses[0][2, 3] == pytest.approx(rests[0].world_from_object[2, 3])
        with pytest.raises(TexrelError, match=r"object 70 \(.*\) at \(\+5\.000, \+0\.000\) m: .*"):
            place_table(placer, [duck], ws, np.random.default_rng(2), at=[(5.0, 0.0, 0.0)])
        with pytest.raises(TexrelError, match="closer than 20 mm to object 70"):
            place_table(
                placer, [duck, block], ws, np.random.default_rng(2),
                at=[(0.0, 0.0, 0.0), (0.01, 0.0, 0.0)],
            )  # fmt: skip
        with pytest.raises(TexrelError, match="1 spots given for 2 objects"):
            place_table(placer, [duck, block], ws, np.random.default_rng(2), at=[None])


def test_a_scenario_switches_a_kinect_off(tmp_path):
    with Workcell(SCENES / "workcell.toml", SCENES / "objects100.toml", SCENES / "tables") as wc:
        table = wc.scenario("dark_pair")
        capture, truth = table
        assert [o.obj_id for o in truth.objects] == [4, 70]
        assert np.isnan(capture.view("kinect3").depth).all()  # no projector: no depth
        for name in ("kinect1", "kinect2"):
            assert np.isfinite(capture.view(name).depth).mean() > 0.5
        assert sorted(table.models) == [4, 70]
        assert wc.scenario("dark_pair") is table and (wc.rendered, wc.from_memory) == (1, 1)
        with pytest.raises(TexrelError, match=r"no scenario 'nowhere'.*scenarios: \["):
            wc.scenario("nowhere")
        with pytest.raises(TexrelError, match="seed must be an integer >= 0, got -2"):
            wc.capture([70], seed=-2)
        with pytest.raises(TexrelError, match="no object with id 999"):
            wc.capture([999])
        with pytest.raises(TexrelError, match="layout must be one of"):
            wc.table([70], layout="heap")
        with pytest.raises(TexrelError, match="unknown Kinects"):
            wc.table([70], off=["kinect7"])
        with pytest.raises(TexrelError, match="objects is empty"):
            wc.train([])

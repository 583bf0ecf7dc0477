import itertools
import re
from pathlib import Path

import numpy as np
import pytest

from sim.config import load_cell
from texrel.errors import ConfigError

SCENE = Path(__file__).parents[2] / "scenes" / "workcell.toml"
TEXT = SCENE.read_text()


def load_edited(tmp_path, old, new, count=1):
    assert TEXT.count(old) >= count, old
    path = tmp_path / "cell.toml"
    path.write_text(TEXT.replace(old, new, count))
    return load_cell(path), path


def error_of(tmp_path, old, new, count=1) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        load_edited(tmp_path, old, new, count)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(str(tmp_path / "cell.toml"))
    return info.value


def test_the_default_cell_loads():
    spec = load_cell(SCENE)
    assert spec.name == "workcell" and len(spec.heads) == 3
    names = [c.name for c in spec.cameras()]
    assert names == [
        f"{s}{i}{side}"
        for i in (1, 2, 3)
        for s, side in (("kinect", ""), ("stereo", "_left"), ("stereo", "_right"))
    ]
    assert set(spec.lighting) == {"standard", "dark", "bright"}


def test_the_default_cell_matches_the_paper_set_up():
    spec = load_cell(SCENE)
    for head in spec.heads:
        k = head.kinect.intrinsics
        assert (k.width, k.height) == (640, 480) and 560 <= k.fx <= 600 and 560 <= k.fy <= 600
        assert head.kinect.projector_baseline == pytest.approx(0.075)
    for cam in spec.cameras():
        assert 0.8 <= np.linalg.norm(cam.centre) <= 1.3
        assert 30.0 <= np.degrees(np.arcsin(-cam.axis[2])) <= 60.0
    # near-equilateral triangle of heads
    pos = np.array([h.position for h in spec.heads])
    sides = [np.linalg.norm(a - b) for a, b in itertools.combinations(pos, 2)]
    assert max(sides) / min(sides) < 1.15
    # left and right stereo cameras share an orientation and sit a baseline apart
    for head in spec.heads:
        _, left, right = head.cameras()
        assert np.allclose(left.world_from_camera[:3, :3], right.world_from_camera[:3, :3])
        assert np.linalg.norm(right.centre - left.centre) == pytest.approx(head.stereo.baseline)
        assert (right.centre - left.centre) @ left.world_from_camera[:3, 0] > 0
    g = spec.checker.geometry()
    assert g.board_size == (0.279, 0.216)


def test_lighting_presets_differ_in_intensity_spectrum_and_direction():
    presets = load_cell(SCENE).lighting
    temps = {n: p.lights[0].spectrum for n, p in presets.items()}
    # radiant intensity (W/sr): an area light's radiance times its area
    power = {
        n: sum(lt.intensity * (lt.size**2 if lt.kind == "area" else 1.0) for lt in p.lights)
        for n, p in presets.items()
    }
    dirs = {
        n: np.asarray(p.lights[0].position) / np.linalg.norm(p.lights[0].position)
        for n, p in presets.items()
    }
    assert len(set(temps.values())) == 3
    assert temps["standard"].startswith(("FL", "LED"))  # a hall's light
    assert power["dark"] < power["standard"] < power["bright"]
    for a, b in itertools.combinations(dirs, 2):
        assert np.degrees(np.arccos(np.clip(dirs[a] @ dirs[b], -1, 1))) > 10


@pytest.mark.parametrize(
    "old, new, key, value",
    [
        # unknown key
        ('[cell]\nname = "workcell"', '[cell]\nname = "workcell"\ncolor = 1', "cell.color", "1"),
        (
            "vibration = true",
            "vibration = true\nvibrate = false",
            "heads[0].kinect.vibrate",
            "False",
        ),
        # missing key
        ("reach = 0.8", "", "robot.reach", "missing key"),
        ("baseline = 0.12\n", "", "heads[0].stereo.baseline", "missing key"),
        # wrong type
        ("fx = 580.0", 'fx = "580"', "heads[0].kinect.fx", "'580'"),
        ("vibration = true", "vibration = 1", "heads[0].kinect.vibration", "1"),
        ("size = [1.6, 1.4]", "size = 1.6", "table.size", "1.6"),
        ('colour = "#8c8c84"', 'colour = "grey"', "table.colour", "'grey'"),
        ("width = 640", "width = 640.0", "heads[0].kinect.width", "640.0"),
        # out of range
        ("fx = 580.0", "fx = -5.0", "heads[0].kinect.fx", "-5.0"),
        ("z_range = [0.5, 4.0]", "z_range = [4.0, 0.5]", "heads[0].kinect.z_range", "[4.0, 0.5]"),
        (
            "temperature = 2900.0 }",
            "temperature = 200.0 }",
            "lighting.dark.ambient.temperature",
            "200.0",
        ),
        (
            'spectrum = "FL11" }',
            'spectrum = "FL99" }',
            "lighting.standard.ambient.spectrum",
            "'FL99'",
        ),
        (
            'spectrum = "D65" }',
            'spectrum = "D65", temperature = 5000.0 }',
            "lighting.bright.ambient.spectrum",
            "either spectrum or temperature",
        ),
        ('model = "spectral"', 'model = "xyz"', "colour.model", "'xyz'"),
        (
            'white_balance_light = "FL11"',
            'white_balance_light = "missing.csv"',
            "colour.white_balance_light",
            "missing.csv",
        ),
        (
            'name = "head1"\n',
            'name = "head1"\ncamera = "Canon"\n',
            "heads[0].camera",
            "'Canon'",
        ),
        ("scale = 1.0", "scale = 0.0", "checker.scale", "0.0"),
        ("reach = 0.8", "reach = -1", "robot.reach", "-1"),
        ('kind = "box"', 'kind = "sphere"', "fixtures[3].kind", "'sphere'"),
        ("radius = 0.075", "radius = 0.0", "fixtures[0].radius", "0.0"),
        ("end = [0.0, 0.5, 0.12]", "end = [0.0, 0.5, 0.0]", "fixtures[0].end", "starts"),
        ('colour = "#2e2e30"', 'colour = "dark"', "fixtures[3].colour", "'dark'"),
        ('pattern = "speckle"', 'pattern = "marble"', "table.texture.pattern", "'marble'"),
        ("contrast = 0.04", "contrast = 0.9", "table.texture.contrast", "0.9"),
        ("amount = 0.05", "amount = 1.5", "table.wear.amount", "1.5"),
        ("scale_mm = 60.0", "scale_mm = 60.0, depth = 1", "table.wear.depth", "1"),
    ],
)
def test_bad_values_name_the_file_key_and_value(tmp_path, old, new, key, value):
    err = error_of(tmp_path, old, new)
    assert err.key == key
    assert value in err.message


def test_a_camera_not_looking_at_the_table_is_rejected(tmp_path):
    err = error_of(tmp_path, "look_at = [0.0, -0.12, 0.0]", "look_at = [0.0, 2.0, 1.5]")
    assert err.key == "heads[0].look_at"
    assert "does not look at the table" in err.message and "[0.0, 2.0, 1.5]" in err.message


def test_a_camera_looking_off_the_table_edge_is_rejected(tmp_path):
    err = error_of(tmp_path, "look_at = [0.0, -0.12, 0.0]", "look_at = [0.0, -3.0, 0.0]")
    assert err.key == "heads[0].look_at" and "kinect1" in err.message


@pytest.mark.parametrize(
    "old, new, key",
    [
        ('name = "kinect2"', 'name = "kinect1"', "heads[1].kinect.name"),
        ('name = "stereo3"', 'name = "stereo1"', "heads[2].stereo.name"),
        ('name = "head2"', 'name = "head1"', "heads[1].name"),
    ],
)
def test_duplicate_sensor_names_are_rejected(tmp_path, old, new, key):
    err = error_of(tmp_path, old, new)
    assert err.key == key and "duplicate" in err.message


def test_malformed_and_missing_files(tmp_path):
    err = error_of(tmp_path, "[cell]", "[cell")
    assert "not valid TOML" in err.message
    with pytest.raises(ConfigError, match=re.escape(f"{tmp_path / 'none.toml'}: file not found")):
        load_cell(tmp_path / "none.toml")
    with pytest.raises(ConfigError, match="is a directory"):
        load_cell(tmp_path)

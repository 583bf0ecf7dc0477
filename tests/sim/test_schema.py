"""The declared scene-file models (sim.schema): one line per problem, the same
text whichever model the table is read into."""

from pathlib import Path

import pytest

from sim.config import load_cell
from sim.objects import load_objects
from sim.schema import FileModel, Integer, Number, Vector, validate
from texrel.errors import ConfigError

CELL = (Path(__file__).parents[2] / "scenes" / "workcell.toml").read_text()

BOX = """
[set]
name = "tiny"

[[objects]]
id = 1
name = "box"
colour = "#a0b1c2"
shape = { family = "box", x = 80, y = 60, z = 40 }
"""


def message(tmp_path, load, text: str, old: str, new: str) -> str:
    assert old in text, old
    path = tmp_path / "file.toml"
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(ConfigError) as info:
        load(path)
    prefix = f"{path}: "
    assert str(info.value).startswith(prefix)
    return str(info.value)[len(prefix) :]


CELL_CASES = [
    ("fx = 580.0", "fx = 0.0", "heads[0].kinect.fx: must be > 0, got 0.0"),
    ("fx = 580.0", "fx = inf", "heads[0].kinect.fx: must be finite, got inf"),
    ("width = 640", "width = 640.0", "heads[0].kinect.width: must be an integer, got 640.0"),
    (
        "z_range = [0.5, 4.0]",
        "z_range = [0.5, true]",
        "heads[0].kinect.z_range[1]: must be a number, got True",
    ),
    (
        "z_range = [0.5, 4.0]",
        "z_range = [0.5, 4.0, 5.0]",
        "heads[0].kinect.z_range: must be a list of 2 numbers, got [0.5, 4.0, 5.0]",
    ),
    (
        "vibration = true",
        "vibration = true\nvibrate = false",
        "heads[0].kinect.vibrate: unknown key (value False)",
    ),
    (
        'kind = "box"',
        'kind = "sphere"',
        "fixtures[3].kind: must be one of ['box', 'cylinder'], got 'sphere'",
    ),
    ("radius = 0.075", "", "fixtures[0].radius: missing key"),
    (
        'kind = "area"',
        'kind = "spot"',
        "lighting.standard.lights[0].kind: must be one of ['point', 'area'], got 'spot'",
    ),
    (
        "[lighting.dark]",
        '[lighting."dark room"]',
        "lighting.dark room: preset names must be identifiers",
    ),
    ("seed = 7", "seed = -1", "sensors.seed: must be >= 0, got -1"),
    (
        "scale_mm = 60.0, seed = 2",
        "scale_mm = 60.0, seed = 2, depth = 1",
        "table.wear.depth: unknown key (value 1)",
    ),
    (
        "interference_corrupt = 0.01",
        "interference_corrupt = 0.96",
        "sensors.interference_corrupt: loss and corrupt probabilities exceed 1 together",
    ),
]

OBJECT_CASES = [
    (
        'shape = { family = "box", x = 80, y = 60, z = 40 }',
        'shape = { family = "box", x = 80, y = 60, z = 40 }\nmesh = "box.obj"',
        "objects[0].shape: give exactly one of 'shape' or 'mesh'",
    ),
    (
        'shape = { family = "box", x = 80, y = 60, z = 40 }',
        "",
        "objects[0].shape: give exactly one of 'shape' or 'mesh'",
    ),
    ("x = 80", "x = -80", "objects[0].shape.x: must be > 0, got -80"),
    ("x = 80", 'x = "80"', "objects[0].shape.x: must be a number, got '80'"),
    ("z = 40 }", "z = 40, wall = 3 }", "objects[0].shape.wall: unknown key (value 3)"),
    ('colour = "#a0b1c2"\n', "", "objects[0].colour: missing key"),
    (
        'colour = "#a0b1c2"\n',
        'colour = "#a0b1c2"\nspectrum = "ColorChecker N Ohta/dark skin"\n',
        "objects[0].colour: an object with a spectrum is plain: give no colour or texture",
    ),
    (
        'colour = "#a0b1c2"\n',
        'colour = "#a0b1c2"\nsymmetry = { kind = "discrete", transforms = [] }\n',
        "objects[0].symmetry.transforms: a discrete symmetry needs at least one transform",
    ),
    ("id = 1", "id = 0", "objects[0].id: must be >= 1, got 0"),
]


@pytest.mark.parametrize(
    "load, text, old, new, expected",
    [(load_cell, CELL, *case) for case in CELL_CASES]
    + [(load_objects, BOX, *case) for case in OBJECT_CASES],
)
def test_a_bad_value_gives_one_exact_line(tmp_path, load, text, old, new, expected):
    assert message(tmp_path, load, text, old, new) == expected


class _Pair(FileModel):
    count: Integer(1, 10)
    size: Number(0, 2.5, lo_open=True)
    at: Vector(2, -1.0, 1.0) = (0.0, 0.0)


def test_validate_reads_a_table_and_names_the_key_below_its_path():
    pair = validate(_Pair, {"count": 3, "size": 2, "at": [0.5, -1]}, "f.toml")
    assert pair == _Pair(count=3, size=2.0, at=(0.5, -1.0)) and isinstance(pair.size, float)
    with pytest.raises(ConfigError) as info:
        validate(_Pair, {"count": 3, "size": 2.6}, "f.toml", "units[2]")
    assert str(info.value) == "f.toml: units[2].size: must be <= 2.5, got 2.6"
    with pytest.raises(ConfigError) as info:
        validate(_Pair, {"count": True, "size": 1.0}, "f.toml")
    assert str(info.value) == "f.toml: count: must be an integer, got True"

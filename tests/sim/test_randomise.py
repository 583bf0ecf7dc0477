"""Randomised conditions: drawn per sample from its own seed, within the cell's ranges."""

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import colour
import numpy as np
import pytest

from sim.cell import workspace
from sim.config import load_cell
from sim.generate.plan import GenerateConfig, Task, conditions_of, seed_of
from sim.generate.run import generate
from sim.objects import load_objects
from sim.placement.layouts import place_table
from sim.placement.physics import Placer
from sim.randomise import draw_conditions
from sim.textures import hex_to_rgb
from texrel.dataset import BopDataset
from texrel.errors import ConfigError

ROOT = Path(__file__).parents[2]
SCENE, OBJECTS = ROOT / "scenes" / "workcell.toml", ROOT / "scenes" / "objects100.toml"
TEXT = SCENE.read_text()
CONFIG = GenerateConfig(
    scene=str(SCENE),
    objects=str(OBJECTS),
    kind="objects",
    seed=9,
    lighting=("standard",),
    samples=1,
    subset=(1,),
    effects_off=("calibration_error",),  # scene_camera is the true geometry
    randomise=True,
)


def test_the_same_seed_draws_the_same_conditions(cell):
    preset = cell.lighting["bright"]
    one = draw_conditions(cell.randomise, cell, preset, np.random.default_rng(3))
    two = draw_conditions(cell.randomise, cell, preset, np.random.default_rng(3))
    assert one == two
    assert one != draw_conditions(cell.randomise, cell, preset, np.random.default_rng(4))
    # a sample's conditions come from its own seed, whatever was drawn before
    tasks = [Task(1, k, "standard", (1,)) for k in range(4)]
    forward = [conditions_of(CONFIG, cell, t) for t in tasks]
    backward = [conditions_of(CONFIG, cell, t) for t in reversed(tasks)][::-1]
    assert forward == backward
    assert conditions_of(dataclasses.replace(CONFIG, randomise=False), cell, tasks[0]) is None


def test_samples_draw_different_conditions_within_the_ranges(cell):
    r = cell.randomise
    preset = cell.lighting["standard"]
    drawn = [conditions_of(CONFIG, cell, Task(1, k, "standard", (1,))) for k in range(60)]
    assert len({d.table_colour for d in drawn}) == 60 and len({d.spectrum for d in drawn}) > 20
    assert {d.spectrum.partition(":")[0] for d in drawn} == set(r.spectra)

    def spread(values, span):
        """Draws lie in the range and cover most of it (uniform draws)."""
        values = np.asarray(values, float)
        lo, hi = span
        assert lo <= values.min() and values.max() <= hi, (values.min(), values.max(), span)
        assert np.ptp(values) > 0.7 * (hi - lo)

    spread([s[0] for d in drawn for s in d.light_shifts], r.light_shift_m)
    spread([s[2] for d in drawn for s in d.light_shifts], r.light_lift_m)
    spread([v for d in drawn for v in (*d.light_scales, d.ambient_scale)], r.intensity_scale)
    spread([d.temperature for d in drawn if d.temperature], r.temperature_k)
    spread([d.finish.texture.contrast for d in drawn], r.texture_contrast)
    spread([d.finish.wear.contrast for d in drawn], r.wear_contrast)
    spread([1000 * v for d in drawn for s in d.head_shifts for v in s], r.head_shift_mm)
    spread([1000 * v for d in drawn for s in d.head_aims for v in s], r.head_aim_mm)
    daylight = [d.temperature for d in drawn if d.spectrum.startswith("daylight")]
    assert min(daylight) >= 4000.0  # where the CIE D series is defined
    # the table's colour moves by at most the L* and C* ranges: a CIE 1976 distance
    lab = colour.XYZ_to_Lab(colour.sRGB_to_XYZ(hex_to_rgb(cell.table_colour)))
    bound = np.hypot(max(map(abs, r.table_lightness)), r.table_chroma[1]) + 1.0  # 8-bit steps
    for d in drawn:
        other = colour.XYZ_to_Lab(colour.sRGB_to_XYZ(hex_to_rgb(d.table_colour)))
        assert np.linalg.norm(other - lab) <= bound
    # applied: each light moved and scaled by its draw, one spectrum throughout,
    # each head (its Kinect's centre) moved by its draw
    d = drawn[0]
    seen, light = d.apply(cell, preset)
    assert light.name == preset.name and light.ambient_spectrum == d.spectrum
    for a, b, shift, scale in zip(
        preset.lights, light.lights, d.light_shifts, d.light_scales, strict=True
    ):
        assert np.allclose(np.subtract(b.position, a.position), shift)
        assert b.intensity == pytest.approx(a.intensity * scale) and b.spectrum == d.spectrum
    for a, b, shift in zip(cell.heads, seen.heads, d.head_shifts, strict=True):
        assert np.allclose(b.cameras()[0].centre - a.cameras()[0].centre, shift)
    assert seen.table_finish == d.finish and seen.table_colour == d.table_colour


@pytest.mark.parametrize(
    "old, new, key, value",
    [
        (
            "light_shift_m = [-0.3, 0.3]",
            "light_shift_m = [0.3, -0.3]",
            "light_shift_m",
            "[0.3, -0.3]",
        ),
        (
            "intensity_scale = [0.5, 1.5]",
            "intensity_scale = [-0.5, 1.5]",
            "intensity_scale[0]",
            "-0.5",
        ),
        ('"FL11", "LED-B3"]', '"FL11", "sodium"]', "spectra", "'sodium'"),
        ('"wood", "brushed"]', '"wood", "marble"]', "texture_patterns", "'marble'"),
        (
            "light_lift_m = [-0.2, 0.2]",
            "light_lift_m = [-1.5, 0.2]",
            "light_lift_m",
            "below the table",
        ),
        (
            "temperature_k = [2700.0, 6500.0]",
            "temperature_k = [1500.0, 3000.0]",
            "temperature_k",
            "4000-25000",
        ),
        (
            "head_aim_mm = [-5.0, 5.0]",
            "head_aim_mm = [-5.0, 5.0]\njitter = 1",
            "jitter",
            "unknown key",
        ),
        ("head_aim_mm = [-5.0, 5.0]", "head_aim_mm = 5.0", "head_aim_mm", "5.0"),
    ],
)
def test_a_bad_range_names_the_file_and_key(tmp_path, old, new, key, value):
    assert TEXT.count(old) == 1, old
    path = tmp_path / "cell.toml"
    path.write_text(TEXT.replace(old, new))
    with pytest.raises(ConfigError) as err:
        load_cell(path)
    assert err.value.key == f"randomise.{key}" and value in err.value.message
    assert str(err.value).startswith(str(path)) and "\n" not in str(err.value)


def test_a_bad_range_on_the_command_line_exits_2_with_one_line(tmp_path):
    path = tmp_path / "cell.toml"
    path.write_text(
        TEXT.replace("texture_contrast = [0.0, 0.06]", "texture_contrast = [0.06, 0.0]")
    )
    out = tmp_path / "data"
    args = ["generate-tables", "--cell", str(path), "--object-set", str(OBJECTS), "--tables", "1"]
    result = subprocess.run(
        [sys.executable, "-m", "texrel.cli", *args, "--out", str(out), "--randomise"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2 and result.stdout == "" and "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and f"{path}: randomise.texture_contrast" in lines[0], lines
    assert "[0.06, 0.0]" in lines[0] and not out.exists()


def test_a_randomised_dataset_records_its_conditions_and_places_as_without(tmp_path, cell):
    generate(CONFIG, tmp_path / "r", log=lambda _: None)
    manifest = json.loads((tmp_path / "r" / "manifest.json").read_text())
    assert manifest["config"]["randomise"] is True
    folder = tmp_path / "r" / "train" / "000001"
    entries = {
        s: json.loads((folder / f"scene_camera_{s}.json").read_text())["0"]
        for s in (c.name for c in cell.cameras())
    }
    plain = cell.without(CONFIG.effects_off)
    want = conditions_of(CONFIG, plain, Task(1, 0, "standard", (1,)))
    seen, light = want.apply(plain, plain.lighting["standard"])
    expected = json.loads(json.dumps(want.record(seen, light)))
    for s, entry in entries.items():  # every sensor holds the sample's conditions
        assert entry["conditions"] == expected and entry["lighting"] == "standard", s
    # the jittered heads are what the cameras were: the Kinect's centre is its head's
    R = np.reshape(entries["kinect1"]["cam_R_w2c"], (3, 3))
    t = np.asarray(entries["kinect1"]["cam_t_w2c"]) / 1000
    name, *position = expected["heads"][0][:4]
    assert name == "head1" and np.allclose(-R.T @ t, position, atol=1e-6)
    assert expected["head_shift_mm"] == pytest.approx(
        1000 * np.sqrt(np.mean(np.square(want.head_shifts)))
    )
    # the conditions draw from a seed of their own: the object lies where the
    # sample's own generator puts it without them (on the cell's own workspace)
    data = BopDataset(tmp_path / "r", "train")
    (sample,) = data
    # a report reads the scalars to group by (texrel's reader of the extension)
    grouped = data.read_conditions(1, 0)
    assert grouped["spectrum"] == want.spectrum and "lights" not in grouped
    assert grouped["table_texture.pattern"] == want.finish.texture.pattern
    assert grouped["table_lightness"] == pytest.approx(want.table_lightness)
    rng = np.random.default_rng(seed_of(CONFIG, Task(1, 0, "standard", (1,))))
    with Placer() as placer:
        (pose,), _ = place_table(placer, [load_objects(OBJECTS).get(1)], workspace(plain), rng)
    assert np.allclose(sample.truth.objects[0].world_from_object, pose, atol=1e-6)

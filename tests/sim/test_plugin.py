"""The pytest plugin (sim.pytest_plugin), run as an integrator runs it: in a
fresh folder outside the repository, with no conftest, through the plugin
the installed package registers (pytester, each session in a subprocess)."""

import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

ROOT = Path(__file__).parents[2]


def _summary(result) -> str:
    (line,) = [ln for ln in result.outlines if ln.startswith("texrel: ")]
    return line


BASELINES = """
import numpy as np


def test_accuracy(texrel_baseline):
    texrel_baseline.figures(
        {"recognised": 0.5, "median_te_mm": 1.2}, tolerances={"median_te_mm": {"atol": 0.5}}
    )


def test_render(texrel_baseline):
    image = np.full((40, 60, 3), 100, np.uint8)
    image[10:20, 10:30] = 250
    texrel_baseline.render(image, max_difference=0.5)
"""


def test_baselines_not_reached_fail_naming_what_was_expected_and_found(pytester):
    pytester.makepyfile(test_texrel_baselines=BASELINES)
    folder = pytester.path / "test_texrel_baselines"
    folder.mkdir()
    (folder / "test_accuracy.csv").write_text(",recognised,median_te_mm\n0,1.0,1.0\n")
    expected = np.full((40, 60, 3), 100, np.uint8)
    Image.fromarray(expected).save(folder / "test_render.png")
    result = pytester.runpytest_subprocess()
    result.assert_outcomes(failed=2)
    # the accuracy: obtained 0.5, expected 1.0; median_te_mm is within its tolerance
    result.stdout.fnmatch_lines(
        ["*recognised:", "*obtained_recognised*expected_recognised*diff", "*0*0.5*1.0*0.5"]
    )
    assert "median_te_mm:" not in result.stdout.str()
    # the render: 200 of 2400 pixels differ by 150 of 255 in each channel
    score = 100 * 200 * 150 / (2400 * 255)
    result.stdout.fnmatch_lines(
        [f"*render differs from its baseline by {score:.3f} %*(max 0.5 %)*"]
    )
    # named in the failure, and again in the short summary, which pytest leaves whole under CI
    (diff,) = set(re.findall(r"diff: (\S+\.diff\.png)", result.stdout.str()))
    stretched = np.asarray(Image.open(diff))
    assert (stretched[10:20, 10:30] == 255).all() and stretched.sum() == 200 * 255
    # baselines met (the render equal, the figures within their tolerances): both pass
    (folder / "test_accuracy.csv").write_text(",recognised,median_te_mm\n0,0.5,1.6\n")
    expected[10:20, 10:30] = 250
    Image.fromarray(expected).save(folder / "test_render.png")
    pytester.runpytest_subprocess().assert_outcomes(passed=2)


FLOORS = """
def test_posed(texrel_baseline):
    texrel_baseline.figures(
        {"add_s_recall": RECALL, "median_re_deg": 2.0},
        floors={"add_s_recall": (">=", 1.0), "median_re_deg": ("<=", 10.0)},
    )
"""


def test_a_baseline_beyond_its_floor_fails_and_is_not_stored(pytester):
    # a pose that breaks the test's own limit fails whatever the baseline
    # holds, and --force-regen does not record it
    stored = pytester.path / "test_texrel_floors" / "test_posed.csv"
    pytester.makepyfile(test_texrel_floors=FLOORS.replace("RECALL", "0.5"))
    for flags in ((), ("--force-regen",)):
        result = pytester.runpytest_subprocess(*flags)
        result.assert_outcomes(failed=1)
        result.stdout.fnmatch_lines(
            [
                "*figures break their ground-truth floors (not stored): "
                "add_s_recall = 0.5, needs >= 1*"
            ]
        )
        assert not stored.exists()
    # within its floors it is stored (the first run fails as any new baseline does), then held
    pytester.makepyfile(test_texrel_floors=FLOORS.replace("RECALL", "1.0"))
    pytester.runpytest_subprocess().assert_outcomes(failed=1)
    assert stored.read_text() == ",add_s_recall,median_re_deg\n0,1,2\n"
    pytester.runpytest_subprocess().assert_outcomes(passed=1)


CELL = """
def test_cell(workcell):
    print("CELL", workcell.scene)
"""


def test_the_cell_comes_from_the_options_and_a_bad_one_is_one_line(pytester):
    pytester.makepyfile(test_texrel_cell=CELL)
    bad = pytester.path / "bad.toml"
    bad.write_text("[cell]\nname = 3\n")
    result = pytester.runpytest_subprocess(f"--texrel-scene={bad}")
    result.assert_outcomes(errors=1)
    result.stdout.fnmatch_lines([f"*texrel workcell: {bad}: table: missing key"])
    assert "Traceback" not in result.stdout.str() and "During handling" not in result.stdout.str()
    (pytester.path / "cells").mkdir()
    shutil.copy(ROOT / "scenes" / "workcell.toml", pytester.path / "cells" / "mine.toml")
    pytester.makeini("[pytest]\ntexrel_scene = cells/mine.toml\n")  # relative to the ini file
    result = pytester.runpytest_subprocess("-s")
    result.assert_outcomes(passed=1)
    result.stdout.fnmatch_lines([f"*CELL {pytester.path / 'cells' / 'mine.toml'}"])


def test_the_cell_works_without_pytests_cache(pytester):
    pytester.makepyfile(test_texrel_cell=CELL)
    result = pytester.runpytest_subprocess("-s", "-p", "no:cacheprovider")
    result.assert_outcomes(passed=1)
    result.stdout.fnmatch_lines(["*CELL *workcell.toml"])


def test_a_one_effect_change_of_the_cell_fails_the_examples_render_limit(tmp_path):
    # the example's render limit is below what one change of the cell does:
    # the table's speckle taken off moves the empty cell's Kinect image by
    # 0.15 % of full scale (0.14 % on the example's table), the same capture
    # again by nothing (captures are deterministic to the bit)
    import dataclasses

    from sim.calibration import as_built
    from sim.cell import photograph
    from sim.config import load_cell
    from sim.pytest_plugin import _compare
    from sim.render import RenderScene, create_renderer

    limit = 0.05  # docs/examples/test_workcell.py, test_figures_and_render_hold_their_baseline
    cell = load_cell(ROOT / "scenes" / "workcell.toml")
    plain = dataclasses.replace(
        cell, table_finish=dataclasses.replace(cell.table_finish, texture=None)
    )
    renderer = create_renderer("raycast")

    def image(c, name):
        scene = RenderScene(c, c.lighting["standard"])
        rgb = photograph(scene, renderer, 0, as_built(c)).capture.view("kinect1").rgb
        Image.fromarray(rgb).save(tmp_path / name)
        return tmp_path / name

    base, again, changed = image(cell, "a.png"), image(cell, "b.png"), image(plain, "c.png")
    _compare(again, base, 0.0)  # the same capture, to the bit
    with pytest.raises(AssertionError, match=r"render differs from its baseline by"):
        _compare(changed, base, limit)

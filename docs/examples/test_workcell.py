"""An integrator's tests of a recognition and pose set-up, on the simulated cell.

They need no conftest: installing texrel registers the pytest plugin that
gives the ``workcell`` and ``texrel_baseline`` fixtures. Run them with
``pytest docs/examples``; ``--force-regen`` rewrites the baselines stored in
``test_workcell/``.
"""

import pytest

from texrel.harness.checks import assert_pose, assert_recognised, figures
from texrel.pose import estimate

PARTS = (1, 4, 29, 70)  # red block, yellow cylinder, beige spur gear, duck


@pytest.fixture(scope="module")
def model(workcell):
    """A model of the parts, trained on the cell's own captures under two of
    its presets (two captures per preset and part; ``bright`` is held out),
    made once and then read from pytest's cache."""
    return workcell.train(PARTS, lighting=["standard", "dark"])


@pytest.mark.parametrize("name", ["three_parts", "dark_pair"])
def test_every_part_on_a_scenario_table_is_recognised(workcell, model, name):
    table = workcell.scenario(name)  # scenes/tables/<name>.toml
    assert_recognised(estimate(table.capture, model), table.truth)


def test_the_gear_is_posed_within_10_mm_and_10_degrees(workcell, model):
    table = workcell.scenario("three_parts")
    found = estimate(table.capture, model)
    assert_pose(
        found, table.truth, table.models, obj_id=29, max_rotation_deg=10, max_translation_mm=10
    )


def test_parts_on_the_serviced_cell_are_located_within_20_mm(workcell, model):
    table = workcell.scenario("dark_pair")  # one Kinect off: two views left
    found = estimate(table.capture, model)
    assert_pose(found, table.truth, table.models, max_translation_mm=20, add_s=None)


def test_every_part_is_posed_within_a_tenth_of_its_diameter(workcell, model):
    table = workcell.scenario("three_parts")
    assert_pose(estimate(table.capture, model), table.truth, table.models, add_s=0.1)


@pytest.mark.parametrize("lighting", ["standard", "bright"])  # bright: never trained under
def test_the_duck_is_recognised_under_another_light(workcell, model, lighting):
    capture, truth = workcell.capture([70], lighting=lighting, seed=11)
    assert_recognised(model.recognise(capture), truth)


def test_figures_and_render_hold_their_baseline(workcell, model, texrel_baseline):
    table = workcell.scenario("three_parts")
    values = figures(estimate(table.capture, model), table.truth, table.capture, table.models)
    # stage times depend on the machine and its load: only a tenfold slowdown fails
    times = {k: {"rtol": 9.0, "atol": 0.25} for k in values if k.startswith("seconds_")}
    errors = {"median_re_deg": {"atol": 1.0}, "median_te_mm": {"atol": 1.0}, "ar": {"atol": 0.05}}
    # the example's own limits, against the ground truth: a baseline that
    # breaks them is refused, whatever --force-regen asks
    floors = {
        "recognised": (">=", 1.0),  # test_every_part_on_a_scenario_table_is_recognised
        "add_s_recall": (">=", 1.0),  # test_every_part_is_posed_within_a_tenth_of_its_diameter
        "median_re_deg": ("<=", 10.0),  # the gear's limits, for the median part
        "median_te_mm": ("<=", 10.0),
    }
    texrel_baseline.figures(
        values, tolerances=times | errors, default_tolerance={"atol": 1e-9}, floors=floors
    )
    # below what one change of the cell does to this image (the table's speckle
    # taken off: 0.14 % of full scale); the same code renders it to the bit
    texrel_baseline.render(table.capture.view("kinect1").rgb, max_difference=0.05)

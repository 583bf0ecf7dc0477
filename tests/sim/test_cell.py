from pathlib import Path

import numpy as np

from sim.calibration import misregistration, units
from sim.cell import check_cell
from sim.config import load_cell
from texrel.camera import transform_points

SCENE = Path(__file__).parents[2] / "scenes" / "workcell.toml"


def _drawn(text: str) -> str:
    """The cell text recording its drawing: geometry checks of a changed cell
    need no calibration procedure (tests/sim/test_board_calibration.py has it)."""
    assert 'method = "procedure"' in text
    return text.replace('method = "procedure"', 'method = "spread"')


def test_the_default_cell_is_usable():
    report = check_cell(load_cell(SCENE))
    assert report.usable, report.problems
    assert report.disc_radius >= report.spec.min_workspace_radius
    assert all(s.sees_checker for s in report.sensors) and len(report.sensors) == 9
    assert report.checker_off_workspace
    # the workspace is centred on the origin (the world convention), within a few cm
    assert np.linalg.norm(report.workspace.centroid) < 0.05
    # every patch centre of the checker projects into every camera
    centres = report.spec.checker.geometry().centres
    for cam in report.spec.cameras():
        uv, _ = cam.project(centres)
        assert cam.in_image(uv).all()


def test_a_checker_on_the_workspace_or_out_of_view_makes_the_cell_unusable(tmp_path):
    text = _drawn(SCENE.read_text())
    path = tmp_path / "cell.toml"
    path.write_text(text.replace("position = [0.0, -0.44]", "position = [0.0, 0.0]"))
    report = check_cell(load_cell(path))
    assert not report.usable and "overlaps the workspace" in " ".join(report.problems)
    path.write_text(text.replace("position = [0.0, -0.44]", "position = [0.0, -0.60]"))
    report = check_cell(load_cell(path))
    assert not report.usable and "not fully visible" in " ".join(report.problems)


def test_a_short_reach_makes_the_cell_unusable(tmp_path):
    path = tmp_path / "cell.toml"
    path.write_text(_drawn(SCENE.read_text()).replace("reach = 0.8", "reach = 0.55"))
    report = check_cell(load_cell(path))
    assert report.disc_radius < 0.1
    assert not report.usable and "min_radius" in report.problems[0]


def test_the_default_fixtures_hide_nothing_and_a_pole_in_front_of_a_head_does(tmp_path):
    assert check_cell(load_cell(SCENE)).hidden == {f"kinect{k}": 0.0 for k in (1, 2, 3)}
    # a 1 m pole of 3 cm radius between head1 and the workspace centre
    x0, y0, r, h = 0.0, 0.3, 0.03, 1.0
    pole = (
        f'\n[[fixtures]]\nname = "pole"\nkind = "cylinder"\nstart = [{x0}, {y0}, 0.0]\n'
        f'end = [{x0}, {y0}, {h}]\nradius = {r}\ncolour = "#808080"\n'
    )
    path = tmp_path / "cell.toml"
    path.write_text(_drawn(SCENE.read_text()) + pole)
    report = check_cell(load_cell(path))
    assert not report.usable and "hide" in " ".join(report.problems)
    # closed form: the pole is taller than the heads, so the segment from a
    # camera to a workspace sample meets the (round) pole iff its closest
    # approach to the pole's axis, in the table plane, is within r
    ws = report.workspace
    i, j = np.nonzero(ws.mask)
    pts = np.column_stack([ws.xs[j], ws.ys[i]])
    for cam in report.spec.rgbd_cameras():
        c, d = cam.centre[:2], pts - cam.centre[:2]
        t = np.clip(((np.array([x0, y0]) - c) @ d.T) / (d * d).sum(axis=1), 0.0, 1.0)
        closest = c + t[:, None] * d
        expected = (np.hypot(closest[:, 0] - x0, closest[:, 1] - y0) < r).mean()
        assert abs(report.hidden[cam.name] - expected) < 0.002, (cam.name, expected)
    assert report.hidden["kinect1"] > 0.05


def test_misregistration_is_each_units_calibration_error_against_the_first_kinect(tmp_path):
    # with the spread method the drawn error is the calibration's; rigid
    # errors alone (no intrinsics or depth spread, no lens) for closed forms
    text = SCENE.read_text()
    rigid = text.replace('method = "procedure"', 'method = "spread"')
    for key in ("focal_px = 0.5", "centre_px = 0.5", "depth_scale = 0.002"):
        assert key in rigid
        rigid = rigid.replace(key, key.split("=")[0] + "= 0.0")
    rigid = rigid.replace("depth_offset_mm = 2.0", "depth_offset_mm = 0.0")
    rigid = rigid.replace("disparity_field_px = 0.08", "disparity_field_px = 0.0")
    rigid = rigid.replace("lens = true", "lens = false")
    spread = tmp_path / "spread.toml"
    spread.write_text(rigid)
    report = check_cell(load_cell(spread))
    apart = misregistration(report.spec, _table_points())
    assert not apart["kinect1"].any()
    # a rigidly moved unit places X at calibrated_from_true(X), its pair's
    # rays meeting there: the closed form of what the pair triangulates
    built = units(report.spec)
    pts = _table_points()

    def moved_points(name):
        u = built[name]
        return transform_points(u.calibrated.world_from_camera @ u.true.camera_from_world, pts)

    expected = np.linalg.norm(moved_points("stereo2_left") - moved_points("kinect1"), axis=1)
    seen = np.isfinite(apart["stereo2_left"])
    assert seen.sum() >= 40
    np.testing.assert_allclose(apart["stereo2_left"][seen], expected[seen], atol=1e-9)
    np.testing.assert_array_equal(apart["stereo2_left"], apart["stereo2_right"])
    assert report.misregistration["kinect1"] == (0.0, 0.0)
    perfect = misregistration(report.spec.without(["calibration_error"]), _table_points())
    assert max(d.max() for d in perfect.values()) < 1e-12
    # translations alone (rotation spread 0) move every point by the same vector:
    # the difference of the two units' camera-centre errors
    assert "rotation_deg = 0.2" in text
    path = tmp_path / "cell.toml"
    path.write_text(spread.read_text().replace("rotation_deg = 0.2", "rotation_deg = 0.0"))
    cell = load_cell(path)
    built = units(cell)

    def shift(name):
        return built[name].calibrated.centre - built[name].true.centre

    for name, d in misregistration(cell, _table_points()).items():
        expected = np.linalg.norm(shift(name) - shift("kinect1"))
        seen = np.isfinite(d)
        assert seen.sum() >= 40, name  # the rest is outside a stereo camera's image
        np.testing.assert_allclose(d[seen], expected, atol=1e-9)
        assert name == "kinect1" or expected > 0.0005


def _table_points() -> np.ndarray:
    g = np.linspace(-0.3, 0.3, 7)
    x, y = np.meshgrid(g, g)
    return np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])

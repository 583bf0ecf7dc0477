"""The simulated calibration procedure against the truth it estimates.

References: OpenCV's own projection (``cv2.projectPoints``) of the board's
corners through each camera's true geometry and lens; the rectified pair's
defining property (corresponding points on one row, Bradski & Kaehler,
*Learning OpenCV*, ch. 12); the drawn spread the procedure replaces.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import cv2
import numpy as np
import pytest

from sim.board_calibration import _corners, _procedure_cell, calibrate, photograph_board
from sim.calibration import as_built, misregistration
from sim.cell import _samples, check_cell, photograph, workspace
from sim.config import load_cell
from sim.render import RenderScene, create_renderer
from sim.sensors.lens import distort, lens_maps
from texrel.camera import transform_points
from texrel.errors import ConfigError, TexrelError
from texrel.stereo import _baseline

SCENE = Path(__file__).parents[2] / "scenes" / "workcell.toml"


@pytest.fixture(scope="module")
def default():
    cell = load_cell(SCENE)
    return cell, calibrate(cell)


def _median_apart(cell, built) -> dict[str, float]:
    pts = _samples(workspace(cell))
    return {n: float(np.nanmedian(d)) for n, d in misregistration(cell, pts, built).items()}


def test_corners_found_where_opencv_projects_them():
    cell = _procedure_cell(load_cell(SCENE))
    built, board = as_built(cell), cell.calibration.board
    drawn = {c.name: c for c in cell.cameras()}
    capture = photograph_board(cell, built, 0)
    for view in capture.views:
        unit = built[view.camera.name]
        found = _corners(view.rgb, drawn[view.camera.name], board, 0)
        assert found is not None, view.camera.name
        local = transform_points(
            unit.true.camera_from_world @ board.world_from_board(0),
            board.object_points().astype(np.float64),
        )
        uv, _ = cv2.projectPoints(local, np.zeros(3), np.zeros(3), unit.true.K, unit.lens)
        err = np.linalg.norm(found - uv.reshape(-1, 2), axis=1)
        # within about half a pixel (demosaicing and noise included)
        assert np.sqrt(np.mean(err**2)) < 0.6 and err.max() < 1.5, view.camera.name


def test_procedure_recovers_intrinsics_and_leaves_millimetres(default):
    cell, cal = default
    for name, unit in cal.units.items():
        fit = cal.cameras[name]
        assert fit["views"] >= 10 and fit["rms_px"] < 0.5, (name, fit)
        K = unit.rectify[0] if unit.rectify is not None else unit.calibrated.K
        # focal lengths within 1 %, principal point within 5 px of the truth
        assert np.abs(np.diag(K)[:2] - np.diag(unit.true.K)[:2]).max() < 0.01 * unit.true.K[0, 0]
        assert np.abs(K[:2, 2] - unit.true.K[:2, 2]).max() < 5.0, name
    for name, d in cal.depth.items():  # the depth itself: test_kinect_depth_is_corrected_...
        assert d["pixels"] > 100_000 and d["rms_mm"] < 3.0, (name, d)
    procedure = _median_apart(cell, cal.units)
    spread = _median_apart(cell, as_built(cell))
    for name in ("kinect2", "kinect3"):
        # the procedure leaves at most 3 mm where the drawn spread left 15-21 mm
        assert procedure[name] < 0.003 and procedure[name] < spread[name] / 3, (name, procedure)


def test_few_board_poses_calibrate_worse(default):
    # the poses on the table and one held pose per head: the stereo cameras'
    # intrinsics are poorly constrained and their units fall apart
    cell, cal = default
    board = cell.calibration.board
    few = dataclasses.replace(board, poses=board.poses[:8] + board.poses[8::9])
    poor = dataclasses.replace(cell, calibration=dataclasses.replace(cell.calibration, board=few))
    worse = _median_apart(poor, calibrate(poor).units)
    good = _median_apart(cell, cal.units)
    assert sum(worse.values()) > 2 * sum(good.values()), (worse, good)


def test_a_recipe_a_camera_cannot_calibrate_from_is_refused_naming_it(default):
    cell, _ = default
    board = cell.calibration.board
    few = dataclasses.replace(board, poses=board.poses[:1] + board.poses[-2:])
    thin = dataclasses.replace(cell, calibration=dataclasses.replace(cell.calibration, board=few))
    with pytest.raises(TexrelError, match=r"calibration: camera kinect1 finds the board in poses"):
        calibrate(thin)


def test_stereo_pairs_are_delivered_rectified(default):
    cell, cal = default
    board = cell.calibration.board
    capture = photograph_board(_procedure_cell(cell), cal.units, 0)
    views = {v.camera.name: v for v in capture.views}
    for head in cell.heads:
        _, left, right = head.camera_names()
        L, R = views[left], views[right]
        assert _baseline(L, R) == pytest.approx(head.stereo.baseline, abs=0.002)
        drawn = {c.name: c for c in cell.cameras()}
        # the corners are found in the rectified images (the drawing is close enough)
        cl = _corners(L.rgb, drawn[left], board, 0)
        cr = _corners(R.rgb, drawn[right], board, 0)
        assert cl is not None and cr is not None
        # rectified: each corner on the same row in both images
        assert np.abs(cl[:, 1] - cr[:, 1]).mean() < 0.5, head.name
        assert "dist_coeffs" not in L.metadata


def test_the_disparity_pattern_is_estimated_where_the_boards_cover_the_image(default):
    # Herrera et al. 2012 correct the Kinect's spatial disparity distortion
    # from the board's planes: where the boards' pixels reach (a third of the
    # image or more), what stays of the drawn pattern is well under it
    cell, cal = default
    built = as_built(cell)
    for name in cal.depth:
        drawn, rest = built[name].depth.field, cal.units[name].depth.field
        covered = rest != drawn
        assert covered.mean() > 0.3, name
        assert _rms(rest[covered]) < 0.75 * _rms(drawn[covered]), name
        np.testing.assert_array_equal(rest[~covered], drawn[~covered])  # no guess elsewhere


def _rms(a) -> float:
    return float(np.sqrt(np.mean(np.square(a, dtype=np.float64))))


def test_kinect_depth_is_corrected_by_its_calibration(default):
    # every Kinect's depth of the empty cell against the clean depth its true
    # camera renders, over the whole image: the procedure's correction leaves
    # the median within 2 mm; the drawn spread leaves each Kinect its scale
    # and offset. The correction fits the depth to the board's plane as the
    # colour camera's own estimate places it, pixel by pixel where the
    # disparity pattern is estimated: the depth then agrees with the unit's
    # geometry (what fusing views needs; test_check_cell_reports_the_procedure)
    # and keeps that estimate's scale error against the truth (kinect1: 1.9 mm
    # at about 1 m, where the scale-and-offset fit alone left under 1.5 mm)
    cell, cal = default
    scene = RenderScene(cell, cell.lighting["standard"])
    for built, limit in ((cal.units, 0.002), (as_built(cell), None)):
        shot = photograph(scene, create_renderer("raycast"), 1, built)
        errors = []
        for view in shot.capture.rgbd_views:
            unit = built[view.name]
            maps = lens_maps(unit.true.K, unit.lens, unit.true.width, unit.true.height)
            clean = distort(shot.renders[view.name].depth, maps, True)
            both = np.isfinite(view.depth) & np.isfinite(clean)
            errors.append(float(np.median(view.depth[both] - clean[both])))
        if limit is not None:
            assert max(abs(e) for e in errors) < limit, errors
        else:
            assert max(abs(e) for e in errors) > 0.002, errors  # the drawn errors, uncorrected


def test_check_cell_reports_the_procedure(default):
    cell, _ = default
    report = check_cell(cell)
    assert report.calibration is not None
    assert set(report.calibration.cameras) == {c.name for c in cell.cameras()}
    spread = check_cell(_with_method(cell, "spread"))
    assert spread.calibration is None
    assert spread.misregistration["kinect2"][0] > 3 * report.misregistration["kinect2"][0]


def _with_method(cell, method):
    return dataclasses.replace(
        cell, calibration=dataclasses.replace(cell.calibration, method=method)
    )


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ('method = "procedure"', 'method = "guess"', "calibration.method"),
        ("squares = [10, 7]", "squares = [10, 8]", "one even and one odd"),
        ("[0.0, -0.12, 0.005, 0.0, 0.0],", "[0.0, -0.12, 0.05, 0.0, 0.0],", "lies on the table"),
        ('lighting = "standard"\nposes', 'lighting = "noon"\nposes', "calibration.board.lighting"),
    ],
)
def test_bad_recipe_is_refused_naming_the_key(tmp_path, old, new, message):
    text = SCENE.read_text()
    assert old in text
    path = tmp_path / "cell.toml"
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(ConfigError, match=message) as err:
        load_cell(path)
    assert str(path) in str(err.value)


def test_board_cutting_the_table_is_refused(tmp_path):
    text = SCENE.read_text()
    old = "[0.0, 0.085, 0.29, 45.0, 90.0]"
    assert old in text
    path = tmp_path / "cell.toml"
    path.write_text(text.replace(old, "[0.0, 0.085, 0.05, 45.0, 90.0]"))
    with pytest.raises(ConfigError, match="cut the table"):
        load_cell(path)

import colour
import cv2
import numpy as np
import pytest

from texrel.camera import Camera, look_at
from texrel.capture import CheckerGeometry, View
from texrel.colour import (
    CALIBRATIONS,
    CHECKER_WHITE,
    LinearCalibration,
    _boxes,
    _projected_patches,
    calibrate,
    calibration_from_params,
    chart_offset,
    checker_reference,
    correct_colours,
    fit_calibration,
    fit_linear_calibration,
    linear_to_srgb,
    patches_seen,
    read_patches,
    reference_srgb8,
    srgb_to_hsv,
    srgb_to_lab,
    srgb_to_linear,
)
from texrel.defaults import CALIBRATION_WINDOW, CHART_FIT
from texrel.errors import TexrelError

D65 = colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"]


def test_srgb_curve_matches_colour_science():
    x = np.linspace(0, 1, 1001)
    assert np.allclose(srgb_to_linear(x), colour.cctf_decoding(x, "sRGB"), atol=1e-12)
    assert np.allclose(linear_to_srgb(x), colour.cctf_encoding(x, "sRGB"), atol=1e-12)


def test_lab_matches_colour_science():
    rgb = np.random.default_rng(0).random((2000, 3))
    ref = colour.XYZ_to_Lab(colour.sRGB_to_XYZ(rgb), D65)
    assert np.abs(srgb_to_lab(rgb) - ref).max() < 0.05
    assert np.allclose(srgb_to_lab([1.0, 1.0, 1.0]), [100, 0, 0], atol=1e-4)


def test_hsv_matches_opencv():
    rgb = np.random.default_rng(1).random((2000, 3)).astype(np.float32)
    ref = cv2.cvtColor(rgb[None], cv2.COLOR_RGB2HSV)[0]
    assert np.abs(srgb_to_hsv(rgb) - ref).max() < 1e-3
    assert np.allclose(srgb_to_hsv([0.5, 0.5, 0.5]), [0, 0, 0.5])


def delta_e(a8, b8):
    lab = [colour.XYZ_to_Lab(colour.sRGB_to_XYZ(np.asarray(x) / 255.0), D65) for x in (a8, b8)]
    return colour.delta_E(lab[0], lab[1], method="CIE 2000")


def test_calibration_recovers_a_distortion_and_offset():
    ref = reference_srgb8()
    D = np.array([[0.82, 0.10, 0.03], [0.06, 0.88, 0.05], [0.02, 0.12, 0.74]])
    observed = np.clip(ref @ D.T + np.array([9.0, 7.0, 11.0]), 0, 255)
    cal = fit_calibration(observed)
    # the normalisation puts the black patch at m and the white one at 255 - m
    assert cal.s * observed[23].mean() + cal.t == pytest.approx(10.0)
    assert cal.s * observed[18].mean() + cal.t == pytest.approx(245.0)
    corrected = cal.correct(observed)
    assert delta_e(observed, ref).mean() > 5
    assert delta_e(corrected, ref).mean() < 1.0


def test_linear_calibration_undoes_a_warm_light_and_exposure_on_dark_colours():
    """A 2900 K-like cast, a camera mixing matrix and under-exposure, all linear in
    linear RGB and encoded to sRGB: the linear fit recovers every patch (colour-science
    ΔE00), the paper's 8-bit fit leaves the cast on the dark ones."""
    ref = reference_srgb8()
    gains = np.array([1.0, 0.62, 0.31]) * 0.55
    mix = np.array([[0.9, 0.08, 0.02], [0.05, 0.9, 0.05], [0.02, 0.1, 0.88]])
    linear = np.clip(checker_reference()[1] @ (mix * gains[:, None]).T + 0.004, 0, 1)
    observed = linear_to_srgb(linear) * 255.0
    dark = ref.mean(axis=1) < 90
    lin = fit_linear_calibration(observed).correct(observed)
    paper = fit_calibration(observed).correct(observed)
    assert delta_e(lin, ref).max() < 0.5
    assert delta_e(paper, ref)[dark].mean() > 4 * delta_e(lin, ref)[dark].mean()


@pytest.mark.parametrize("method", sorted(CALIBRATIONS))
def test_calibration_parameters_round_trip(method):
    ref = reference_srgb8()
    observed = np.clip(ref * 0.8 + np.array([9.0, 7.0, 11.0]), 0, 255)
    cal = calibrate(observed, method)
    back = calibration_from_params(method, cal.params)
    assert np.allclose(back.correct(observed), cal.correct(observed))
    with pytest.raises(TexrelError, match="parameters"):
        calibration_from_params(method, cal.params[:-1])


def test_calibration_rejects_bad_patches():
    for fit in CALIBRATIONS.values():
        with pytest.raises(TexrelError, match="24 patch colours"):
            fit(np.zeros((23, 3)))
        with pytest.raises(TexrelError, match="12 or more finite"):
            fit(np.where(np.arange(24)[:, None] < 13, np.nan, reference_srgb8()))
        with pytest.raises(TexrelError, match="12 or more finite"):
            fit(reference_srgb8(), seen=np.arange(24) < 11)
        with pytest.raises(TexrelError, match="not brighter"):
            fit(np.full((24, 3), 80.0))
    with pytest.raises(TexrelError, match="calibration must be one of"):
        calibrate(reference_srgb8(), "gamma")


def test_window_sums_equal_summing_each_window():
    rng = np.random.default_rng(2)
    rgb = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)
    centres = rng.integers(-5, 650, (7, 24, 2))  # some windows cut by the border
    half = rng.integers(1, 12, 24)
    sums, squares, n = _boxes(rgb, centres, half)
    for s in range(7):
        for k in range(24):
            (u, v), r = centres[s, k], half[k]
            window = rgb[max(v - r, 0) : max(v + r + 1, 0), max(u - r, 0) : max(u + r + 1, 0)]
            window = window.reshape(-1, 3).astype(np.float64)
            assert np.array_equal(sums[s, k], window.sum(axis=0))
            assert np.array_equal(squares[s, k], (window**2).sum(axis=0))
            assert n[s, k] == max(len(window), 1)


def _chart_from_above():
    """A chart on the table, 3 mm up, and a 600 px camera 0.6 m above it."""
    T = np.eye(4)
    T[:3, 3] = [0.0, 0.0, 0.003]
    K = np.array([[600.0, 0, 319.5], [0, 600.0, 239.5], [0, 0, 1]])
    return CheckerGeometry(T), K, Camera("c", K, 640, 480, look_at([0.0, -0.05, 0.6], [0.0] * 3))


def test_read_patches_averages_each_patch_and_refuses_an_unseen_checker():
    checker, K, cam = _chart_from_above()
    rgb = np.zeros((480, 640, 3), np.uint8)
    uv, _ = cam.project(checker.centres)
    for k, (u, v) in enumerate(np.rint(uv).astype(int)):
        rgb[v - 16 : v + 17, u - 16 : u + 17] = [k * 10, 255 - k * 10, 7]
    view = View(cam, rgb, np.ones((480, 640), np.float32))
    patches = read_patches(view, checker)
    assert np.allclose(patches[:, 0], np.arange(24) * 10) and np.allclose(patches[:, 2], 7)
    away = Camera("c", K, 640, 480, look_at([0.0, -0.05, 0.6], [0.5, 0.4, 0.0]))
    with pytest.raises(TexrelError, match="out of frame"):
        read_patches(View(away, rgb, np.ones((480, 640), np.float32)), checker)


def test_patches_hidden_behind_an_object_are_left_out_of_the_calibration():
    # an object standing between camera and chart reads nearer than the
    # patches it hides and shows its own colour there: the fit leaves those
    # patches out, and a view seeing too few of them gets no calibration
    from texrel.front_end import view_calibration

    checker, _, cam = _chart_from_above()
    uv, z = cam.project(checker.centres)
    centres = np.rint(uv).astype(int)
    rgb = np.zeros((480, 640, 3), np.uint8)
    for k, (u, v) in enumerate(centres):
        rgb[v - 16 : v + 17, u - 16 : u + 17] = reference_srgb8()[k]
    clear = np.full((480, 640), z.max() + 0.005, np.float32)  # the chart's own depth
    clear[:, : centres[6, 0] + 16] = np.nan  # no reading: not held against a patch

    def box_before(patches):
        depth, image = clear.copy(), rgb.copy()
        for u, v in centres[patches]:
            depth[v - 16 : v + 17, u - 16 : u + 17] = z.min() - 0.1
            image[v - 16 : v + 17, u - 16 : u + 17] = [230, 60, 160]
        return View(cam, image, depth)

    assert patches_seen(View(cam, rgb, clear), checker).all()
    two = box_before([0, 1])
    seen = patches_seen(two, checker)
    assert np.flatnonzero(~seen).tolist() == [0, 1]
    assert patches_seen(View(cam, two.rgb, None, "stereo-left"), checker).all()  # no depth
    reference = reference_srgb8()
    for method in CALIBRATIONS:
        want = calibrate(read_patches(View(cam, rgb, clear), checker), method)
        got = view_calibration(two, checker, method)
        # within 1 (of 255) of the clear chart's fit, and tens off with the box read
        assert np.allclose(got.correct(reference), want.correct(reference), atol=1.0)
        blind = calibrate(read_patches(two, checker), method)  # the box's colour read too
        assert not np.allclose(blind.correct(reference), want.correct(reference), atol=10.0)
        assert view_calibration(box_before(list(range(13))), checker, method) is None
    # eq. (1) needs the white and black patches; the linear map does not
    assert view_calibration(box_before([CHECKER_WHITE]), checker, "paper") is None
    assert view_calibration(box_before([CHECKER_WHITE]), checker, "linear") is not None


@pytest.mark.parametrize("shift", [(0, 0), (6, -5), (-9, 8)])
def test_read_patches_finds_a_chart_off_its_projection(shift):
    # a calibration error of a few mm moves the chart by pixels; its patches
    # fill their squares edge to edge (dark gaps between), so a window at
    # the projected centre would straddle two patches
    T = np.eye(4)
    T[:3, 3] = [0.0, 0.0, 0.003]
    checker = CheckerGeometry(T)
    K = np.array([[600.0, 0, 319.5], [0, 600.0, 239.5], [0, 0, 1]])
    cam = Camera("c", K, 640, 480, look_at([0.0, -0.05, 0.9], [0.0, 0.0, 0.0]))
    uv, _ = cam.project(checker.centres)
    edge = cam.project(
        checker.centres + checker.patch_size / 2 * checker.world_from_checker[:3, 0]
    )[0]
    half = int(np.floor(np.linalg.norm(edge - uv, axis=1).min()))
    rgb = np.full((480, 640, 3), 20, np.uint8)
    truth = np.random.default_rng(1).integers(40, 250, (24, 3))
    for k, (u, v) in enumerate(np.rint(uv).astype(int) + shift):
        rgb[v - half : v + half + 1, u - half : u + half + 1] = truth[k]
    view = View(cam, rgb, np.ones((480, 640), np.float32))
    # the smallest shift at which every locating window lies inside its patch
    found = chart_offset(rgb, uv, np.linalg.norm(edge - uv, axis=1))
    slack = half - np.floor(half * CHART_FIT)
    assert np.all(np.abs(found - shift) <= slack), (found, shift)
    assert np.array_equal(read_patches(view, checker), truth)


@pytest.mark.parametrize("method", sorted(CALIBRATIONS))
def test_calibration_makes_a_surface_look_alike_across_lighting(method):
    """§III-C on simulated captures: the table's colour under the three presets,
    raw and calibrated with each capture's own checker."""
    from pathlib import Path

    from sim.cell import capture as shoot
    from sim.config import load_cell
    from sim.render import create_renderer

    cell = load_cell(Path(__file__).parents[2] / "scenes" / "workcell.toml")
    renderer = create_renderer("raycast")
    raw, calibrated = [], []
    for k, preset in enumerate(cell.lighting):
        capture = shoot(cell, [], preset, renderer, np.random.default_rng(k)).capture
        view = capture.view("kinect1")
        table = view.rgb[300:400, 250:390].reshape(-1, 3).astype(float).mean(axis=0)
        raw.append(table)
        calibrated.append(calibrate(read_patches(view, capture.checker), method).correct(table))
    spread_raw = max(delta_e(a, b) for a in raw for b in raw)
    spread_cal = max(delta_e(a, b) for a in calibrated for b in calibrated)
    assert spread_cal < 0.5 * spread_raw, (spread_raw, spread_cal)  # 19 -> 8 here
    assert delta_e(np.mean(calibrated, axis=0), [140, 140, 132]) < 8  # table #8c8c84


def test_a_patch_is_hidden_when_more_than_half_its_window_reads_nearer():
    # the reading window is (2r + 1)² px around the patch's centre, r the
    # projected half-patch times CALIBRATION_WINDOW: r of its columns (or
    # rows) nearer leave the patch seen, r + 1 hide it
    checker, _, cam = _chart_from_above()
    uv, z, half = _projected_patches(cam, checker)
    k = 9
    u, v = round(uv[k, 0]), round(uv[k, 1])
    r = int(max(np.floor(half[k] * CALIBRATION_WINDOW), 1))
    assert r >= 2
    rgb = np.zeros((480, 640, 3), np.uint8)
    far = np.full((480, 640), z.max() + 0.005, np.float32)
    for cols, rows, hidden in (
        (slice(u - r, u), slice(None), False),  # r left columns
        (slice(u - r, u + 1), slice(None), True),  # r + 1
        (slice(u + 1, u + r + 1), slice(None), False),  # r right columns
        (slice(u, u + r + 1), slice(None), True),
        (slice(None), slice(v - r, v), False),  # r top rows
        (slice(None), slice(v - r, v + 1), True),
        (slice(None), slice(v + 1, v + r + 1), False),  # r bottom rows
        (slice(None), slice(v, v + r + 1), True),
    ):
        depth = far.copy()
        depth[rows, cols] = z[k] - 0.06  # 6 cm before the patch (the tolerance is 5)
        assert patches_seen(View(cam, rgb, depth), checker)[k] == (not hidden), (cols, rows)
    # nearer by less than the tolerance: seen however much of the window it covers
    depth = far.copy()
    depth[v - r : v + r + 1, u - r : u + r + 1] = z[k] - 0.04
    assert patches_seen(View(cam, rgb, depth), checker)[k]


def test_corrected_colours_are_the_calibration_applied_and_clipped():
    # a linear calibration doubling the linear light: the result is the sRGB
    # encoding (colour-science's IEC 61966-2-1) of twice the decoded value
    W = np.vstack([2.0 * np.eye(3), np.zeros(3)])
    rgb = np.array([[0.2, 0.4, 0.6], [0.9, 0.05, 0.0]])
    got = correct_colours(rgb, LinearCalibration(W))
    want = np.clip(colour.cctf_encoding(2.0 * colour.cctf_decoding(rgb)), 0.0, 1.0)
    np.testing.assert_allclose(got, want, atol=1e-9)
    assert got[1, 0] == pytest.approx(1.0, abs=1e-12) and got[1, 2] == 0.0  # clipped; black stays
    identity = LinearCalibration(np.vstack([np.eye(3), np.zeros(3)]))
    np.testing.assert_allclose(correct_colours(rgb, identity), rgb, atol=1e-9)

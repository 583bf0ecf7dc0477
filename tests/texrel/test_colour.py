import warnings

import colour
import cv2
import numpy as np
import pytest

from texrel.camera import Camera, look_at
from texrel.capture import CheckerGeometry, View
from texrel.colour import (
    CALIBRATIONS,
    CHECKER_BLACK,
    CHECKER_WHITE,
    Calibration,
    LinearCalibration,
    _boxes,
    _projected_patches,
    calibrate,
    calibration_from_params,
    can_calibrate,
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
from texrel.defaults import CALIBRATION_WINDOW, CHART_FIT, CHECKER_MIN_PATCHES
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
    rgb[:2] = [[0, 0, 0], [0.5, 0.5, 0.5]]  # black and grey: no hue, no saturation
    ref = cv2.cvtColor(rgb[None], cv2.COLOR_RGB2HSV)[0]
    hsv = srgb_to_hsv(rgb)
    assert hsv.dtype == np.float64  # as documented, for float32 input too
    assert np.abs(hsv - ref).max() < 1e-3
    assert np.array_equal(hsv[:2], [[0, 0, 0], [0, 0, 0.5]])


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
        with pytest.raises(TexrelError, match=r"12 or more finite patch colours, got 11$"):
            fit(np.where(np.arange(24)[:, None] < 13, np.nan, reference_srgb8()))
        with pytest.raises(TexrelError, match=r"12 or more finite patch colours, got 11$"):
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


@pytest.mark.parametrize(
    ("shift", "background"), [((0, 0), 20), ((6, -5), 20), ((-9, 8), 20), ((6, -5), 235)]
)
def test_read_patches_finds_a_chart_off_its_projection(shift, background):
    # a calibration error of a few mm moves the chart by pixels; its patches
    # fill their squares edge to edge (gaps between, darker or lighter than
    # every patch), so a window at the projected centre would straddle two patches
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
    rgb = np.full((480, 640, 3), background, np.uint8)
    truth = np.random.default_rng(1).integers(40, 220, (24, 3))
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


# ---------------------------------------------------------------- colour spaces, exactly


def test_srgb_curve_takes_the_linear_branch_at_the_iec_breakpoints():
    # IEC 61966-2-1: C = C'/12.92 for C' <= 0.04045, C' = 12.92 C for C <= 0.0031308
    assert srgb_to_linear(0.04045) == pytest.approx(0.04045 / 12.92, rel=1e-14)
    assert linear_to_srgb(0.0031308) == pytest.approx(12.92 * 0.0031308, rel=1e-14)


def test_srgb_curve_of_float32_input_is_the_curve_of_its_values():
    # float32 values are exact in float64: the result must not depend on the dtype
    x = np.linspace(0, 1, 1001, dtype=np.float32)
    x64 = x.astype(np.float64)
    np.testing.assert_allclose(srgb_to_linear(x), colour.cctf_decoding(x64, "sRGB"), atol=1e-12)
    np.testing.assert_allclose(linear_to_srgb(x), colour.cctf_encoding(x64, "sRGB"), atol=1e-12)


def test_linear_to_srgb_clips_to_the_unit_range():
    # documented: out-of-range light encodes as black or white (1.055 - 0.055, to rounding)
    np.testing.assert_allclose(linear_to_srgb([-0.5, -1e-3, 1.5, 2.5]), [0, 0, 1, 1], atol=1e-15)


def test_lab_lightness_of_greys_is_cie_15_on_both_sides_of_epsilon():
    """CIE 15:2004: L* = 116 Y^(1/3) - 16 for Y > 216/24389, else (24389/27) Y; a* = b* = 0."""
    eps, kappa = 216 / 24389, 24389 / 27
    Y = np.array([0.5 * eps, eps * (1 - 2e-5), eps * (1 + 4e-3), 0.18, 0.9])
    grey = colour.cctf_encoding(Y, "sRGB")
    Y = colour.cctf_decoding(grey, "sRGB")  # the luminance the encoded grey stands for
    lab = srgb_to_lab(np.repeat(grey[:, None], 3, axis=1))
    want = np.where(Y > eps, 116 * np.cbrt(Y) - 16, kappa * Y)
    np.testing.assert_allclose(lab[:, 0], want, rtol=0, atol=1e-12)
    np.testing.assert_allclose(lab[:, 1:], 0.0, atol=1e-9)


def test_hue_of_a_red_with_a_trace_of_blue_wraps_to_zero():
    # hue in [0, 360): -1e-15 degrees is reported as red's 0, not as 360
    h = srgb_to_hsv([1.0, 0.0, 1e-17])[0]
    assert h == pytest.approx(0.0, abs=1e-9)


def test_hsv_of_greys_and_black_raises_no_warning():
    # their hue and saturation are 0 by definition, not a 0/0 to warn about
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        hsv = srgb_to_hsv([[0.0, 0.0, 0.0], [0.3, 0.3, 0.3]])
    assert np.array_equal(hsv, [[0, 0, 0], [0, 0, 0.3]])


def test_hsv_of_an_image_is_that_of_each_pixel_and_a_nan_colour_stays_nan():
    # colour-science's RGB_to_HSV (hue as a fraction of a turn) pixel by pixel;
    # a colour with a NaN has no hue or value (saturation 0, as documented)
    rng = np.random.default_rng(3)
    img = np.round(rng.random((4, 5, 3)) * 255) / 255
    hsv = srgb_to_hsv(img.astype(np.float32))
    assert hsv.shape == img.shape and hsv.dtype == np.float64
    ref = colour.RGB_to_HSV(img.astype(np.float32).astype(np.float64))
    np.testing.assert_allclose(hsv[..., 1:], ref[..., 1:], rtol=0, atol=1e-12)
    turn = np.abs((hsv[..., 0] / 360.0 - ref[..., 0] + 0.5) % 1.0 - 0.5)  # hue on the circle
    assert turn.max() < 1e-12
    nan = srgb_to_hsv([[0.2, np.nan, 0.4], [0.2, 0.3, 0.4]])
    assert np.isnan(nan[0, [0, 2]]).all() and nan[0, 1] == 0.0
    assert np.array_equal(nan[1], srgb_to_hsv([0.2, 0.3, 0.4]))


def test_reference_srgb8_is_colour_sciences_chart_encoded_to_8_bits():
    # colour-science: the chart's D50 xyY, Bradford-adapted to sRGB (D65), IEC encoding x 255
    chart = colour.CCS_COLOURCHECKERS["ColorChecker24 - After November 2014"]
    linear = colour.XYZ_to_RGB(
        colour.xyY_to_XYZ(np.array(list(chart.data.values()))),
        "sRGB",
        chart.illuminant,
        chromatic_adaptation_transform="Bradford",
        apply_cctf_encoding=False,
    )
    want = colour.cctf_encoding(np.clip(linear, 0, 1), "sRGB") * 255
    np.testing.assert_allclose(reference_srgb8(), want, atol=1e-9)


# ---------------------------------------------------------------- calibration, exactly


def _noisy_observation():
    """The chart under a linear cast, encoded, with a few levels of per-patch error."""
    mix = np.array([[0.8, 0.1, 0.02], [0.05, 0.7, 0.05], [0.02, 0.1, 0.6]])
    linear = checker_reference()[1] @ mix.T + 0.01
    noise = np.random.default_rng(3).normal(0, 3.0, (24, 3))
    return colour.cctf_encoding(linear, "sRGB") * 255 + noise


def test_linear_fit_inverts_an_affine_map_of_linear_light_exactly():
    # observed = encode(ref D^T + b): the fit's W is the inverse map, [D^-T; -b D^-T]
    D = np.array([[0.7, 0.12, 0.03], [0.05, 0.8, 0.06], [0.02, 0.09, 0.65]])
    b = np.array([0.02, 0.01, 0.03])
    observed = colour.cctf_encoding(checker_reference()[1] @ D.T + b, "sRGB") * 255
    W = fit_linear_calibration(observed).W
    inv = np.linalg.inv(D).T
    np.testing.assert_allclose(W, np.vstack([inv, -b @ inv]), atol=1e-7)


def test_linear_fit_is_least_squares_weighted_by_inverse_luminance():
    """The documented estimator, solved by its normal equations: residuals weighted by
    1/sqrt(Y), Y the reference luminance (IEC 61966-2-1 row of colour-science's sRGB)."""
    observed = _noisy_observation()
    ref = checker_reference()[1]
    Y = ref @ colour.RGB_COLOURSPACES["sRGB"].matrix_RGB_to_XYZ[1]
    A = np.hstack([colour.cctf_decoding(observed / 255, "sRGB"), np.ones((24, 1))])
    want = np.linalg.solve(A.T @ (A / Y[:, None]), A.T @ (ref / Y[:, None]))
    np.testing.assert_allclose(fit_linear_calibration(observed).W, want, atol=1e-4)


def test_linear_calibration_clips_observations_to_the_8_bit_range():
    # an observation beyond 0..255 is read as the nearest valid one, in the fit and the correction
    observed = reference_srgb8() * 1.15 - 12  # white above 255, black below 0
    clipped = np.clip(observed, 0, 255)
    assert (observed > 255).any() and (observed < 0).any()
    np.testing.assert_allclose(
        fit_linear_calibration(observed).W, fit_linear_calibration(clipped).W, atol=1e-12
    )
    dim = LinearCalibration(np.vstack([0.5 * np.eye(3), np.full(3, 0.1)]))  # x/2 + 0.1
    np.testing.assert_allclose(dim.correct(observed), dim.correct(clipped), atol=1e-12)


@pytest.mark.parametrize("method", sorted(CALIBRATIONS))
def test_calibration_of_float32_readings_is_that_of_their_values(method):
    # float32 values are exact in float64: fit and correction must not depend on the dtype
    observed = _noisy_observation().astype(np.float32)
    cal = calibrate(observed, method)
    again = calibrate(observed.astype(np.float64), method)
    np.testing.assert_allclose(cal.params, again.params, rtol=1e-12, atol=1e-12)
    want = cal.correct(observed.astype(np.float64))
    np.testing.assert_allclose(cal.correct(observed), want, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("method", sorted(CALIBRATIONS))
def test_calibration_needs_exactly_checker_min_patches(method):
    # CHECKER_MIN_PATCHES (12) seen patches suffice, 11 do not; can_calibrate agrees with the fit
    observed = _noisy_observation()
    for n in (11, 12, 13):
        seen = np.arange(24) >= 24 - n  # white (18) and black (23) among them
        assert can_calibrate(seen, method) == (n >= CHECKER_MIN_PATCHES)
        if n >= CHECKER_MIN_PATCHES:
            calibrate(observed, method, seen=seen)
        else:
            with pytest.raises(TexrelError, match="or more finite"):
                calibrate(observed, method, seen=seen)


def test_paper_calibration_names_the_missing_white_and_black_patches():
    seen = np.arange(24) != CHECKER_WHITE
    msg = "^the paper's calibration needs the white and black patches$"
    with pytest.raises(TexrelError, match=msg):
        fit_calibration(reference_srgb8(), seen=seen)


def test_calibration_accepts_a_white_one_level_above_black():
    # 8-bit readings one grey level apart: eq. (1) still maps black to m and white to 255 - m
    observed = np.full((24, 3), 100.5)
    observed[CHECKER_WHITE], observed[CHECKER_BLACK] = 101.0, 100.0
    observed[:6] += np.arange(18).reshape(6, 3) / 20  # some colour, for the matrix
    cal = fit_calibration(observed)
    assert cal.s * 100.0 + cal.t == pytest.approx(10.0)
    assert cal.s * 101.0 + cal.t == pytest.approx(245.0)
    fit_linear_calibration(observed)


@pytest.mark.parametrize("method", sorted(CALIBRATIONS))
def test_calibration_from_a_plain_list_has_float64_params(method):
    # parameters read back from JSON may be a list of ints; params is documented float64
    params = [1, 0, 1, 0, *np.eye(3, dtype=int).ravel().tolist()]
    if method == "linear":
        params = np.vstack([np.eye(3, dtype=int), np.zeros(3, int)]).ravel().tolist()
    cal = calibration_from_params(method, params)
    assert cal.params.dtype == np.float64
    assert np.array_equal(cal.params, params)


def test_corrected_colours_of_the_paper_calibration_are_clipped():
    # I_c = (M (s I + t) - t_ref) / s_ref with M = 3 I, t_ref = 30: 3 I - 30 (of 255), clipped
    cal = Calibration(1.0, 0.0, 3.0 * np.eye(3), 1.0, 30.0)
    rgb = np.array([[0.02, 0.5, 0.95]])
    want = np.clip(3 * rgb - 30 / 255, 0, 1)
    assert want[0, 0] == 0 and want[0, 2] == 1
    np.testing.assert_allclose(correct_colours(rgb, cal), want, atol=1e-12)


# ---------------------------------------------------------------- reading the chart, exactly


def test_projected_half_width_is_the_pinhole_half_patch():
    # a camera tilted about the chart's x axis: half-width f (size / 2) / z along x
    checker = CheckerGeometry(np.eye(4))
    K = np.array([[600.0, 0, 319.5], [0, 600.0, 239.5], [0, 0, 1]])
    cam = Camera("c", K, 640, 480, look_at([0.0, -0.3, 0.5], [0.0] * 3))
    _, z, half = _projected_patches(cam, checker)
    np.testing.assert_allclose(half, 600.0 * checker.patch_size / 2 / z, rtol=1e-12)


def _small_chart(u0=0.0, v0=0.0):
    """A 1/10 chart 0.54 m below a 600 px camera: 5 px pitch, 2.2 px half-patches,
    reading and locating windows of half-width 1; patch centres on whole pixels,
    moved by (u0, v0) px."""
    checker = CheckerGeometry(np.eye(4), scale=0.1)
    K = np.array([[600.0, 0, 319.5 + u0], [0, 600.0, 239.5 + v0], [0, 0, 1]])
    cam = Camera("c", K, 640, 480, look_at([0.0, 0.0, 0.54], [0.0] * 3, up=(0.0, 1.0, 0.0)))
    uv, z, half = _projected_patches(cam, checker)
    assert np.all(np.floor(half * CALIBRATION_WINDOW) == 1) and np.all(
        np.floor(half * CHART_FIT) == 1
    )
    return checker, cam, np.rint(uv).astype(int), z, half


def test_a_small_patch_is_judged_on_a_3x3_window():
    # r = max(floor(half-patch x CALIBRATION_WINDOW), 1) = 1: of its 3 columns, 1 nearer
    # leaves it seen, 2 hide it
    checker, cam, uv, z, _ = _small_chart()
    u, k = uv[9, 0], 9
    for columns, seen in ((1, True), (2, False)):
        depth = np.full((480, 640), z.max() + 0.005, np.float32)
        depth[:, u - 1 : u - 1 + columns] = z[k] - 0.06
        view = View(cam, np.zeros((480, 640, 3), np.uint8), depth)
        assert patches_seen(view, checker)[k] == seen, columns


def test_a_patch_in_the_image_corner_is_judged_on_its_window_inside_the_image():
    # patch 0 centred on pixel (0, 0): its window is the 2 x 2 px inside the image;
    # at most half of it nearer leaves the patch seen ("at most half")
    checker, cam, uv, z, _ = _small_chart(-307.0, -247.0)
    assert np.array_equal(uv[0], [0, 0])
    rgb = np.zeros((480, 640, 3), np.uint8)
    for nearer, seen in (([(0, 0), (0, 1)], True), ([(0, 0), (0, 1), (1, 0)], False)):
        for transpose in (False, True):  # the top rows, then the left columns
            depth = np.full((480, 640), z[0] + 0.005, np.float32)
            for v, u in nearer:
                depth[(u, v) if transpose else (v, u)] = z[0] - 0.06
            assert patches_seen(View(cam, rgb, depth), checker)[0] == seen, (nearer, transpose)


def test_a_patch_exactly_occlusion_nearer_is_still_seen():
    # hidden only where the depth reads nearer than the patch by *more* than occlusion
    checker, cam, _, z, _ = _small_chart()
    k = 9
    nearer = np.float32(z[k] - 0.05)
    occlusion = z[k] - float(nearer)  # exact: z[k] - occlusion == nearer
    depth = np.full((480, 640), nearer, np.float32)
    view = View(cam, np.zeros((480, 640, 3), np.uint8), depth)
    assert patches_seen(view, checker, occlusion)[k]
    assert not patches_seen(view, checker, occlusion * (1 - 1e-6))[k]


def test_stereo_depth_does_not_hide_patches():
    # documented: only an RGBD view's depth is trusted to find occluders
    checker, cam, _, z, _ = _small_chart()
    depth = np.full((480, 640), z.min() - 0.2, np.float32)  # everything 20 cm nearer
    rgb = np.zeros((480, 640, 3), np.uint8)
    assert not patches_seen(View(cam, rgb, depth), checker).any()
    assert patches_seen(View(cam, rgb, depth, "stereo-left"), checker).all()


def _small_chart_image(uv, shift, half):
    """Patches of half-width ``half`` px at ``uv`` + ``shift``, each its own colour, on noise."""
    rng = np.random.default_rng(4)
    rgb = rng.integers(0, 256, (480, 640, 3)).astype(np.uint8)
    truth = rng.integers(0, 256, (24, 3))
    for k, (u, v) in enumerate(uv + shift):
        rgb[v - half : v + half + 1, u - half : u + half + 1] = truth[k]
    return rgb, truth


def test_read_patches_of_a_small_chart_averages_3x3_windows():
    # 3 x 3 px patches on noise: found where projected, read exactly (windows of half-width 1)
    checker, cam, uv, _, _ = _small_chart()
    rgb, truth = _small_chart_image(uv, (0, 0), 1)
    view = View(cam, rgb, np.ones((480, 640), np.float32))
    assert np.array_equal(read_patches(view, checker), truth)


@pytest.mark.parametrize("shift", [(10, 10), (-10, -10), (10, -9)])
def test_chart_offset_reaches_chart_search_on_every_side(shift):
    # 3 x 3 px patches on noise: only the true shift makes every 3 x 3 window uniform
    _, _, uv, _, half = _small_chart()
    rgb, _ = _small_chart_image(uv, shift, 1)
    assert np.array_equal(chart_offset(rgb, uv, half), shift)


def test_chart_offset_does_not_look_beyond_chart_search():
    # a chart 11 px off, each patch with a column one level off on its left:
    # uniform windows at 11 px, nearly uniform ones at 10, the most uniform searched
    _, _, uv, _, half = _small_chart()
    shift = np.array([11, 0])
    rgb, truth = _small_chart_image(uv, shift, 1)
    for k, (u, v) in enumerate(uv + shift):
        rgb[v - 1 : v + 2, u - 2] = truth[k] ^ 1
    assert np.array_equal(chart_offset(rgb, uv, half), (10, 0))


def test_chart_offset_ties_go_to_the_smallest_shift_for_a_small_chart():
    # 5 x 5 px patches 1 px off: the 3 x 3 windows (half-width 1 = floor(2.2 x CHART_FIT))
    # are uniform at every shift within 1 px of it; the smallest of them is no shift
    _, _, uv, _, half = _small_chart()
    rgb, _ = _small_chart_image(uv, (1, 0), 2)
    assert np.array_equal(chart_offset(rgb, uv, half), (0, 0))


def test_read_patches_names_the_first_patch_out_of_frame():
    # the chart's right-hand columns out of the image: the first such patch is named
    checker, cam, *_ = _small_chart(310.0, 0.0)
    out = ~cam.in_image(cam.project(checker.centres)[0])
    k = int(np.flatnonzero(out)[0])
    assert k > 0 and not out.all()
    view = View(cam, np.zeros((480, 640, 3), np.uint8), np.ones((480, 640), np.float32))
    with pytest.raises(TexrelError, match=f"colour checker patch {k} is out of frame"):
        read_patches(view, checker)


def test_windows_outside_the_image_sum_to_nothing():
    # windows wholly above, below, left or right of the image, against summing them directly
    rgb = np.random.default_rng(5).integers(1, 256, (48, 64, 3), dtype=np.uint8)
    centres = np.array([[30, -9], [30, 57], [-9, 20], [73, 20], [30, 20], [2, 2]] * 4)[None]
    half = np.full(24, 3)
    sums, squares, _ = _boxes(rgb, centres, half)
    for k, ((u, v), r) in enumerate(zip(centres[0], half, strict=True)):
        window = rgb[max(v - r, 0) : max(v + r + 1, 0), max(u - r, 0) : max(u + r + 1, 0)]
        window = window.reshape(-1, 3).astype(np.float64)
        assert np.array_equal(sums[0, k], window.sum(axis=0)), k
        assert np.array_equal(squares[0, k], (window**2).sum(axis=0)), k

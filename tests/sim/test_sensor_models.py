"""The Kinect's and the colour camera's models, piece by piece, against
closed forms: the noise fields' correlations, registration shadows, range
limits, the projectors' reach, the crosstalk and white-balance draws, auto
exposure, the lens and the blur kernels."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from scipy import stats
from test_sensors import plane_depth, plane_view

from sim.defaults import DEPTH_NOISE_WINDOWS, INTERFERENCE_BLOB
from sim.sensors.kinect import _blobs, _depth_noise, _window_noise, pattern_ratio, projector_reach
from sim.sensors.lens import distort, lens_maps, vignetting
from sim.sensors.response import (
    LUMA,
    _motion_blur,
    auto_exposure,
    camera_response,
    expose,
)
from texrel.camera import Camera
from texrel.colour import srgb_to_linear

ROOT = Path(__file__).parents[2]
INNER = (slice(40, 440), slice(40, 600))  # away from the filters' borders


def _corr(a: np.ndarray, lag: int, axis: int) -> float:
    """Pearson correlation of ``a`` with itself ``lag`` px along ``axis``."""
    n = a.shape[axis]
    x, y = np.take(a, range(n - lag), axis), np.take(a, range(lag, n), axis)
    return float(np.corrcoef(x.ravel(), y.ravel())[0, 1])


def test_window_noise_is_unit_variance_with_the_box_filters_correlation():
    # a w x w box mean of i.i.d. N(0, 1), times w: variance 1, and two pixels
    # d < w apart share (w - d) / w of their window along each axis
    noise = _window_noise((480, 640), 9, np.random.default_rng(0))
    assert noise.dtype == np.float32
    assert noise[INNER].var() == pytest.approx(1.0, rel=0.05)
    for lag in (1, 3, 6):
        for axis in (0, 1):
            assert _corr(noise[INNER], lag, axis) == pytest.approx((9 - lag) / 9, abs=0.03)
    iid = _window_noise((480, 640), 1, np.random.default_rng(0))
    assert iid.dtype == np.float32 and abs(_corr(iid, 1, 1)) < 0.01


def test_depth_noise_mixes_its_windows_by_their_shares_of_the_variance():
    # the sum of independent box fields with variance shares s_k has lag-d
    # correlation sum_k s_k (w_k - d) / w_k; unsmoothed, the same draws are i.i.d.
    field = _depth_noise((480, 640), np.random.default_rng(1))
    assert field.dtype == np.float32
    assert field[INNER].var() == pytest.approx(1.0, rel=0.05)
    for lag in (1, 4):
        want = sum(s * (w - lag) / w for w, s in DEPTH_NOISE_WINDOWS)
        assert _corr(field[INNER], lag, 1) == pytest.approx(want, abs=0.03)
    iid = _depth_noise((480, 640), np.random.default_rng(1), correlated=False)
    assert iid.dtype == np.float32 and abs(_corr(iid, 1, 0)) < 0.01
    assert iid.var() == pytest.approx(1.0, rel=0.02)


def test_interference_blobs_are_uniform_and_isotropically_correlated():
    # Gaussian-filtered white noise (sigma s) correlates exp(-d^2 / 4 s^2) at
    # lag d; mapped to a uniform through its CDF the correlation becomes
    # (6 / pi) asin(rho / 2) (Pearson's formula for normal ranks)
    u = _blobs((480, 640), np.random.default_rng(2))
    assert u.dtype == np.float32
    np.testing.assert_allclose(np.quantile(u, [0.1, 0.5, 0.9]), [0.1, 0.5, 0.9], atol=0.02)
    for lag in (1, 2, 4):
        rho = np.exp(-(lag**2) / (4 * INTERFERENCE_BLOB**2))
        want = 6 / np.pi * np.arcsin(rho / 2)
        for axis in (0, 1):
            assert _corr(u[INNER], lag, axis) == pytest.approx(want, abs=0.03), (lag, axis)


def test_without_structured_light_neighbours_errors_are_independent(cell):
    # i.i.d. noise on the colour grid: no window, not even a 2 px one
    iid = cell.effects.without(["structured_light"])
    err = plane_depth(cell, 1.0, 3, iid)[100:380, 120:520] - 1.0
    for axis in (0, 1):
        assert abs(_corr(err, 1, axis)) < 0.05


def test_registration_leaves_a_hole_as_wide_as_the_ir_cameras_parallax(cell):
    # the IR camera sits ir_offset along x: a far surface beside a near one's
    # edge is hidden from it over f |offset| (1 / z_near - 1 / z_far) px, on
    # the far side; with the near surface on the other side nothing is hidden
    effects = cell.effects.without(["ir_dropout"])  # every lit dot found
    kin = cell.heads[0].kinect
    fx = kin.intrinsics.K[0, 0]
    width = fx * abs(kin.ir_offset) * (1 / 1.0 - 1 / 1.5)
    holes = {}
    for near_side in ("left", "right"):
        depth = plane_view(cell, 1.5)[2]
        cols = slice(0, 320) if near_side == "left" else slice(320, 640)
        depth[:, cols] = 1.0
        out = plane_depth(cell, 1.5, 1, effects, depth=depth)
        holes[near_side] = np.isnan(out[60:420, 280:360]).mean(axis=0)
    hidden = "left" if kin.ir_offset < 0 else "right"  # the near side that hides
    shown = "right" if hidden == "left" else "left"
    assert holes[hidden].sum() == pytest.approx(width, abs=1.0)
    assert holes[hidden][: 320 - 280].sum() < 0.5  # none of it on the near surface
    assert holes[shown].sum() < 0.5


@pytest.mark.parametrize("which", ["near", "far"])
def test_the_depth_range_includes_its_limits(cell, which):
    # z_range is closed: a plane at exactly the near or far limit keeps its depth
    effects = cell.effects.without(["ir_dropout"])
    near, far = cell.heads[0].kinect.z_range
    z = near if which == "near" else far
    assert np.isfinite(plane_depth(cell, z, 0, effects)[100:380, 120:520]).mean() > 0.5
    outside = z - 1e-3 if which == "near" else z + 1e-3
    assert np.isnan(plane_depth(cell, outside, 0, effects)).all()


def test_a_single_other_projector_sets_the_pattern_ratio(cell):
    # two units: the ratio is the other's cos / r^2 over the own one's
    cam, _, depth, normals = plane_view(cell, 1.0)
    centres = np.array([[0.0, 0.0, 0.0], [0.4, 0.0, 0.0]])
    ratio = pattern_ratio(cam, depth, normals, np.ones((2, 480, 640), bool), centres, 0)
    assert ratio.dtype == np.float32
    p = cam.lift(np.array([[320.0, 240.0]]), np.ones(1))[0]
    r_own, r_other = np.linalg.norm(centres - p, axis=1)
    want = (1.0 / r_other**3) / (1.0 / r_own**3)  # n . (c - p) = 1 for both at z = 0
    assert ratio[240, 320] == pytest.approx(want, rel=1e-4)
    # one unit alone: no other pattern
    alone = pattern_ratio(cam, depth, normals, np.ones((1, 480, 640), bool), centres[:1], 0)
    assert alone.dtype == np.float32 and (alone == 0).all()


def test_projector_reach_asks_the_scene_only_for_points_in_each_projectors_view(cell):
    # a projector 0.6 m to the side of the camera sees only part of a plane
    # at 1 m: the scene is asked about the points its frustum holds
    cam, _, depth, normals = plane_view(cell, 1.0)
    moved = np.eye(4)
    moved[0, 3] = 0.6
    proj = Camera("p", cam.K, 640, 480, moved)
    asked = []

    def everything_visible(sources, pts, n, among):
        asked.append(among)
        return among

    (reach,) = projector_reach(cam, depth, normals, [proj], everything_visible)
    u = np.mgrid[0:480, 0:640][1]
    x = (u - cam.K[0, 2]) / cam.K[0, 0]
    col = cam.K[0, 0] * (x - 0.6) + cam.K[0, 2]  # the point's column in the projector
    inside = (col >= -0.5) & (col < 639.5)
    edge = np.abs(col - (-0.5)) < 1.0  # rounding at the frustum's border
    assert 0.2 < inside.mean() < 0.8 and len(asked) == 1
    assert np.array_equal(reach[~edge], inside[~edge])

    def nothing_to_ask(*args):
        raise AssertionError("the scene was asked about no surface")

    empty = np.full((480, 640), np.nan, np.float32)
    assert not projector_reach(cam, empty, normals, [proj], nothing_to_ask).any()


def _rgb_cell(cell):
    return dataclasses.replace(cell, colour=dataclasses.replace(cell.colour, model="rgb"))


def test_crosstalk_and_white_balance_errors_have_their_stated_spread(cell):
    # crosstalk: off-diagonal / diagonal = mixing |N(0, 1)|, a half-normal of
    # mean mixing sqrt(2 / pi); white balance: 1 + e N(0, 1) over its mean of
    # three, spread e sqrt(2 / 3) (to first order in e)
    rgb = _rgb_cell(cell)
    responses = [camera_response(rgb, f"camera{i}") for i in range(400)]
    off = np.eye(3) == 0
    shares = np.concatenate([(r.mixing / np.diag(r.mixing)[:, None])[off] for r in responses])
    m, e = cell.sensors.mixing, cell.sensors.white_balance_error
    assert shares.mean() == pytest.approx(m * np.sqrt(2 / np.pi), rel=0.05)
    assert len(np.unique(shares)) == len(shares)  # each entry drawn
    errors = np.concatenate([r.error for r in responses])
    assert errors.std() == pytest.approx(e * np.sqrt(2 / 3), rel=0.08)


def test_auto_exposure_reaches_its_target_signal_whatever_the_light(cell):
    # the exposure (signal per unit radiance) times the mean luma is the
    # target, whether the time alone gets there or the gain makes up the rest
    s = cell.sensors
    for luma in (1e-4, 0.01, 0.2, 3.0):
        for limited in (False, True):
            e = auto_exposure(luma, s, limited)
            assert e.exposure * luma == pytest.approx(s.exposure_target, rel=1e-12)
            assert e.electrons == pytest.approx(s.photon_rate * e.time, rel=1e-12)
            assert e.gain >= 1.0 and (e.time <= s.max_exposure or not limited)
    black = auto_exposure(0.0, s, True)  # nothing to meter: the longest exposure at unit gain
    assert (black.time, black.gain) == (s.max_exposure, 1.0)


def _quiet(cell):
    sensors = dataclasses.replace(cell.sensors, read_noise=0.0, full_well=1e9)
    effects = cell.effects.without(["exposure_limit", "bayer"])  # 1e9 electrons: no noise
    return sensors, effects


def _linear_luma(img: np.ndarray) -> np.ndarray:
    return srgb_to_linear(img / 255.0) @ LUMA


def test_the_optical_blur_is_an_isotropic_gaussian_of_its_sigma(cell):
    # a point's second moment about its centre is sigma^2 along each axis
    sensors, effects = _quiet(cell)
    rgb = np.full((81, 81, 3), 0.1, np.float32)
    rgb[40, 40] = 0.1 + 2.0
    response = camera_response(_rgb_cell(cell), "kinect1")
    img, _ = expose(rgb, response, sensors, effects, np.random.default_rng(0))
    spot = _linear_luma(img)[30:51, 30:51]
    spot = np.clip(spot - np.median(_linear_luma(img)), 0, None)
    d = np.arange(-10, 11)
    for moment in (spot.sum(axis=1), spot.sum(axis=0)):
        assert (moment * d**2).sum() / moment.sum() == pytest.approx(
            sensors.optical_blur**2, rel=0.2
        )
    # and no motion blur unless one is asked for: not even a draw of its
    # direction, so that the noise is the same with or without the argument
    noisy = cell.effects.without(["bayer"])
    default, _ = expose(rgb, response, cell.sensors, noisy, np.random.default_rng(0))
    again, _ = expose(rgb, response, cell.sensors, noisy, np.random.default_rng(0), blur=0.0)
    assert np.array_equal(default, again)


def test_the_lens_stage_distorts_then_dims_the_corners_by_cos4(cell):
    sensors, effects = _quiet(cell)
    sensors = dataclasses.replace(sensors, optical_blur=0.0)
    K = cell.heads[0].kinect.intrinsics.K
    response = camera_response(_rgb_cell(cell), "kinect1")
    v, u = np.mgrid[0:480, 0:640]
    ideal = (0.2 + 0.1 * np.sin(u / 9.0) * np.cos(v / 7.0)).astype(np.float32)
    rgb = np.repeat(ideal[..., None], 3, axis=2)
    maps = lens_maps(K, np.array([0.12, -0.2, 0.001, -0.001, 0.05]), 640, 480)
    rng = lambda: np.random.default_rng(0)  # noqa: E731
    # the lens maps are the first thing the image goes through
    lensed, _ = expose(rgb, response, sensors, effects, rng(), lens=maps)
    plain, _ = expose(distort(rgb, maps), response, sensors, effects.without(["lens"]), rng())
    assert np.array_equal(lensed, plain)
    # a flat field comes out dimmed by the thin lens's cos^4 law
    flat = np.full((480, 640, 3), 0.2, np.float32)
    dimmed, _ = expose(flat, response, sensors, effects, rng(), K=K)
    luma = _linear_luma(dimmed)
    falloff = vignetting(K, 640, 480)
    for y, x in ((5, 5), (5, 634), (474, 5), (240, 5)):
        ratio = luma[y - 5 : y + 5, x - 5 : x + 5].mean() / luma[235:245, 315:325].mean()
        assert ratio == pytest.approx(falloff[y, x] / falloff[240, 320], rel=0.03)


def test_motion_blur_runs_along_a_uniformly_random_direction():
    # the line's direction (from its second moments) over many draws is
    # uniform on [0, pi), and the line is centred on the point to a tenth of a pixel
    rgb = np.zeros((41, 41, 3), np.float32)
    rgb[20, 20] = 1.0
    angles = []
    for seed in range(100):
        g = _motion_blur(rgb, 10.0, np.random.default_rng(seed))[..., 0]
        ys, xs = np.mgrid[0:41, 0:41]
        w = g / g.sum()
        cy, cx = (w * ys).sum(), (w * xs).sum()
        assert (cy, cx) == (pytest.approx(20.0, abs=0.1), pytest.approx(20.0, abs=0.1))
        cyy, cxx = (w * (ys - cy) ** 2).sum(), (w * (xs - cx) ** 2).sum()
        cxy = (w * (ys - cy) * (xs - cx)).sum()
        angles.append(0.5 * np.arctan2(2 * cxy, cxx - cyy) % np.pi)
    assert stats.kstest(np.array(angles) / np.pi, "uniform").pvalue > 0.01

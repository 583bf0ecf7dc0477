"""Sensor statistics against closed forms: a plane with known noise, holes and steps."""

import cv2
import numpy as np
import pytest

from texrel.camera import Camera, look_at
from texrel.capture import View
from texrel.defaults import STATS_LAGS
from texrel.errors import TexrelError
from texrel.harness.sensor_stats import compare, measure_view, pool

H, W = 240, 360
K = np.array([[300.0, 0, (W - 1) / 2], [0, 300.0, (H - 1) / 2], [0, 0, 1]])


def _view(depth, rgb=None):
    cam = Camera("cam", K, W, H, look_at([0.0, 0.0, 1.0], [0.0, 0.0, 0.0], up=(0.0, 1.0, 0.0)))
    rgb = np.full((H, W, 3), 128, np.uint8) if rgb is None else rgb
    return View(cam, rgb, depth.astype(np.float32))


def test_white_noise_on_a_plane_has_its_sigma_and_no_correlation():
    # a fronto-parallel table at 1.05 m (a bin's centre) with i.i.d. N(0, 2 mm) noise
    rng = np.random.default_rng(0)
    depth = 1.05 + rng.normal(0.0, 0.002, (H, W))
    st = pool([measure_view(_view(depth), None, False)])
    k = next(i for i, (lo, hi) in enumerate(st.distance_bins) if lo <= 1.05 < hi)
    assert st.tiles[k] == (H // 60) * (W // 60)
    assert st.sigma_mm[k] == pytest.approx(2.0, rel=0.03)
    assert np.allclose(st.acf[k], 0.0, atol=0.03)


def test_box_filtered_noise_has_the_closed_form_autocorrelation():
    # white noise averaged over a 9 px box along rows: rho(k) = (9 - k) / 9
    rng = np.random.default_rng(1)
    noise = cv2.blur(rng.normal(0.0, 1.0, (H, W)), (9, 1), borderType=cv2.BORDER_REFLECT)
    st = pool([measure_view(_view(1.0 + 0.002 * noise / noise.std()), None, False)])
    k = next(i for i, n in enumerate(st.tiles) if n)
    expected = [max(9 - lag, 0) / 9 for lag in STATS_LAGS]
    # a 60 px tile's own mean removal biases rho down by about 1/60 of the window
    np.testing.assert_allclose(st.acf[k], expected, atol=0.05)


def test_quantised_depth_gives_its_step():
    rng = np.random.default_rng(2)
    step = 0.003
    depth = np.rint((1.05 + rng.normal(0.0, 0.004, (H, W))) / step) * step
    st = pool([measure_view(_view(depth), None, False)])
    k = next(i for i, n in enumerate(st.tiles) if n)
    # read at the bin's centre from step / z² of each tile
    assert st.step_mm[k] == pytest.approx(3.0 * 1.05**2 / np.median(depth) ** 2, rel=0.01)


def test_valid_shares_count_the_holes_inside_objects_per_luma_bin():
    depth = np.full((H, W), 1.0)
    objects = np.zeros((H, W), np.int32)
    objects[60:120, 60:140] = 1  # a dark object, every tenth column missing inside it
    objects[140:200, 200:300] = 2  # a bright one, whole
    rgb = np.full((H, W, 3), 128, np.uint8)
    rgb[objects == 1] = 20
    rgb[objects == 2] = 220
    depth[60:120, 65:140:10] = np.nan
    depth[objects == 1] -= 0.1
    depth[objects == 2] -= 0.1
    st = pool([measure_view(_view(depth, rgb), objects, False)])
    assert st.object_valid[0] == pytest.approx(0.9)  # luma 0-40: 72 of 80 columns
    assert st.object_valid[-1] == 1.0
    assert st.silhouette_valid == {"min": 0.9, "median": 0.95, "max": 1.0}
    # with masks from the depth (a real capture's labels) silhouettes are not measurable
    real = pool([measure_view(_view(depth, rgb), objects, True)])
    assert real.silhouette_valid["median"] is None


def test_an_object_left_out_counts_neither_as_object_nor_as_table():
    # the scene above with the dark object marked -1 (an object declared to
    # absorb the projector's light): the bright one alone is counted, and
    # the table keeps the same pixels as when both are counted
    depth = np.full((H, W), 1.0)
    objects = np.zeros((H, W), np.int32)
    objects[60:120, 60:140] = 1
    objects[140:200, 200:300] = 2
    rgb = np.full((H, W, 3), 128, np.uint8)
    rgb[objects == 1] = 20
    rgb[objects == 2] = 220
    depth[60:120, 65:140:10] = np.nan
    depth[objects > 0] -= 0.1
    both = measure_view(_view(depth, rgb), objects, False)
    left_out = measure_view(_view(depth, rgb), np.where(objects == 1, -1, objects), False)
    assert left_out.luma_region.tolist() == [0, 0, 0, 60 * 100]
    assert both.luma_region[0] == 60 * 80
    assert left_out.silhouettes == [1.0]
    assert (left_out.table_region, left_out.table_valid) == (both.table_region, both.table_valid)


def test_an_invalid_band_beside_a_step_is_measured_on_its_side():
    depth = np.full((H, W), 1.0)
    depth[:, 200:] = 0.9  # a nearer surface on the right
    depth[:, 195:200] = np.nan  # its shadow band, 5 px, on its left
    st = pool([measure_view(_view(depth), None, False)])
    assert st.band_px["near_right"] == 5.0 and st.band_runs["near_right"] == H
    assert st.band_runs["near_left"] == 0


def test_compare_holds_each_statistic_to_its_band():
    rng = np.random.default_rng(3)
    a = pool([measure_view(_view(1.05 + rng.normal(0, 0.002, (H, W))), None, False)])
    b = pool([measure_view(_view(1.05 + rng.normal(0, 0.0023, (H, W))), None, False)])
    c = pool([measure_view(_view(1.05 + rng.normal(0, 0.003, (H, W))), None, False)])

    def sigma(rows):
        return next(r for r in rows if r["statistic"].startswith("table σ") and r["ok"] is not None)

    assert sigma(compare(a, b))["ok"] is True  # 15 % above: inside ±20 %
    assert sigma(compare(a, c))["ok"] is False  # 50 % above
    with pytest.raises(TexrelError, match="no views"):
        pool([])

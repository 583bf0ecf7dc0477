import numpy as np
import pytest
from scipy.ndimage import convolve

from texrel.defaults import RELATION_RANGES
from texrel.errors import TexrelError
from texrel.features import DEFAULT, PRESETS, FeatureSpec, HistogramSpec
from texrel.histograms import gaussian_kernel, normalise, smooth
from texrel.relations import (
    RELATIONS,
    _colours,
    _pairwise,
    relation_histograms,
    relation_values,
)


def plates(gap=0.15, n=20):
    """Two parallel square plates ``gap`` apart, normals pointing outwards."""
    g = np.linspace(-0.05, 0.05, n)
    x, y = (a.ravel() for a in np.meshgrid(g, g))
    low = np.column_stack([x, y, np.zeros_like(x)])
    high = low + np.array([0.0, 0.0, gap])
    pts = np.vstack([low, high])
    normals = np.vstack(
        [np.tile([0.0, 0.0, -1.0], (len(x), 1)), np.tile([0.0, 0.0, 1.0], (len(x), 1))]
    )
    return pts, normals, np.full((len(pts), 3), 0.5)


def test_parallel_plates_give_the_180_degree_minus_150_mm_peak():
    pts, normals, rgb = plates()
    (hist,) = relation_histograms(pts, normals, rgb, [(("angle", "normal_distance"), 60)])
    n = len(pts) // 2
    cross, within = n * n, 2 * n * (n - 1) // 2
    assert hist.sum() == cross + within
    a_bin = 59  # 177-180 deg
    d_bin = int((-150 - RELATION_RANGES["normal_distance"][0]) / 600 * 60)  # -150 mm
    assert hist[a_bin, d_bin] == cross
    assert hist[0, 30] == within  # coplanar pairs: angle 0, normal distance 0


def test_a_plane_gives_angle_zero_only():
    pts, normals, rgb = plates()
    half = len(pts) // 2
    (hist,) = relation_histograms(pts[:half], normals[:half], rgb[:half], [(("angle",), 18)])
    assert hist[0] == hist.sum() > 0


@pytest.mark.parametrize(
    "names",
    [
        ("angle",),
        ("distance", "normal_distance"),
        ("L", "a", "b"),
        ("H",),
        ("S", "V"),
        ("angle", "distance"),
    ],
)
def test_histograms_equal_numpy_on_all_pair_values(names):
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(300, 3)) * 0.06
    normals = rng.normal(size=(300, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    rgb = rng.random((300, 3))
    (hist,) = relation_histograms(pts, normals, rgb, [(names, 7)])
    values = np.column_stack([relation_values(r, pts, normals, rgb) for r in names])
    ref, _ = np.histogramdd(
        values, bins=[7] * len(names), range=[RELATION_RANGES[r] for r in names]
    )
    assert np.array_equal(hist, ref)


def _texlets(n, seed, clipped=False):
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(n, 3)) * 0.06
    normals = rng.normal(size=(n, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    rgb = rng.random((n, 3))
    if clipped:  # a quarter saturated as calibration clips them: hues 0, 60, ..., greys
        rgb[: n // 4] = np.clip(rgb[: n // 4] * 1.6 - 0.3, 0, 1)
    return pts, normals, rgb


@pytest.mark.parametrize("bins", [1, 2, 3, 7, 10, 60])
@pytest.mark.parametrize("n", [2, 3, 400])
def test_colour_means_counted_without_pairs_equal_every_pair(n, bins):
    # the sorted counting of 1-D colour histograms against the pairwise kernel,
    # with saturated colours (exact hues, opposite ones, means on bin edges) among
    # them, and against numpy on every pair's value (whose arctan2 rounds a mean on
    # an edge either way, so on colours with none there)
    pts, normals, rgb = _texlets(n, n + bins, clipped=True)
    for name in "LabHSV":
        (fast,) = relation_histograms(pts, normals, rgb, [((name,), bins)])
        (paired,) = _pairwise(pts, normals, _colours(rgb), [((name,), bins)], None)
        assert np.array_equal(fast, paired), name
    pts, normals, rgb = _texlets(n, n + bins)
    for name in "LabHSV":
        (fast,) = relation_histograms(pts, normals, rgb, [((name,), bins)])
        values = relation_values(name, pts, normals, rgb)
        ref, _ = np.histogram(values, bins, RELATION_RANGES[name])
        assert np.array_equal(fast, ref), name


def test_opposite_hues_average_to_90_degrees_past_the_smaller():
    rgb = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 1.0], [0.0, 0.0, 1.0], [1.0, 1.0, 0.0]])
    pts, normals = np.zeros((4, 3)), np.tile([0.0, 0.0, 1.0], (4, 1))
    # hues 0, 180, 240, 60: pairs (0, 180) -> 90 and (60, 240) -> 150
    values = relation_values("H", pts[:2], normals[:2], rgb[:2])
    assert np.allclose(values, [90.0])
    (h,) = relation_histograms(pts, normals, rgb, [(("H",), 12)])
    (k,) = _pairwise(pts, normals, _colours(rgb), [(("H",), 12)], None)
    assert np.array_equal(h, k) and h[3] == 1 and h[5] >= 1


def test_values_just_outside_a_range_are_not_counted():
    # two texlets facing away along z: normal distance = -1000 * gap mm
    normals = np.array([[0.0, 0.0, -1.0], [0.0, 0.0, 1.0]])
    rgb = np.full((2, 3), 0.5)
    for gap, counted in ((0.3005, 0), (0.2995, 1)):
        pts = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, gap]])
        (h,) = relation_histograms(pts, normals, rgb, [(("normal_distance",), 12)])
        assert h.sum() == counted and (counted == 0 or h[0] == 1), gap


def test_hue_is_averaged_on_the_circle():
    rgb = np.array([[1.0, 0.0, 0.17], [1.0, 0.17, 0.0]])  # hues near 350 and 10 degrees
    (h,) = relation_values("H", np.zeros((2, 3)), np.tile([0, 0, 1.0], (2, 1)), rgb)
    assert min(h, 360 - h) < 1.0


def test_histograms_are_pose_invariant():
    rng = np.random.default_rng(1)
    pts = rng.normal(size=(400, 3)) * 0.05
    normals = rng.normal(size=(400, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    rgb = rng.random((400, 3))
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    R = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    a = DEFAULT.signature(pts, normals, rgb)
    b = DEFAULT.signature(pts @ R.T + [0.3, -0.2, 0.5], normals @ R.T, rgb)
    assert np.abs(a - b).max() < 1e-3  # only pairs on a bin edge may move


def test_smoothing_equals_an_explicit_nd_convolution():
    rng = np.random.default_rng(2)
    for dims, sigma in ((1, 1.0), (2, 0.5), (3, 0.8)):
        hist = rng.random((9,) * dims)
        k = gaussian_kernel(sigma)
        kernel = k
        for _ in range(dims - 1):
            kernel = np.multiply.outer(kernel, k)
        ref = convolve(hist, kernel, mode="constant", cval=0.0)
        assert np.allclose(smooth(hist, sigma), ref, atol=1e-12)
        stack = np.stack([hist, 2 * hist, np.zeros_like(hist)])  # each smoothed on its own
        assert np.allclose(smooth(stack, sigma, batch=True), [ref, 2 * ref, 0 * ref], atol=1e-12)
    assert np.array_equal(smooth(hist, 0.0), hist)


def test_normalised_histograms_do_not_depend_on_the_texlet_count():
    pts, normals, rgb = plates(n=16)
    dense = plates(n=32)
    spec = FeatureSpec("t", (HistogramSpec(("angle", "normal_distance"), 12),))
    a, b = spec.signature(pts, normals, rgb), spec.signature(*dense)
    assert a.sum() == pytest.approx(1.0) and b.sum() == pytest.approx(1.0)
    assert np.abs(a - b).max() < 0.02
    assert normalise(np.zeros(4)).sum() == 0


def test_feature_specs_round_trip_and_validate():
    for spec in PRESETS.values():
        assert FeatureSpec.from_dict(spec.to_dict()) == spec
    assert DEFAULT.size == 6 * 10 + 12 * 12 and PRESETS["paper"].size == 3 * 10 + 12 * 12
    assert len(DEFAULT.signature(*plates())) == DEFAULT.size
    with pytest.raises(TexrelError, match="relations must be"):
        HistogramSpec(("colourfulness",), 10)
    with pytest.raises(TexrelError, match="bins >= 1"):
        HistogramSpec(("L",), 0)
    with pytest.raises(TexrelError, match="at least 2 texlets"):
        DEFAULT.signature(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)))
    with pytest.raises(TexrelError, match="bad feature spec"):
        FeatureSpec.from_dict({"name": "x"})
    assert set(RELATIONS) == set(RELATION_RANGES)

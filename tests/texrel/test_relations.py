import numpy as np
import pytest
from scipy.ndimage import convolve
from scipy.spatial.transform import Rotation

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
    # 8-bit colours and their means over a few pixels, as raw texlets have them:
    # many pairs' means lie on a bin edge to rounding, where the kernel's own
    # rounding decides, and greys repeat one hue (0) and one saturation (0)
    rng = np.random.default_rng(n * bins)
    pixels = rng.integers(1, 5, (n, 1))
    for rgb in (
        rng.integers(0, 256, (n, 3)) / 255.0,
        rng.integers(0, 255 * pixels + 1, (n, 3)) / (255.0 * pixels),  # means of 1-4 pixels
        np.repeat(rng.integers(0, 256, (n, 1)), 3, axis=1) / 255.0,
    ):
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


def test_a_signature_is_its_histograms_made_one_by_one():
    # histograms of one shape and sigma are rebinned, normalised and smoothed
    # together: the same to the bit as each on its own, a missing object NaN
    pts, normals, rgb = _texlets(300, 3)
    spec = PRESETS["texrel"]
    alone = [FeatureSpec(h.name, (h,)).signature(pts, normals, rgb) for h in spec.histograms]
    assert np.array_equal(spec.signature(pts, normals, rgb), np.concatenate(alone))
    groups = spec.groups()
    counts = relation_histograms(pts, normals, rgb, groups)
    rows = {
        g: np.stack([c.ravel(), np.full(c.size, np.nan)])
        for g, c in zip(groups, counts, strict=True)
    }
    both = spec.from_counts(rows)
    assert np.array_equal(both[0], np.concatenate(alone)) and np.isnan(both[1]).all()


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


def test_a_normal_makes_0_degrees_with_itself_and_180_with_its_opposite():
    # closed form: n·n = 1 and n·(-n) = -1, which rounding can put just past +-1
    rng = np.random.default_rng(4)
    normals = rng.normal(size=(30, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    rgb = np.full((3, 3), 0.5)
    for n in normals:
        angles = relation_values("angle", np.zeros((3, 3)), np.array([n, n, -n]), rgb)
        assert angles == pytest.approx([0.0, 180.0, 180.0], abs=1e-5)  # pairs 01, 02, 12


def test_hue_means_of_the_six_primary_and_secondary_hues():
    # red, yellow, green, cyan, blue, magenta: hues 0, 60, ..., 300 (HSV); each
    # pair's mean by hand: the midpoint of the shorter arc, of opposite hues the
    # smaller plus 90 (the module's definition)
    rgb = np.array([[1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 1, 1], [0, 0, 1], [1, 0, 1]], float)
    hues = [0.0, 60.0, 120.0, 180.0, 240.0, 300.0]
    want = []
    for i in range(6):
        for j in range(i + 1, 6):
            lo, hi = hues[i], hues[j]
            if hi - lo < 180:
                want.append(lo + (hi - lo) / 2)
            elif hi - lo > 180:
                want.append((hi + (360 - hi + lo) / 2) % 360)
            else:
                want.append(lo + 90)
    got = relation_values("H", np.zeros((6, 3)), np.tile([0.0, 0.0, 1.0], (6, 1)), rgb)
    assert np.abs((got - np.array(want) + 180) % 360 - 180).max() < 1e-9


def test_relation_values_of_float32_texlets_are_float64():
    # the documented float64 result, against float64 values by an explicit loop
    rng = np.random.default_rng(5)
    pts = (rng.normal(size=(6, 3)) * 0.05).astype(np.float32)
    normals = rng.normal(size=(6, 3))
    normals = (normals / np.linalg.norm(normals, axis=1, keepdims=True)).astype(np.float32)
    p, n = pts.astype(np.float64), normals.astype(np.float64)
    pairs = [(i, j) for i in range(6) for j in range(i + 1, 6)]
    want = {
        "distance": [1000 * np.sqrt(np.sum((p[j] - p[i]) ** 2)) for i, j in pairs],
        "normal_distance": [
            1000 * min(np.dot(p[j] - p[i], n[i]), np.dot(p[i] - p[j], n[j])) for i, j in pairs
        ],
        "angle": [np.degrees(np.arccos(np.clip(np.dot(n[i], n[j]), -1, 1))) for i, j in pairs],
    }
    for name, ref in want.items():
        got = relation_values(name, pts, normals, np.full((6, 3), 0.5))
        assert got.dtype == np.float64, name
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12, err_msg=name)


def test_float32_texlets_are_binned_by_their_double_precision_relations():
    # point clouds often come as float32: each pair is binned by its relation
    # recomputed in float64 (float32 arithmetic moves pairs within ~1e-5 of an
    # edge across it); pairs 25 mm or 10 degrees apart, the edge of bins 0 and 1
    rng = np.random.default_rng(6)
    grey, up = np.full((2, 3), 0.5), np.float32([[0, 0, 1], [0, 0, 1]])
    for _ in range(100):
        p = rng.uniform(-0.1, 0.1, 3)
        u = rng.normal(size=3)
        pair = np.float32([p, p + 0.025 * u / np.linalg.norm(u)])
        d = 1000 * np.linalg.norm(pair[1].astype(np.float64) - pair[0].astype(np.float64))
        (h,) = relation_histograms(pair, up, grey, [(("distance",), 12)])  # 25 mm bins
        assert h[int(d // 25)] == 1, d
    for _ in range(100):
        a = rng.normal(size=3)
        a /= np.linalg.norm(a)
        axis = np.cross(a, rng.normal(size=3))  # normal to a
        turn = np.radians(10 + rng.uniform(-3e-5, 3e-5)) * axis / np.linalg.norm(axis)
        b = Rotation.from_rotvec(turn).apply(a)
        normals = np.float32([a, b])
        c = np.dot(normals[0].astype(np.float64), normals[1].astype(np.float64))
        angle = np.degrees(np.arccos(c))
        if abs(angle - 10) < 3e-6:  # the kernel's arccos is exact to 2e-8 rad (1.2e-6 deg)
            continue
        (h,) = relation_histograms(np.zeros((2, 3)), normals, grey, [(("angle",), 18)])
        assert h[int(angle // 10)] == 1, angle


def test_counts_do_not_depend_on_numba_s_thread_count(monkeypatch):
    # the default chunking (numba's thread count x 4) against np.histogram of every pair
    import numba

    pts, normals, rgb = _texlets(40, 7)
    ref, _ = np.histogram(relation_values("distance", pts, normals, rgb), 7, (0.0, 300.0))
    for threads in (1, 2, 8, 64):
        monkeypatch.setattr(numba, "get_num_threads", lambda t=threads: t)
        (h,) = relation_histograms(pts, normals, rgb, [(("distance",), 7)])
        assert np.array_equal(h, ref), threads

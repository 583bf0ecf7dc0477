"""Histogram normalisation, rebinning and the Gaussian kernel (texrel.histograms)
against values worked by hand."""

import warnings

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter1d

from texrel.errors import TexrelError
from texrel.histograms import gaussian_kernel, normalise, rebin, smooth


def test_normalise_divides_each_histogram_by_its_own_sum():
    hist = np.array([[1.0, 3.0], [0.0, 4.0]])
    assert normalise(hist).tolist() == [[0.125, 0.375], [0.0, 0.5]]
    stack = np.array([[[1.0, 3.0], [0.0, 4.0]], [[2.0, 2.0], [0.0, 0.0]]])
    assert normalise(stack, batch=True).tolist() == [
        [[0.125, 0.375], [0.0, 0.5]],
        [[0.5, 0.5], [0.0, 0.0]],
    ]
    assert normalise(stack, batch=True).dtype == np.float64


def test_normalise_keeps_empty_rows_zero_and_missing_rows_nan():
    rows = np.array([[0.0, 0.0, 0.0], [np.nan, np.nan, np.nan], [1.0, 0.0, 1.0]])
    out = normalise(rows, batch=True)
    assert out[0].tolist() == [0.0, 0.0, 0.0]
    assert np.isnan(out[1]).all()
    assert out[2].tolist() == [0.5, 0.0, 0.5]
    # integer counts come back as float shares
    assert normalise(np.array([1, 1, 2])).tolist() == [0.25, 0.25, 0.5]
    # a total below one (smoothed or already normalised) is divided all the same
    assert normalise(np.array([0.125, 0.375])).tolist() == [0.25, 0.75]


def test_rebin_sums_neighbouring_bins_on_every_axis():
    counts = np.arange(16.0).reshape(4, 4)
    # 2x2 blocks: 0+1+4+5, 2+3+6+7, 8+9+12+13, 10+11+14+15
    assert rebin(counts, 2).tolist() == [[10.0, 18.0], [42.0, 50.0]]
    assert rebin(counts, 4).tolist() == counts.tolist()
    assert rebin(counts, 1).tolist() == [[120.0]]
    assert rebin(np.arange(6.0), 3).tolist() == [1.0, 5.0, 9.0]
    stack = np.stack([counts, 2 * counts])
    assert rebin(stack, 2, batch=True).tolist() == [
        [[10.0, 18.0], [42.0, 50.0]],
        [[20.0, 36.0], [84.0, 100.0]],
    ]
    with pytest.raises(TexrelError, match="3 bins do not divide 4"):
        rebin(counts, 3)


@pytest.mark.parametrize("sigma", [0.5, 1.0, 2.0])
def test_gaussian_kernel_spans_three_sigma_and_sums_to_one(sigma):
    k = gaussian_kernel(sigma)
    r = int(3 * sigma + 0.5)  # §III-G's 3-sigma rule, rounded half up
    assert len(k) == 2 * r + 1
    assert k.sum() == pytest.approx(1.0, abs=1e-15)
    x = np.arange(-r, r + 1)
    expected = np.exp(-(x**2) / (2 * sigma**2))
    np.testing.assert_allclose(k, expected / expected.sum(), rtol=1e-12)
    assert np.array_equal(k, k[::-1])


def test_normalise_divides_float32_counts_in_float64():
    # the documented float64 result: 1/3 and 2/3 to double precision
    out = normalise(np.array([1.0, 2.0], np.float32))
    assert out.dtype == np.float64 and out.tolist() == [1 / 3, 2 / 3]
    rows = normalise(np.array([[1.0, 2.0], [0.0, 0.0]], np.float32), batch=True)
    assert rows.dtype == np.float64 and rows.tolist() == [[1 / 3, 2 / 3], [0.0, 0.0]]


def test_normalise_of_empty_histograms_warns_of_nothing():
    # an empty histogram (0 / 0) is an expected input, answered 0 without a warning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert normalise(np.zeros(3)).tolist() == [0.0, 0.0, 0.0]
        out = normalise(np.array([[0.0, 0.0], [1.0, 3.0]]), batch=True)
    assert out.tolist() == [[0.0, 0.0], [0.25, 0.75]]


def test_rebin_of_integer_counts_gives_float64():
    # the documented float64 result, sums as worked by hand
    out = rebin(np.arange(6), 3)
    assert out.dtype == np.float64 and out.tolist() == [1.0, 5.0, 9.0]


def test_smoothing_integer_counts_equals_the_float_convolution():
    # np.convolve with the 3-sigma kernel on float64; integer counts must not be
    # truncated to integers
    counts = np.array([0, 0, 0, 3, 1, 0, 0, 0, 0])
    ref = np.convolve(counts.astype(np.float64), gaussian_kernel(1.0), mode="same")
    out = smooth(counts, 1.0)
    assert out.dtype == np.float64 and np.allclose(out, ref, atol=1e-12)
    same = smooth(counts, 0.0)
    assert same.dtype == np.float64 and same.tolist() == counts.tolist()


@pytest.mark.parametrize("sigma", [0.3, 0.5, 1.0, 1.5, 2.0])
def test_smoothing_is_scipys_gaussian_filter_to_the_bit(sigma):
    # scipy.ndimage.gaussian_filter1d along each histogram axis, zero outside,
    # truncated at 3 sigma: the same doubles, one histogram or a batch
    rng = np.random.default_rng(4)
    for shape, batch in (
        ((10,), False),
        ((12, 12), False),
        ((5, 7, 7), True),
        ((3, 6, 6, 6), True),
    ):
        hist = rng.integers(0, 40, shape).astype(np.float64)
        ref = hist
        for axis in range(int(batch), hist.ndim):
            ref = gaussian_filter1d(ref, sigma, axis=axis, mode="constant", truncate=3.0)
        assert smooth(hist, sigma, batch=batch).tobytes() == ref.tobytes()

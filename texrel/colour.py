"""Colour spaces, the ColorChecker reference and colour calibration (paper §III-C, E).

sRGB transfer functions (IEC 61966-2-1); CIELAB (D65 white, as the paper
prescribes for sRGB sensors) and HSV; the ColorChecker Classic 24 reference
colours, from colour-science's published xyY values under D50 adapted to
sRGB's D65 white with the Bradford transform; and two calibrations:

- ``paper``: a normalisation that maps the observed black and white patches
  to m and 255 − m (eq. 1), then a 3×3 least-squares colour matrix (eq. 2),
  both on the 8-bit sRGB values;
- ``linear`` (the default): an affine map of linear RGB (3×3 matrix and
  offset), fitted by least squares weighted by 1/√(reference luminance).
  Exposure, the light's colour and the sensor's colour mixing are linear in
  linear RGB, so this undoes them on dark colours too, where an 8-bit-space
  fit leaves a cast of the light's colour.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit

import texrel.jit  # noqa: F401  (numba's threading layer)
from texrel.defaults import (
    CALIBRATION,
    CALIBRATION_MARGIN,
    CALIBRATION_WINDOW,
    CHART_FIT,
    CHART_SEARCH,
    CHECKER_MIN_PATCHES,
    CHECKER_OCCLUSION,
)
from texrel.errors import TexrelError

__all__ = [
    "CALIBRATIONS",
    "CHECKER_BLACK",
    "CHECKER_NAME",
    "CHECKER_WHITE",
    "Calibration",
    "LinearCalibration",
    "calibrate",
    "calibration_from_params",
    "can_calibrate",
    "chart_offset",
    "check_method",
    "checker_reference",
    "correct_colours",
    "fit_calibration",
    "fit_linear_calibration",
    "linear_to_srgb",
    "patches_in_frame",
    "patches_seen",
    "read_patches",
    "reference_srgb8",
    "srgb_to_hsv",
    "srgb_to_lab",
    "srgb_to_linear",
    "uncalibrated",
]

CHECKER_NAME = "ColorChecker24 - After November 2014"
CHECKER_WHITE, CHECKER_BLACK = 18, 23  # white 9.5 and black 2 in chart order


def srgb_to_linear(c) -> np.ndarray:
    """sRGB-encoded values in [0, 1] to linear light, same shape."""
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(c) -> np.ndarray:
    """Linear light in [0, 1] to sRGB-encoded values, same shape (clipped to [0, 1])."""
    c = np.clip(np.asarray(c, dtype=np.float64), 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)


@lru_cache(maxsize=1)
def _reference() -> tuple[tuple[str, ...], np.ndarray]:
    import colour

    chart = colour.CCS_COLOURCHECKERS[CHECKER_NAME]
    xyY = np.array(list(chart.data.values()))
    rgb = colour.XYZ_to_RGB(
        colour.xyY_to_XYZ(xyY),
        colour.RGB_COLOURSPACES["sRGB"],
        illuminant=chart.illuminant,
        chromatic_adaptation_transform="Bradford",
        apply_cctf_encoding=False,
    )
    rgb = np.clip(rgb, 0.0, 1.0)
    rgb.setflags(write=False)
    return tuple(chart.data), rgb


def checker_reference() -> tuple[tuple[str, ...], np.ndarray]:
    """Names and linear sRGB (D65) reflectances of the 24 patches.

    Returns
    -------
    names : tuple of 24 str, in chart order (dark skin ... black 2).
    rgb : (24, 3) float64, linear, read-only.
    """
    return _reference()


# ---------------------------------------------------------------- colour spaces

_SRGB_TO_XYZ = np.array(
    [
        [0.4124564, 0.3575761, 0.1804375],
        [0.2126729, 0.7151522, 0.0721750],
        [0.0193339, 0.1191920, 0.9503041],
    ]
)  # IEC 61966-2-1, D65
_D65 = _SRGB_TO_XYZ.sum(axis=1)  # the white point (Y = 1)


def srgb_to_lab(rgb) -> np.ndarray:
    """sRGB in [0, 1] to CIELAB with the D65 white (paper §III-E).

    Parameters
    ----------
    rgb : (..., 3) float

    Returns
    -------
    (..., 3) float64: L in [0, 100], a and b roughly in [-128, 127].
    """
    xyz = srgb_to_linear(rgb) @ _SRGB_TO_XYZ.T / _D65
    eps, kappa = 216 / 24389, 24389 / 27
    f = np.where(xyz > eps, np.cbrt(xyz), (kappa * xyz + 16) / 116)
    return np.stack(
        [116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]), 200 * (f[..., 1] - f[..., 2])],
        axis=-1,
    )


def srgb_to_hsv(rgb) -> np.ndarray:
    """(..., 3) sRGB in [0, 1] to (..., 3) float64 HSV: hue in degrees
    [0, 360), saturation and value in [0, 1] (as OpenCV's float conversion)."""
    rgb = np.asarray(rgb, dtype=np.float64)
    return _hsv(np.ascontiguousarray(rgb.reshape(-1, 3))).reshape(rgb.shape)


@njit(cache=True)
def _hsv(rgb):
    """HSV of (n, 3) float64 sRGB in one pass: IEEE arithmetic without fast
    math, so the values are those of the formulas over whole arrays (the sign
    of a zero aside). Of a grey the hue is 0, of black the saturation too; a
    colour with a NaN gives NaN hue and value, saturation 0."""
    out = np.empty_like(rgb)
    for p in range(rgb.shape[0]):
        r, g, b = rgb[p, 0], rgb[p, 1], rgb[p, 2]
        if np.isnan(r + g + b):
            out[p, 0], out[p, 1], out[p, 2] = np.nan, 0.0, np.nan
            continue
        v = max(r, g, b)
        c = v - min(r, g, b)
        if c == 0:  # the first case that holds
            h = 0.0
        elif v == r:
            h = np.mod((g - b) / c, 6.0)
        elif v == g:
            h = (b - r) / c + 2.0
        else:
            h = (r - g) / c + 4.0
        out[p, 0] = np.mod(60.0 * h, 360.0)
        out[p, 1] = c / v if v > 0 else 0.0
        out[p, 2] = v
    return out


# ---------------------------------------------------------------- calibration (§III-C)


@dataclass(frozen=True)
class Calibration:
    """Colour correction of one sensor after the paper's eqs. (1) and (2).

    Eq. (1) normalises the image so that the observed black patch's grey is
    ``m`` and the white one's ``255 - m``; eq. (2) maps the result with a 3×3
    matrix ``M``, fitted by least squares to the reference colours
    normalised the same way (their own black to ``m``, white to ``255 - m``).
    Anchoring both ends of the grey axis in both spaces leaves ``M`` the
    colour mixing; undoing the reference's normalisation gives sRGB values
    on the chart's scale: ``I_c = (M (s I + t) - t_ref) / s_ref``.

    Attributes
    ----------
    s, t : float
        Image normalisation (eq. 1).
    M : (3, 3) float64
        Colour matrix (eq. 2).
    s_ref, t_ref : float
        The reference colours' normalisation.
    """

    s: float
    t: float
    M: np.ndarray
    s_ref: float
    t_ref: float

    def correct(self, rgb: np.ndarray) -> np.ndarray:
        """Corrected sRGB values (0-255, float) of (..., 3) observed values."""
        normalised = self.s * np.asarray(rgb, np.float64) + self.t
        return (normalised @ self.M.T - self.t_ref) / self.s_ref

    @property
    def params(self) -> np.ndarray:
        """(13,) float64: s, t, s_ref, t_ref and M row by row."""
        return np.concatenate([[self.s, self.t, self.s_ref, self.t_ref], self.M.ravel()])


@dataclass(frozen=True)
class LinearCalibration:
    """Affine colour correction in linear RGB: ``x' = [x, 1] W`` with ``x``
    the linearised sRGB value; the result is encoded back to sRGB.

    Attributes
    ----------
    W : (4, 3) float64
    """

    W: np.ndarray

    def correct(self, rgb: np.ndarray) -> np.ndarray:
        """Corrected sRGB values (0-255, float) of (..., 3) observed values."""
        x = srgb_to_linear(np.clip(np.asarray(rgb, np.float64) / 255.0, 0.0, 1.0))
        out = x @ self.W[:3] + self.W[3]
        return linear_to_srgb(np.clip(out, 0.0, 1.0)) * 255.0

    @property
    def params(self) -> np.ndarray:
        """(12,) float64: W row by row."""
        return self.W.ravel().copy()


def reference_srgb8() -> np.ndarray:
    """(24, 3) float64 sRGB values (0-255) of the chart's patches."""
    return linear_to_srgb(checker_reference()[1]) * 255.0


def _normalisation(patches: np.ndarray, margin: float) -> tuple[float, float]:
    """(s, t) of eq. (1): black grey -> m, white grey -> 255 - m.

    (The paper prints t = m - b_o; mapping b_o to m needs t = m - s·b_o.)
    """
    white, black = patches[CHECKER_WHITE].mean(), patches[CHECKER_BLACK].mean()
    s = (255.0 - 2 * margin) / (white - black)
    return float(s), float(margin - s * black)


def _patches(observed, seen=None) -> tuple[np.ndarray, np.ndarray]:
    """The observed patches (24, 3) and which to fit on (24,) bool, checked."""
    observed = np.asarray(observed, np.float64)
    seen = np.ones(24, bool) if seen is None else np.asarray(seen, bool)
    if observed.shape != (24, 3) or seen.shape != (24,):
        raise TexrelError(f"calibration needs 24 patch colours, got {observed.shape}")
    if seen.sum() < CHECKER_MIN_PATCHES or not np.all(np.isfinite(observed[seen])):
        raise TexrelError(
            f"calibration needs {CHECKER_MIN_PATCHES} or more finite patch colours, "
            f"got {int(np.isfinite(observed[seen]).all(axis=1).sum())}"
        )
    if seen[[CHECKER_WHITE, CHECKER_BLACK]].all():
        white, black = observed[CHECKER_WHITE].mean(), observed[CHECKER_BLACK].mean()
        if white - black < 1.0:
            raise TexrelError(
                f"calibration: white patch ({white:.1f}) is not brighter than black ({black:.1f})"
            )
    return observed, seen


def fit_linear_calibration(observed: np.ndarray, seen=None) -> LinearCalibration:
    """Fit the linear-RGB affine map to the observed patch colours.

    Each patch's residual is weighted by 1/√(its reference luminance), so
    that dark patches count in proportion to how visible their errors are.

    Parameters
    ----------
    observed : (24, 3) float, mean sRGB (0-255) of each patch in the image.
    seen : (24,) bool, optional
        The patches to fit on (default all; at least ``CHECKER_MIN_PATCHES``).

    Returns
    -------
    LinearCalibration
    """
    observed, seen = _patches(observed, seen)
    reference = checker_reference()[1][seen]
    x = srgb_to_linear(np.clip(observed[seen] / 255.0, 0.0, 1.0))
    A = np.hstack([x, np.ones((len(x), 1))])
    w = 1.0 / np.sqrt(np.maximum(reference @ _SRGB_TO_XYZ[1], 1e-3))
    W, *_ = np.linalg.lstsq(A * w[:, None], reference * w[:, None], rcond=None)
    return LinearCalibration(W)


def fit_calibration(
    observed: np.ndarray, margin: float = CALIBRATION_MARGIN, seen=None
) -> Calibration:
    """Fit eqs. (1) and (2) to the observed patch colours.

    Parameters
    ----------
    observed : (24, 3) float, mean sRGB (0-255) of each patch in the image.
    margin : float
        ``m`` of eq. (1).
    seen : (24,) bool, optional
        The patches to fit on (default all); eq. (1) needs the white and
        black ones among them.

    Returns
    -------
    Calibration
    """
    observed, seen = _patches(observed, seen)
    if not seen[[CHECKER_WHITE, CHECKER_BLACK]].all():
        raise TexrelError("the paper's calibration needs the white and black patches")
    reference = reference_srgb8()
    s, t = _normalisation(observed, margin)
    s_ref, t_ref = _normalisation(reference, margin)
    M, *_ = np.linalg.lstsq(s * observed[seen] + t, s_ref * reference[seen] + t_ref, rcond=None)
    return Calibration(s, t, M.T, s_ref, t_ref)


CALIBRATIONS = {"paper": fit_calibration, "linear": fit_linear_calibration}


def calibrate(observed: np.ndarray, method: str = CALIBRATION, seen=None):
    """The ``method`` calibration (a key of :data:`CALIBRATIONS`) fitted to
    the patches, or to those ``seen`` (24,) bool."""
    check_method(method)
    return CALIBRATIONS[method](observed, seen=seen)


def can_calibrate(seen: np.ndarray, method: str) -> bool:
    """Whether ``method`` can be fitted to the patches ``seen`` (24,) bool:
    ``CHECKER_MIN_PATCHES`` of them, and for the paper's the white and black."""
    seen = np.asarray(seen, bool)
    needed = seen[[CHECKER_WHITE, CHECKER_BLACK]].all() if method == "paper" else True
    return bool(seen.sum() >= CHECKER_MIN_PATCHES and needed)


def check_method(method: str) -> None:
    """Raise TexrelError unless ``method`` is a key of :data:`CALIBRATIONS`."""
    if method not in CALIBRATIONS:
        raise TexrelError(f"calibration must be one of {list(CALIBRATIONS)}, got {method!r}")


def calibration_from_params(method: str, params: np.ndarray):
    """The calibration whose :attr:`params` are ``params``."""
    c = np.asarray(params, np.float64)
    if method == "paper" and c.shape == (13,):
        return Calibration(c[0], c[1], c[4:].reshape(3, 3), c[2], c[3])
    if method == "linear" and c.shape == (12,):
        return LinearCalibration(c.reshape(4, 3))
    raise TexrelError(f"bad {method!r} calibration parameters of shape {c.shape}")


def correct_colours(rgb: np.ndarray, calibration) -> np.ndarray:
    """(n, 3) sRGB colours in [0, 1] corrected by a calibration, clipped to [0, 1]."""
    return np.clip(calibration.correct(np.asarray(rgb) * 255.0) / 255.0, 0.0, 1.0)


def uncalibrated(view: str) -> str:
    """The message of a view whose checker cannot be read for calibration."""
    return f"view {view!r}: the colour checker is out of frame, so its colours cannot be calibrated"


def patches_in_frame(view, checker) -> np.ndarray:
    """(24,) bool: which checker patch centres lie in front of the view's
    camera and inside its image."""
    uv, z = view.camera.project(checker.centres)
    return (z > 0) & view.camera.in_image(uv)


def _projected_patches(cam, checker) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The patch centres' pixels (24, 2) and planar depths (24,) in a
    camera, and the patches' projected half-widths (24,) in pixels."""
    uv, z = cam.project(checker.centres)
    edge = cam.project(
        checker.centres + checker.patch_size / 2 * checker.world_from_checker[:3, 0]
    )[0]
    return uv, z, np.linalg.norm(edge - uv, axis=1)


def patches_seen(view, checker, occlusion: float = CHECKER_OCCLUSION) -> np.ndarray:
    """(24,) bool: which checker patches a view sees: their centres lie in
    front of the camera and inside its image and, in an RGBD view (stereo
    depth is not trusted for this), at most half the pixels of the patch's
    reading window (``CALIBRATION_WINDOW`` projected half-patches around its
    centre) read nearer than the patch by more than ``occlusion`` (m), as
    they do where an object stands in front of the chart. Pixels without a
    reading (the dark patches lose theirs to IR dropout, and the few left
    may be off by centimetres) count as seen."""
    seen = patches_in_frame(view, checker)
    if view.kind != "rgbd" or view.depth is None or not seen.any():
        return seen
    uv, z, half_patch = _projected_patches(view.camera, checker)
    half = np.maximum(np.floor(half_patch * CALIBRATION_WINDOW), 1)
    h, w = view.depth.shape
    out = seen.copy()
    for k in np.flatnonzero(seen):
        u, v, r = round(uv[k, 0]), round(uv[k, 1]), int(half[k])
        window = view.depth[max(v - r, 0) : min(v + r + 1, h), max(u - r, 0) : min(u + r + 1, w)]
        with np.errstate(invalid="ignore"):
            out[k] = np.mean(window < z[k] - occlusion) <= 0.5
    return out


def read_patches(view, checker) -> np.ndarray:
    """Mean sRGB (0-255) of each checker patch in a view.

    The patch centres are projected into the view, the chart is located
    near its projection (:func:`chart_offset`: a few mm of calibration error
    move it by pixels, enough to put a window across a patch border) and a
    square window of half the patch's projected size averaged around each.

    Parameters
    ----------
    view : texrel.capture.View
    checker : texrel.capture.CheckerGeometry

    Returns
    -------
    (24, 3) float64

    Raises
    ------
    TexrelError
        When a patch lies out of the frame or behind the camera.
    """
    seen = patches_in_frame(view, checker)
    if not seen.all():
        k = int(np.argmin(seen))
        raise TexrelError(f"view {view.camera.name!r}: colour checker patch {k} is out of frame")
    uv, _, half_patch = _projected_patches(view.camera, checker)
    centres = np.rint(uv).astype(int) + chart_offset(view.rgb, uv, half_patch)
    half = np.maximum(1, np.floor(half_patch * CALIBRATION_WINDOW)).astype(int)
    sums, _, n = _boxes(view.rgb, centres[None], half)
    return sums[0] / n[0, :, None]


def chart_offset(rgb: np.ndarray, uv: np.ndarray, half_patch: np.ndarray) -> np.ndarray:
    """(2,) int pixel shift (du, dv) of the chart from its projection.

    Among the shifts of at most :data:`CHART_SEARCH` px per axis, the one
    whose windows of :data:`CHART_FIT` projected half-patches around every
    patch centre are the most uniform (least summed colour variance): only
    there does each window lie inside its patch. Ties go to the smallest
    shift, so a chart where it is projected stays there.

    Parameters
    ----------
    rgb : (H, W, 3) uint8 image.
    uv : (24, 2) projected patch centres, px.
    half_patch : (24,) projected half patch sizes, px.
    """
    r = np.arange(-CHART_SEARCH, CHART_SEARCH + 1)
    shifts = np.stack(np.meshgrid(r, r, indexing="ij"), axis=-1).reshape(-1, 2)
    shifts = shifts[np.argsort(np.abs(shifts).sum(axis=1), kind="stable")]
    centres = np.rint(uv).astype(int)[None] + shifts[:, None]  # (S, 24, 2)
    half = np.maximum(1, np.floor(half_patch * CHART_FIT)).astype(int)
    sums, squares, n = _boxes(rgb, centres, half)
    n = n[..., None]
    variance = (squares / n - (sums / n) ** 2).sum(axis=(1, 2))
    return shifts[int(np.argmin(variance))]


def _boxes(rgb: np.ndarray, centres: np.ndarray, half: np.ndarray):
    """Per-channel sums and sums of squares (S, 24, 3) and pixel counts
    (S, 24) of the windows of half-width ``half`` (24,) around ``centres``
    (S, 24, 2), clipped to the image, from integral images of the part of
    the image the windows cover (the sums are whole numbers: exact either way)."""
    import cv2

    h, w = rgb.shape[:2]
    u, v = centres[..., 0], centres[..., 1]
    v0, v1 = np.clip(v - half, 0, h), np.clip(v + half + 1, 0, h)
    u0, u1 = np.clip(u - half, 0, w), np.clip(u + half + 1, 0, w)
    top, left = int(v0.min()), int(u0.min())
    crop = rgb[top : int(v1.max()), left : int(u1.max())]
    v0, v1, u0, u1 = v0 - top, v1 - top, u0 - left, u1 - left
    integral, squared = cv2.integral2(np.ascontiguousarray(crop), sdepth=cv2.CV_64F)
    w1 = integral.shape[1]  # the corners as rows of the flattened integral images
    corners = (v1 * w1 + u1, v0 * w1 + u1, v1 * w1 + u0, v0 * w1 + u0)

    def box(img):
        a, b, c, d = (img.reshape(-1, 3).take(k, axis=0) for k in corners)
        return a - b - c + d

    return box(integral), box(squared), np.maximum((v1 - v0) * (u1 - u0), 1)

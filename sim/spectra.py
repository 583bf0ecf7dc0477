"""Spectra on one wavelength grid: reflectances, illuminants, camera sensitivities.

The spectral colour model renders what a camera records as
``raw_c = Σ_λ ρ(λ) · E(λ) · S_c(λ)`` over :data:`WAVELENGTHS`, for a
surface's reflectance ρ, the light's spectrum E and the camera's channel
sensitivities S_c. Names follow one grammar, resolved with colour-science's
data:

- **reflectances**: a CSV file of ``wavelength_nm, reflectance`` rows, or
  ``collection/name`` from colour-science: ``ColorChecker N Ohta/dark skin``,
  ``BabelColor Average/...``, ``TCS/TCS01`` (CIE 13.3 test colour samples),
  ``VS/VS1`` (NIST CQS 9.0 samples). Colours given as sRGB become
  reflectances by Mallett & Yuksel's (2019) spectral primary decomposition:
  ρ = r·B_r + g·B_g + b·B_b for linear sRGB (r, g, b), smooth, within [0, 1]
  for any sRGB colour; under D65 it gives the colour back (within 0.3 % on
  this grid, whose 400-700 nm range cuts the basis' tails).
- **illuminants**: ``blackbody:<K>``, ``daylight:<K>`` (the CIE D series at
  that correlated colour temperature), or any colour-science illuminant
  (``D65``, ``A``, ``FL1``–``FL12``, ``LED-B1``…``LED-V2``, ...); each is
  scaled to luminance Y = 1 (CIE 1931 2°), so a light's ``intensity`` keeps
  its meaning whatever its spectrum.
- **cameras**: a colour-science camera (``Nikon 5100 (NPL)``,
  ``Sigma SDMerill (NPL)``; zero outside their measured range, as behind the
  camera's IR-cut and UV filters), or a CSV of ``wavelength_nm, r, g, b``
  covering the grid; scaled so that a perfect white under D65 gives green = 1.

This is the colour side of the paper's §III-B: the colour-checker
calibration it relies on is fitted on what such a camera records.
"""

from __future__ import annotations

import csv
from functools import lru_cache
from pathlib import Path

import numpy as np

from sim.defaults import (
    BLACKBODY_RANGE,
    DAYLIGHT_RANGE,
    METAMER_BOUNDS,
    METAMER_TERMS,
    SPECTRAL_RANGE,
)
from texrel.colour import srgb_to_linear
from texrel.errors import TexrelError

__all__ = [
    "COLLECTIONS",
    "WAVELENGTHS",
    "camera_raw",
    "camera_sensitivities",
    "colour_matrix",
    "developed",
    "illuminant",
    "mallett_basis",
    "metameric_twin",
    "reflectance",
    "reflectance_rgb",
    "spectrum_rgb",
    "srgb_reflectance",
    "white_balance",
    "xyz",
]

WAVELENGTHS = np.arange(SPECTRAL_RANGE[0], SPECTRAL_RANGE[1] + 1e-9, SPECTRAL_RANGE[2])

COLLECTIONS = ("ColorChecker N Ohta", "BabelColor Average", "TCS", "VS")
D65 = "D65"  # sRGB's white: the light under which object colours are given

_XYZ_TO_SRGB = np.array(
    [
        [3.2404542, -1.5371385, -0.4985314],
        [-0.9692660, 1.8760108, 0.0415560],
        [0.0556434, -0.2040259, 1.0572252],
    ]
)  # IEC 61966-2-1, D65


def _on_grid(wavelengths, values, outside: float | None = None) -> np.ndarray:
    """Values (..., n) sampled at ``wavelengths`` (n,), resampled on the grid:
    linear interpolation, constant (``outside`` None) or ``outside`` beyond
    the data."""
    values = np.atleast_2d(np.asarray(values, np.float64))
    w = np.asarray(wavelengths, np.float64)
    out = np.stack(
        [
            np.interp(WAVELENGTHS, w, v, *((outside, outside) if outside is not None else ()))
            for v in values
        ]
    )
    return out


def _sd(sd) -> np.ndarray:
    """(L,) a colour-science SpectralDistribution on the grid."""
    return _on_grid(sd.wavelengths, sd.values)[0]


def _read_csv(path: Path, columns: int) -> tuple[np.ndarray, np.ndarray]:
    try:
        with open(path, newline="") as f:
            rows = [r for r in csv.reader(f) if r and not r[0].lstrip().startswith("#")]
    except OSError as exc:
        raise TexrelError(f"{path}: cannot read ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise TexrelError(f"{path}: not a text CSV file") from None
    try:
        data = np.array([[float(v) for v in r] for r in rows if not _is_header(r)])
    except ValueError:
        raise TexrelError(f"{path}: every row must hold {columns} numbers") from None
    if data.ndim != 2 or data.shape[1] != columns or len(data) < 2:
        raise TexrelError(f"{path}: expected rows of {columns} numbers (wavelength first)")
    if not np.all(np.isfinite(data)):
        raise TexrelError(f"{path}: every value must be a finite number")
    w = data[:, 0]
    if np.any(np.diff(w) <= 0):
        raise TexrelError(f"{path}: wavelengths must increase")
    if w[0] > WAVELENGTHS[0] or w[-1] < WAVELENGTHS[-1]:
        raise TexrelError(
            f"{path}: must cover {WAVELENGTHS[0]:.0f}-{WAVELENGTHS[-1]:.0f} nm,"
            f" got {w[0]:g}-{w[-1]:g} nm"
        )
    return w, data[:, 1:].T


def _is_header(row) -> bool:
    try:
        float(row[0])
    except ValueError:
        return True
    return False


@lru_cache(maxsize=256)
def reflectance(name: str) -> np.ndarray:
    """(L,) float64 reflectance named ``name`` (see the module grammar), read-only.

    Raises
    ------
    TexrelError
        For an unknown name, an unreadable file or values outside [0, 1].
    """
    if name.lower().endswith(".csv"):
        w, v = _read_csv(Path(name), 2)
        rho = _on_grid(w, v)[0]
    else:
        collection, _, sample = name.partition("/")
        table = _collection(collection)
        if table is None or sample not in table:
            known = list(table) if table is not None else list(COLLECTIONS)
            raise TexrelError(f"unknown reflectance {name!r}; known: {known[:30]}")
        rho = _sd(table[sample])
    if rho.min() < 0 or rho.max() > 1:
        raise TexrelError(f"reflectance {name!r} leaves [0, 1] ({rho.min():.3g}-{rho.max():.3g})")
    rho.setflags(write=False)
    return rho


def _collection(name: str):
    import colour

    if name in COLLECTIONS[:2]:
        return colour.SDS_COLOURCHECKERS[name]
    if name == "TCS":
        return colour.quality.SDS_TCS["CIE 1995"]
    if name == "VS":
        return colour.quality.SDS_VS["NIST CQS 9.0"]
    return None


@lru_cache(maxsize=1)
def _mallett() -> np.ndarray:
    import colour

    basis = colour.recovery.MSDS_BASIS_FUNCTIONS_sRGB_MALLETT2019
    out = _on_grid(basis.wavelengths, basis.values.T)
    out.setflags(write=False)
    return out


def srgb_reflectance(srgb) -> np.ndarray:
    """Reflectances (..., L) of sRGB colours (..., 3) in [0, 1] (Mallett & Yuksel 2019)."""
    return srgb_to_linear(srgb) @ _mallett()


def mallett_basis() -> np.ndarray:
    """(3, L) float64 Mallett & Yuksel's basis: linear sRGB coefficients -> reflectance."""
    return _mallett()


@lru_cache(maxsize=1)
def _cmfs() -> np.ndarray:
    import colour

    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
    return _on_grid(cmfs.wavelengths, cmfs.values.T, 0.0)


@lru_cache(maxsize=64)
def illuminant(name: str) -> np.ndarray:
    """(L,) float64 spectrum of illuminant ``name``, scaled to Y = 1, read-only.

    Raises
    ------
    TexrelError
        For an unknown name, a blackbody outside :data:`BLACKBODY_RANGE` or a
        daylight outside :data:`DAYLIGHT_RANGE` (where the CIE D series is
        defined).
    """
    import colour

    kind, _, value = name.partition(":")
    if kind in ("blackbody", "daylight"):
        try:
            t = float(value)
        except ValueError:
            raise TexrelError(f"illuminant {name!r}: expected {kind}:<kelvin>") from None
        lo, hi = DAYLIGHT_RANGE if kind == "daylight" else BLACKBODY_RANGE
        if not lo <= t <= hi:
            raise TexrelError(f"illuminant {name!r}: temperature must be in {lo:g}-{hi:g} K")
        if kind == "blackbody":
            sd = colour.sd_blackbody(t, colour.SpectralShape(*SPECTRAL_RANGE))
        else:
            xy = colour.temperature.CCT_to_xy_CIE_D(t)
            sd = colour.sd_CIE_illuminant_D_series(xy)
    elif name in colour.SDS_ILLUMINANTS:
        sd = colour.SDS_ILLUMINANTS[name]
    else:
        known = [k for k in colour.SDS_ILLUMINANTS if not k.startswith("I")]
        raise TexrelError(
            f"unknown illuminant {name!r}; use blackbody:<K>, daylight:<K> or one of {known}"
        )
    e = _sd(sd)
    e = e / (e @ _cmfs()[1])
    e.setflags(write=False)
    return e


def xyz(reflectances, light: str = D65) -> np.ndarray:
    """CIE 1931 XYZ (..., 3) of reflectances (..., L) under ``light``; a perfect
    white has Y = 1."""
    return np.asarray(reflectances) * illuminant(light) @ _cmfs().T


def spectrum_rgb(light: str) -> np.ndarray:
    """(3,) linear sRGB of the light ``light`` itself, luminance 1 (the RGB
    colour model's light colour)."""
    XYZ = illuminant(light) @ _cmfs().T
    return _XYZ_TO_SRGB @ XYZ


def reflectance_rgb(reflectances) -> np.ndarray:
    """Linear sRGB (..., 3) of reflectances (..., L) under D65, sRGB's white:
    the colour the RGB model gives a surface."""
    return xyz(reflectances) @ _XYZ_TO_SRGB.T


@lru_cache(maxsize=16)
def camera_sensitivities(name: str) -> np.ndarray:
    """(3, L) float64 red, green, blue sensitivities of camera ``name``, read-only.

    Raises
    ------
    TexrelError
        For an unknown camera or an unreadable file.
    """
    if name.lower().endswith(".csv"):
        w, v = _read_csv(Path(name), 4)
        s = _on_grid(w, v, 0.0)
    else:
        import colour

        cameras = colour.characterisation.MSDS_CAMERA_SENSITIVITIES
        if name not in cameras:
            raise TexrelError(f"unknown camera {name!r}; known: {list(cameras)} or a CSV file")
        msds = cameras[name]
        s = _on_grid(msds.wavelengths, msds.values.T, 0.0)
    if s.min() < 0 or not np.all(s.max(axis=1) > 0):
        raise TexrelError(f"camera {name!r}: sensitivities must be >= 0, each channel > 0")
    s = s / (illuminant(D65) @ s[1])
    s.setflags(write=False)
    return s


def camera_raw(reflectances, light: str, camera: str) -> np.ndarray:
    """Raw camera signals (..., 3) of reflectances (..., L) under ``light``."""
    return np.asarray(reflectances) * illuminant(light) @ camera_sensitivities(camera).T


def white_balance(camera: str, light: str) -> np.ndarray:
    """(3,) gains that make a perfect white under ``light`` neutral (green 1)."""
    white = camera_raw(np.ones(len(WAVELENGTHS)), light, camera)
    return white[1] / white


@lru_cache(maxsize=16)
def colour_matrix(camera: str) -> np.ndarray:
    """(3, 3) camera-to-linear-sRGB matrix of the camera's image processor.

    Fitted as a camera maker does: white-balanced raw signals of the 190
    training reflectances of RAW to ACES (colour-science's
    ``read_training_data_rawtoaces_v1``) under D65 against their linear sRGB,
    by least squares with the rows constrained to sum to 1 (a white stays
    white). Neither the ColorChecker nor the held-out test samples are in
    that set.
    """
    from colour.characterisation import read_training_data_rawtoaces_v1

    train = read_training_data_rawtoaces_v1()
    rho = _on_grid(train.wavelengths, train.values.T)
    x = camera_raw(rho, D65, camera) * white_balance(camera, D65)
    y = reflectance_rgb(rho)
    kkt = np.zeros((4, 4))
    kkt[:3, :3], kkt[:3, 3], kkt[3, :3] = x.T @ x, 1.0, 1.0
    rows = [np.linalg.solve(kkt, np.append(x.T @ y[:, i], 1.0))[:3] for i in range(3)]
    m = np.array(rows)
    m.setflags(write=False)
    return m


def developed(reflectances, light: str, camera: str) -> np.ndarray:
    """Linear sRGB (..., 3) that ``camera`` delivers for reflectances (..., L)
    lit by ``light``: fixed white balance for D65, then its colour matrix,
    clipped to [0, 1] (the processor's output before the tone curve), noise free."""
    raw = camera_raw(reflectances, light, camera) * white_balance(camera, D65)
    return np.clip(raw @ colour_matrix(camera).T, 0.0, 1.0)


def metameric_twin(
    rho,
    camera: str,
    against: str,
    matched=(D65,),
    bounds=METAMER_BOUNDS,
    terms: int = METAMER_TERMS,
) -> np.ndarray:
    """A reflectance that the CIE 1931 observer sees as ``rho`` under D65 and
    ``camera`` sees as ``rho`` under each illuminant of ``matched``, but that
    ``camera`` sees as different as possible under ``against``.

    The twin is ``rho + b`` with ``b`` a metameric black: a combination of
    ``terms`` cosines over the grid (smooth, as pigment spectra are) that the
    observer's D65 response and the camera's responses under ``matched`` do
    not see (three equalities each). A light mixing the ``matched``
    illuminants (a preset's lamps and ambient) then shows the twin as ``rho``.
    For each of the six signed raw channel directions a linear programme
    maximises the raw difference under ``against`` with the twin kept within
    ``bounds``; the direction that moves the developed colour most (CIEDE2000)
    wins.

    Parameters
    ----------
    rho : (L,) reflectance.
    camera, against : camera and illuminant names.
    matched : sequence of illuminant names.
    bounds : (lo, hi) reflectance limits of the twin.
    terms : int, cosines in the smooth basis.

    Returns
    -------
    (L,) float64

    Raises
    ------
    TexrelError
        When no linear programme finds a twin within ``bounds``.
    """
    import colour
    from scipy.optimize import linprog

    rho = np.asarray(rho, np.float64)
    sens = camera_sensitivities(camera)
    seen = np.vstack([_cmfs() * illuminant(D65)] + [sens * illuminant(m) for m in matched])
    x = (WAVELENGTHS - WAVELENGTHS[0]) / np.ptp(WAVELENGTHS)
    cosines = np.stack([np.cos(np.pi * k * x) for k in range(terms)], axis=1)  # (L, K)
    lo, hi = bounds
    a_ub = np.vstack([cosines, -cosines])
    b_ub = np.concatenate([hi - rho, rho - lo])
    response = (cosines.T * illuminant(against)) @ camera_sensitivities(camera).T  # (K, 3)
    best, best_de = rho, 0.0
    for direction in np.vstack([np.eye(3), -np.eye(3)]):
        fit = linprog(
            -(response @ direction),
            a_ub,
            b_ub,
            seen @ cosines,
            np.zeros(len(seen)),
            bounds=(None, None),
        )
        if not fit.success:
            continue
        twin = rho + cosines @ fit.x
        lab = [
            colour.XYZ_to_Lab(
                colour.sRGB_to_XYZ(developed(r, against, camera), apply_cctf_decoding=False)
            )
            for r in (rho, twin)
        ]
        de = float(colour.delta_E(*lab, method="CIE 2000"))
        if de > best_de:
            best, best_de = twin, de
    if best_de == 0.0:
        raise TexrelError(f"no metameric twin within reflectances {bounds} under {against!r}")
    return best

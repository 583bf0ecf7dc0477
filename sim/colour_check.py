"""Colour calibration measured on the rendered cell (paper §III-C, eqs. 1–2).

Under every lighting preset, every camera of the cell photographs the
ColorChecker (Ohta's measured patch spectra) and, in the same place, two
charts of held-out samples: the CIE 13.3 test colour samples TCS01–14 and
the NIST CQS 9.0 samples VS1–15 (29 reflectances that are neither checker
patches nor in the set the cameras' colour matrices were fitted on). Each
calibration (none; the paper's eqs. 1–2; the project's linear one) is
fitted on that camera's checker image and applied to its held-out colours.
Errors are CIEDE2000 against references computed as the chart's published
values are: XYZ under D50, Bradford-adapted to D65, in sRGB. The images go
through the whole sensor model (exposure, noise, Bayer, lens, undistortion);
patch colours are read as the pipeline reads them
(:func:`texrel.colour.read_patches`).
"""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np

from sim import spectra
from sim.cell import check_lighting, photograph
from sim.cell_spec import COLOUR_MODELS, CellSpec
from sim.defaults import CHECKER_SPECTRA
from sim.render import RenderScene, create_renderer
from texrel.bop import write_bytes, write_json
from texrel.colour import (
    CALIBRATIONS,
    calibrate,
    checker_reference,
    correct_colours,
    linear_to_srgb,
    read_patches,
    srgb_to_lab,
)
from texrel.errors import TexrelError

__all__ = ["HELD_OUT", "METHODS", "held_out_reference", "measure", "report", "run"]

HELD_OUT = tuple(f"TCS/TCS{k:02d}" for k in range(1, 15)) + tuple(f"VS/VS{k}" for k in range(1, 16))
METHODS = ("none", *CALIBRATIONS)


def _spectra(names) -> np.ndarray:
    return np.array([spectra.reflectance(n) for n in names])


def held_out_reference() -> np.ndarray:
    """(29, 3) linear sRGB of the held-out samples, derived as the chart's
    reference is (XYZ under D50, Bradford to D65)."""
    import colour

    rho = _spectra(HELD_OUT)
    white = np.ones(len(spectra.WAVELENGTHS))
    xyz = colour.adaptation.chromatic_adaptation_VonKries(
        spectra.xyz(rho, "D50"), spectra.xyz(white, "D50"), spectra.xyz(white, "D65"), "Bradford"
    )
    return np.clip(colour.XYZ_to_sRGB(xyz, apply_cctf_encoding=False), 0.0, 1.0)


def _charts() -> list[np.ndarray]:
    """The held-out samples as 24-patch charts (the last padded with the
    checker's own patches, which are not scored)."""
    rho = _spectra(HELD_OUT)
    pad = _spectra(f"{CHECKER_SPECTRA}/{n}" for n in checker_reference()[0])
    first, rest = rho[:24], rho[24:]
    return [first, np.vstack([rest, pad[len(rest) :]])]


def _delta_e(srgb8: np.ndarray, reference_linear: np.ndarray) -> np.ndarray:
    import colour

    measured = srgb_to_lab(np.clip(srgb8 / 255.0, 0.0, 1.0))
    return colour.delta_E(
        measured, srgb_to_lab(linear_to_srgb(reference_linear)), method="CIE 2000"
    )


def _patch_colours(cell: CellSpec, preset: str, chart, renderer, seed: int) -> dict:
    """Mean sRGB (24, 3) of each patch in every view, by view name."""
    shot = photograph(RenderScene(cell, cell.lighting[preset], (), chart), renderer, seed)
    checker = cell.checker.geometry()
    return {v.camera.name: read_patches(v, checker) for v in shot.capture.undistorted().views}


def measure(cell: CellSpec, presets=None, seed: int = 0) -> dict:
    """Calibration residuals of every camera under every preset.

    Parameters
    ----------
    cell : CellSpec
        Must have a checker.
    presets : sequence of str or None
        Lighting presets (default: all of the cell's).
    seed : int
        Seeds the sensor noise (each chart image under each preset its own).

    Returns
    -------
    dict
        ``presets[preset][method][set]`` with ``set`` ``checker`` (the 24
        fitted patches) or ``held_out`` (the 29 samples): ``mean`` (over
        cameras of each camera's mean ΔE00), ``sd`` (across cameras),
        ``max`` (the worst sample of any camera) and ``by_camera`` (each
        camera's mean, in ``cameras`` order); plus ``cameras``,
        ``colour_model`` and ``held_out`` (the sample names).
    """
    if cell.checker is None:
        raise TexrelError(f"cell {cell.name!r} has no colour checker to calibrate on")
    if seed < 0:
        raise TexrelError(f"seed must be >= 0, got {seed}")
    presets = check_lighting(cell, presets if presets is not None else list(cell.lighting))
    renderer = create_renderer("raycast")
    chart_ref, held_ref = checker_reference()[1], held_out_reference()
    out = {}
    for preset in presets:
        # each chart image its own seed, by preset name (a subset of presets sees the same noise)
        seeds = np.random.SeedSequence([seed, zlib.crc32(preset.encode())]).generate_state(3)
        checker, *charts = (
            _patch_colours(cell, preset, chart, renderer, int(seeds[k]))
            for k, chart in enumerate([None, *_charts()])
        )
        rows = {m: {"checker": [], "held_out": []} for m in METHODS}
        for view, observed in checker.items():
            held = np.vstack([charts[0][view], charts[1][view][: len(HELD_OUT) - 24]])
            for method in METHODS:
                if method == "none":
                    fitted, tested = observed, held
                else:
                    cal = calibrate(observed, method)
                    fitted = correct_colours(observed / 255.0, cal) * 255.0
                    tested = correct_colours(held / 255.0, cal) * 255.0
                rows[method]["checker"].append(_delta_e(fitted, chart_ref))
                rows[method]["held_out"].append(_delta_e(tested, held_ref))
        out[preset] = {
            method: {
                name: {
                    "mean": float(np.mean([e.mean() for e in errs])),
                    "sd": float(np.std([e.mean() for e in errs])),
                    "max": float(np.max(errs)),
                    "by_camera": [float(e.mean()) for e in errs],
                }
                for name, errs in sets.items()
            }
            for method, sets in rows.items()
        }
    return {
        "colour_model": cell.colour.model,
        "cameras": list(checker),
        "held_out": list(HELD_OUT),
        "seed": seed,
        "presets": out,
    }


def report(results: dict) -> str:
    """Markdown table of :func:`measure`'s results."""
    lines = [
        f"# Colour calibration, measured ({results['colour_model']} colour model)",
        "",
        f"CIEDE2000 of the {len(results['cameras'])} cameras' colours after each calibration,"
        " fitted on that camera's image of the ColorChecker (24 patches) and tested on"
        f" {len(results['held_out'])} held-out reflectances (CIE 13.3 TCS01-14, NIST CQS 9.0"
        " VS1-15) photographed in the same place. mean ± sd: across cameras of each camera's"
        " mean; max: the worst sample of any camera. One image per chart, camera and preset"
        f" (noise seed {results['seed']}).",
        "",
        "| preset | calibration | checker mean ± sd | checker max | held-out mean ± sd"
        " | held-out max |",
        "|---|---|---|---|---|---|",
    ]
    for preset, methods in results["presets"].items():
        for method, sets in methods.items():
            c, h = sets["checker"], sets["held_out"]
            lines.append(
                f"| {preset} | {method} | {c['mean']:.2f} ± {c['sd']:.2f} | {c['max']:.2f}"
                f" | {h['mean']:.2f} ± {h['sd']:.2f} | {h['max']:.2f} |"
            )
    lines += [
        "",
        "Held-out mean by camera:",
        "",
        "| preset | calibration | " + " | ".join(results["cameras"]) + " |",
        "|---|---|" + "---|" * len(results["cameras"]),
    ]
    for preset, methods in results["presets"].items():
        for method, sets in methods.items():
            by = " | ".join(f"{e:.2f}" for e in sets["held_out"]["by_camera"])
            lines.append(f"| {preset} | {method} | {by} |")
    return "\n".join(lines) + "\n"


def run(cell: CellSpec, out: Path, model: str | None = None, seed: int = 0) -> dict:
    """Measure (with the colour ``model`` overriding the cell's) and write
    ``OUT/colour.json`` and ``OUT/colour.md``."""
    if model is not None:
        if model not in COLOUR_MODELS:
            raise TexrelError(f"colour model must be one of {list(COLOUR_MODELS)}, got {model!r}")
        cell = cell.with_colour(model=model)
    results = measure(cell, seed=seed)
    write_json(out / "colour.json", results)
    write_bytes(out / "colour.md", report(results).encode())
    return results

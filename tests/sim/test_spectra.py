"""The spectral colour model against colour-science's own integrals and CIEDE2000."""

import dataclasses
from pathlib import Path

import colour
import numpy as np
import pytest

from sim import spectra
from sim.cell import workspace
from sim.cell_spec import LightingSpec, LightSpec
from sim.colour_check import measure, report
from sim.placement.layouts import place_table
from sim.placement.physics import Placer
from sim.render import RenderScene, SceneObject, create_renderer
from sim.sensors.response import camera_response, expose, grey_world
from texrel.camera import Camera
from texrel.capture import View
from texrel.colour import CHECKER_WHITE, read_patches, srgb_to_lab
from texrel.errors import TexrelError

ROOT = Path(__file__).parents[2]
NIKON = "Nikon 5100 (NPL)"


def one_light(spectrum: str, ambient: float = 0.1) -> LightingSpec:
    light = LightSpec("area", (0.0, -0.3, 1.8), 12.0, spectrum, 0.6)
    return LightingSpec(spectrum, ambient, spectrum, (light,))


def down_camera(cell, name="kinect1") -> Camera:
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = [0.05, -0.02, 1.0]
    return Camera(name, cell.rgbd_cameras()[0].K, 640, 480, T)


def integral(sd, illuminant, observer) -> np.ndarray:
    """colour-science's Σ sd · illuminant · observer Δλ over the model's range, at 1 nm."""
    shape = colour.SpectralShape(400, 700, 1)
    return colour.sd_to_XYZ(
        sd.copy().align(shape),
        cmfs=observer.copy().align(shape),
        illuminant=illuminant.copy().align(shape),
        k=1,
        method="Integration",
    )


@pytest.mark.parametrize("light", ["D65", "FL2", "LED-B3", "A"])
def test_raw_of_a_flat_patch_is_the_spectral_integral(cell, light):
    # A matte table of TCS05's measured reflectance under one point light:
    # raw = ∫ρ E S dλ · P cosθ / (π d²), with E scaled to Y = 1 and S to a
    # green of 1 for a white under D65 (the model's units, sim/spectra.py).
    sample = colour.quality.SDS_TCS["CIE 1995"]["TCS05"]
    illuminant = colour.SDS_ILLUMINANTS[light]
    camera = colour.characterisation.MSDS_CAMERA_SENSITIVITIES[NIKON]
    observer = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
    ones = colour.sd_ones(colour.SpectralShape(400, 700, 1))
    d65 = colour.SDS_ILLUMINANTS["D65"]
    unit = integral(sample, illuminant, camera) / integral(ones, illuminant, observer)[1]
    unit /= integral(ones, d65, camera)[1] / integral(ones, d65, observer)[1]

    bare = dataclasses.replace(
        cell, checker=None, fixtures=(), table_spectrum="TCS/TCS05", table_finish=None
    )
    position, power = np.array([-0.3, 0.2, 1.5]), 2.0
    preset = LightingSpec(
        "one", 0.0, light, (LightSpec("point", tuple(position), power, light, 0.0),)
    )
    cam = down_camera(cell)
    out = create_renderer("raycast", shadows=False).render(RenderScene(bare, preset), cam)
    v, u = 240, 320
    point = cam.centre + out.depth[v, u] * cam.rays()[v, u]
    d = position - point
    geometry = power * (d[2] / np.linalg.norm(d)) / (np.pi * d @ d)
    assert out.rgb[v, u] == pytest.approx(unit * geometry, rel=0.01)


def developed_patch(cell, preset, cam, index, seed=0) -> np.ndarray:
    out = create_renderer("raycast").render(RenderScene(cell, preset), cam)
    effects = cell.effects.without(["lens"])  # the patch stays where the camera projects it
    img, _ = expose(
        out.rgb, camera_response(cell, cam.name), cell.sensors, effects, np.random.default_rng(seed)
    )
    return read_patches(View(cam, img, None, "stereo-left"), cell.checker.geometry())[index]


@pytest.mark.parametrize("light", ["D65", "FL11", "LED-B3", "blackbody:2900"])
def test_the_white_patch_is_neutral_after_white_balance(cell, light):
    # fixed white balance set for the light; no per-camera white-balance
    # error (the cell's spread models unit-to-unit differences)
    balanced = dataclasses.replace(
        cell.with_colour(white_balance_light=light),
        sensors=dataclasses.replace(cell.sensors, white_balance_error=0.0),
    )
    white = developed_patch(balanced, one_light(light), balanced.rgbd_cameras()[1], CHECKER_WHITE)
    _, a, b = srgb_to_lab(white / 255.0)
    assert abs(a) < 2 and abs(b) < 2, (light, a, b)


def test_grey_world_balances_a_grey_scene(cell):
    # the table and chart average near grey, so grey world lands near neutral
    # (the cell's orange robot arms in view would pull it off, as in a real cell)
    ideal = dataclasses.replace(
        cell, fixtures=(), sensors=dataclasses.replace(cell.sensors, white_balance_error=0.0)
    )
    auto_cell = ideal.with_colour(white_balance="grey_world")
    cam = auto_cell.rgbd_cameras()[1]
    fixed = developed_patch(ideal, cell.lighting["dark"], cam, 21)  # neutral 5
    auto = developed_patch(auto_cell, cell.lighting["dark"], cam, 21)
    chroma = [np.hypot(*srgb_to_lab(p / 255.0)[1:]) for p in (fixed, auto)]
    assert chroma[1] < 0.25 * chroma[0], chroma


def test_grey_world_keeps_each_cameras_white_balance_error(cell):
    auto = cell.with_colour(white_balance="grey_world")
    a, b = (camera_response(auto, n) for n in ("kinect1", "kinect2"))
    mean = np.array([0.3, 0.2, 0.1])
    assert a.white_balance(mean) == pytest.approx(grey_world(mean) * a.error)
    assert not np.allclose(a.white_balance(mean), b.white_balance(mean), rtol=0.01)


def mask_lab(cell, preset, spec, pose, cam, seed=3) -> np.ndarray:
    scene = RenderScene(cell, preset, (SceneObject(spec, pose),))
    out = create_renderer("raycast").render(scene, cam)
    img, _ = expose(
        out.rgb,
        camera_response(cell, cam.name),
        cell.sensors,
        cell.effects.without(["lens"]),
        np.random.default_rng(seed),
    )
    inside = out.instances == 1
    return srgb_to_lab(img[inside].mean(axis=0) / 255.0)


@pytest.mark.parametrize("base, twin", [(7, 8), (19, 18)])
def test_metamer_pairs_are_one_colour_in_the_bright_images_and_two_in_the_standard(
    cell, objects, base, twin
):
    # each pair in one pose (shading alike), rendered and exposed by every
    # Kinect: a metamer for the cell's own cameras under the bright preset
    # (D65 and 7500 K daylight), apart under the standard one (FL11)
    a, b = objects.get(base), objects.get(twin)
    assert a.family == b.family and a.dims == b.dims and a.colour.lower() == b.colour.lower()
    with Placer() as placer:
        (pose,), _ = place_table(placer, [a], workspace(cell), np.random.default_rng(base))
    for cam in cell.rgbd_cameras():
        de = {
            name: float(
                colour.delta_E(
                    *(mask_lab(cell, cell.lighting[name], s, pose, cam) for s in (a, b)),
                    method="CIE 2000",
                )
            )
            for name in ("bright", "standard")
        }
        assert de["bright"] <= 1.5 and de["standard"] >= 5, (cam.name, de)
    # the RGB model renders both from their D65 colour: the pair stays one colour
    rgb = cell.with_colour(model="rgb")
    cam = cell.rgbd_cameras()[1]
    same = colour.delta_E(
        *(mask_lab(rgb, cell.lighting["standard"], s, pose, cam) for s in (a, b)),
        method="CIE 2000",
    )
    assert same < 0.5


@pytest.mark.parametrize("name, base", [("light_grey", "#a6a6a6"), ("light_blue", "#6fb3e0")])
def test_the_shipped_metamers_are_what_their_header_says(name, base):
    path = ROOT / "scenes" / "spectra" / f"metamer_{name}.csv"
    rho = spectra.srgb_reflectance(np.array([int(base[i : i + 2], 16) for i in (1, 3, 5)]) / 255.0)
    twin = spectra.metameric_twin(rho, NIKON, "FL11", matched=("D65", "daylight:7500"))
    assert np.abs(spectra.reflectance(str(path)) - twin).max() < 1e-5
    # a metamer: the same XYZ under D65, the same raw signal under both
    # daylights, another spectrum
    assert spectra.xyz(twin) == pytest.approx(spectra.xyz(rho), abs=1e-9)
    for light in ("D65", "daylight:7500"):
        assert spectra.camera_raw(twin, light, NIKON) == pytest.approx(
            spectra.camera_raw(rho, light, NIKON), abs=1e-9
        )
    assert np.abs(twin - rho).max() > 0.2


def test_mallett_upsampling_gives_the_colour_back_under_d65():
    srgb = np.random.default_rng(0).uniform(0, 1, (50, 3))
    rho = spectra.srgb_reflectance(srgb)
    assert rho.min() >= 0 and rho.max() <= 1
    back = colour.cctf_encoding(np.clip(spectra.reflectance_rgb(rho), 0, 1))
    # exact on the full basis; the model's 400-700 nm range costs little
    de = colour.delta_E(srgb_to_lab(back), srgb_to_lab(srgb), method="CIE 2000")
    assert de.max() < 1, de.max()


def test_the_colour_matrix_keeps_white_white_and_fits_its_training_set():
    m = spectra.colour_matrix(NIKON)
    assert m.sum(axis=1) == pytest.approx(np.ones(3), abs=1e-9)
    # the checker is not in the training set: under D65 the fixed processor
    # still gets it to a few ΔE00, as a camera maker's matrix does
    names = [f"ColorChecker N Ohta/{n}" for n in colour.SDS_COLOURCHECKERS["ColorChecker N Ohta"]]
    rho = np.array([spectra.reflectance(n) for n in names])
    out = spectra.developed(rho, "D65", NIKON)
    truth = np.clip(spectra.reflectance_rgb(rho), 0, 1)
    lab = [srgb_to_lab(colour.cctf_encoding(x)) for x in (out, truth)]
    de = colour.delta_E(*lab, method="CIE 2000")
    assert 0.3 < de.mean() < 5, de.mean()


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: spectra.illuminant("FL99"), "unknown illuminant 'FL99'"),
        (lambda: spectra.illuminant("blackbody:hot"), "expected blackbody:<kelvin>"),
        (lambda: spectra.illuminant("daylight:2000"), "temperature must be in 4000-25000 K"),
        (lambda: spectra.reflectance("TCS/TCS99"), "unknown reflectance 'TCS/TCS99'"),
        (lambda: spectra.camera_sensitivities("Canon"), "unknown camera 'Canon'"),
    ],
)
def test_bad_spectrum_names_are_one_line_errors(call, message):
    with pytest.raises(TexrelError, match=message.replace("(", r"\(")):
        call()


def test_a_csv_spectrum_must_cover_the_range(tmp_path):
    short = tmp_path / "short.csv"
    short.write_text("wavelength_nm,reflectance\n450,0.5\n650,0.5\n")
    with pytest.raises(TexrelError, match="must cover 400-700 nm"):
        spectra.reflectance(str(short))
    bad = tmp_path / "bad.csv"
    bad.write_text("400,0.5\n500,x\n700,0.5\n")
    with pytest.raises(TexrelError, match="every row must hold 2 numbers"):
        spectra.reflectance(str(bad))


def test_calibration_leaves_a_measured_residual_on_held_out_samples(cell):
    one_head = dataclasses.replace(cell, heads=cell.heads[1:2])
    results = measure(one_head, ["standard"])
    result = results["presets"]["standard"]
    held = {m: result[m]["held_out"]["mean"] for m in result}
    for method in ("paper", "linear"):
        assert 0.5 < held[method] < held["none"], held
    # the mean is over the head's three cameras, each reported
    assert np.mean(result["linear"]["held_out"]["by_camera"]) == pytest.approx(held["linear"])
    assert results["cameras"] == ["kinect2", "stereo2_left", "stereo2_right"]
    rows = [r for r in report(results).splitlines() if r.startswith("| standard | linear |")]
    assert f" | {held['linear']:.2f} ± " in rows[0]  # checker, then held-out columns
    by_camera = result["linear"]["held_out"]["by_camera"]
    assert rows[1] == "| standard | linear | " + " | ".join(f"{e:.2f}" for e in by_camera) + " |"

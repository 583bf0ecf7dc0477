"""The Mitsuba backend renders colour as the raycast backend does, in both colour models.

Small views (160 × 120, a camera 1 m above the table looking straight down)
and few samples keep the file fast; the setups keep interreflection small
(horizontal surfaces lit from above), as the raycast backend has none.
"""

import dataclasses

import colour
import numpy as np
import pytest
from scipy import ndimage

import sim.render.mitsuba as mitsuba
from sim.cell_spec import LightSpec
from sim.objects import build_mesh
from sim.render import RenderScene, SceneObject
from sim.render.raycast import RaycastRenderer
from sim.spectra import (
    camera_raw,
    colour_matrix,
    reflectance,
    spectrum_rgb,
    srgb_reflectance,
    white_balance,
)
from sim.textures import hex_to_rgb
from texrel.camera import Camera
from texrel.colour import srgb_to_linear
from texrel.errors import TexrelError

FOCAL, WIDTH, HEIGHT = 400.0, 160, 120
CAMERA = "kinect1"  # a camera of the cell, so its sensitivities are the cell's


def down_camera(x, y):
    """A camera 1 m above (x, y) on the table, looking straight down."""
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = [x, y, 1.0]
    K = np.array([[FOCAL, 0.0, (WIDTH - 1) / 2], [0.0, FOCAL, (HEIGHT - 1) / 2], [0.0, 0.0, 1.0]])
    return Camera(CAMERA, K, WIDTH, HEIGHT, T)


def lighting(cell, spectrum, lights=(), ambient=0.05):
    """The standard preset with only ``lights`` and an ambient of ``spectrum``."""
    return dataclasses.replace(
        cell.lighting["standard"],
        lights=tuple(lights),
        ambient_intensity=ambient,
        ambient_spectrum=spectrum,
    )


def to_lab(signal, cell, light: str, white: float) -> np.ndarray:
    """CIE Lab of what a camera recorded (..., 3), developed as its processor
    does in the spectral model (white balance for ``light``, colour matrix)
    and exposed so that a signal of ``white`` has luminance 0.9."""
    rgb = np.asarray(signal, np.float64)
    if cell.colour.model == "spectral":
        model = cell.camera_model(CAMERA)
        rgb = rgb * white_balance(model, light) @ colour_matrix(model).T
    space = colour.RGB_COLOURSPACES["sRGB"]
    return colour.XYZ_to_Lab(colour.RGB_to_XYZ(rgb * 0.9 / white, space, apply_cctf_decoding=False))


@pytest.mark.parametrize("model", ["spectral", "rgb"])
def test_a_table_under_ambient_light_records_its_reflectance(cell, model):
    # a plane under a uniform surround of radiance L sends back ρ·L at any
    # path depth, so the signal follows from the spectra alone; a dark light
    # of another spectrum changes the preset's mean light, not the signal
    cell = dataclasses.replace(cell.with_colour(model=model), checker=None, fixtures=())
    dark = LightSpec("point", (0.0, 0.0, 1.5), 0.0, "A", 0.0)
    scene = RenderScene(cell, lighting(cell, "FL11", [dark], ambient=0.5))
    out = mitsuba.MitsubaRenderer(spp=16).render(scene, down_camera(0.0, 0.0))
    srgb = hex_to_rgb(cell.table_colour)
    if model == "spectral":
        rho = reflectance(cell.table_spectrum) if cell.table_spectrum else srgb_reflectance(srgb)
        expected = 0.5 * camera_raw(rho, "FL11", cell.camera_model(CAMERA))
    else:
        expected = 0.5 * srgb_to_linear(srgb) * spectrum_rgb("FL11")
    assert np.allclose(out.rgb.reshape(-1, 3).mean(axis=0), expected, rtol=0.01)


@pytest.mark.parametrize(
    "model, kind, spectrum",
    [("spectral", "point", "D65"), ("spectral", "area", "FL11"), ("rgb", "area", "FL11")],
)
def test_checker_patches_match_the_raycast_colours(cell, model, kind, spectrum):
    cell = cell.with_colour(model=model)
    geom = cell.checker.geometry()
    x, y, _ = geom.centres.mean(axis=0)
    power = 1.5 if kind == "point" else 12.0
    light = LightSpec(kind, (x + 0.3, y, 1.5), power, spectrum, 0.3)
    scene = RenderScene(cell, lighting(cell, spectrum, [light]))
    cam = down_camera(x, y)
    ref = RaycastRenderer(soft_shadows=8).render(scene, cam).rgb  # the area light's extent
    out = mitsuba.MitsubaRenderer(spp=16).render(scene, cam).rgb
    uv, _ = cam.project(geom.centres)
    r = int(geom.patch_size * FOCAL / 2) - 2  # inside each patch

    def patches(img):
        return np.array(
            [
                img[v - r : v + r + 1, u - r : u + r + 1].reshape(-1, 3).mean(axis=0)
                for u, v in np.rint(uv).astype(int)
            ]
        )

    a, b = patches(ref), patches(out)
    white = a[18, 1]  # the white patch's green: one exposure for both
    lab_a, lab_b = to_lab(a, cell, spectrum, white), to_lab(b, cell, spectrum, white)
    de = colour.delta_E(lab_a, lab_b, method="CIE 2000")
    assert de.max() <= 2.0, np.round(de, 2)


@pytest.fixture(scope="module")
def objects_scene(cell, objects):
    """A plain red block (1), a striped can lying on its side (52) and a dark
    green ball (14) on the bare table, one point light up to the right, and
    both backends' renders in the spectral model."""
    cell = dataclasses.replace(cell, checker=None, fixtures=())

    def placed(obj_id, x, R=None):
        spec = objects.get(obj_id)
        R = np.eye(3) if R is None else R
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = [x, 0.0, -(build_mesh(spec).vertices @ R.T)[:, 2].min() * 1e-3]
        return SceneObject(spec, T)

    on_side = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    light = LightSpec("point", (0.4, 0.2, 1.2), 1.5, "D65", 0.0)
    placed_objects = (placed(1, -0.12), placed(52, 0.05, on_side), placed(14, 0.15))
    scene = RenderScene(cell, lighting(cell, "D65", [light]), placed_objects)
    cam = down_camera(0.0, 0.0)
    ref = RaycastRenderer().render(scene, cam)
    return scene, cam, ref, mitsuba.MitsubaRenderer(spp=16).render(scene, cam)


def inside(ref, out, k):
    """Pixels well inside instance ``k`` in both renders."""
    return ndimage.binary_erosion((ref.instances == k) & (out.instances == k), iterations=2)


def test_a_printed_pattern_shows_where_the_raycast_draws_it(objects_scene):
    _, _, ref, out = objects_scene
    can, block = inside(ref, out, 2), inside(ref, out, 1)
    assert can.sum() > 500 and block.sum() > 300

    def spread(mask):  # of the chromaticity, which shading leaves alone
        rgb = out.rgb[mask]
        return (rgb[:, 0] / rgb.sum(axis=1)).std()

    assert spread(can) > 2 * spread(block)  # the stripes, against noise and highlights
    assert np.corrcoef(ref.rgb[can].sum(axis=1), out.rgb[can].sum(axis=1))[0, 1] > 0.7


def highlight(centre, radius, light, eye) -> np.ndarray:
    """(3,) the point of a sphere whose normal lies closest to the half vector."""
    n = np.random.default_rng(0).normal(size=(200_000, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    p = centre + radius * n
    h = (light - p) / np.linalg.norm(light - p, axis=1, keepdims=True)
    h += (eye - p) / np.linalg.norm(eye - p, axis=1, keepdims=True)
    return p[np.argmax(np.einsum("ij,ij->i", n, h))]


def test_a_specular_highlight_lies_where_the_raycast_puts_it(objects_scene):
    scene, cam, ref, out = objects_scene
    ball = scene.objects[2]
    radius = build_mesh(ball.spec).extents[0] / 2e3
    light = np.array(scene.lighting.lights[0].position)
    spot = highlight(ball.world_from_object[:3, 3], radius, light, cam.centre)
    expected = cam.project(spot[None])[0][0]
    peaks = []
    for img in (ref, out):
        on_ball = img.instances == 3
        red = np.where(on_ball, img.rgb[..., 0], 0.0)  # the ball's own red is faint
        assert red.max() > 3 * np.median(red[on_ball])
        v, u = np.unravel_index(np.argmax(red), red.shape)
        peaks.append(np.array([u, v]))
    assert np.hypot(*(peaks[0] - expected)) <= 2.0
    assert np.hypot(*(peaks[1] - peaks[0])) <= 2.0


def test_the_variant_follows_the_colour_model(cell):
    bare = dataclasses.replace(cell, checker=None, fixtures=())
    scenes = {
        m: RenderScene(bare.with_colour(model=m), lighting(bare, "D65", ambient=0.5))
        for m in ("rgb", "spectral")
    }
    cam = down_camera(0.0, 0.0)
    renderer = mitsuba.MitsubaRenderer(spp=1)
    first = renderer.render(scenes["rgb"], cam).rgb
    renderer.render(scenes["spectral"], cam)
    assert mitsuba.mi.variant().endswith("_spectral")
    again = renderer.render(scenes["rgb"], cam).rgb  # rebuilt in the rgb variant
    assert mitsuba.mi.variant().endswith("_rgb")
    assert np.allclose(first, again)
    with pytest.raises(TexrelError, match="cannot render the 'spectral' colour model"):
        mitsuba.MitsubaRenderer(spp=1, variant="scalar_rgb").render(scenes["spectral"], cam)
    with pytest.raises(TexrelError, match="neither rgb nor spectral"):
        mitsuba.MitsubaRenderer(spp=1, variant="scalar_spectral_polarized")

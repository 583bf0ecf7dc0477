"""The table's finish: its pattern and wear, and how the backends shade it.

Renders are small (160 × 120 from 1 m straight down, as in test_mitsuba.py).
"""

import dataclasses
import math

import numpy as np
import pytest

from sim.cell_spec import LightSpec
from sim.objects import load_objects
from sim.render import RenderScene, SceneObject
from sim.render.raycast import RaycastRenderer
from sim.textures import (
    Finish,
    TableTexture,
    Wear,
    _grid,
    _grid_octaves,
    _octaves,
    _pattern_params,
    _value_noise,
    finish_factor,
)
from texrel.camera import Camera

FOCAL, WIDTH, HEIGHT = 400.0, 160, 120
BOLD = Finish(TableTexture("wood", 20.0, 0.4, 3), Wear(0.2, -0.3, 80.0, 1))  # easy to see


def down_camera(x=0.05, y=-0.02) -> Camera:
    """A camera 1 m above (x, y) on the table looking straight down (a cell camera's name)."""
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = [x, y, 1.0]
    K = np.array([[FOCAL, 0.0, (WIDTH - 1) / 2], [0.0, FOCAL, (HEIGHT - 1) / 2], [0.0, 0.0, 1.0]])
    return Camera("kinect1", K, WIDTH, HEIGHT, T)


def grid(half_mm=400.0, step=0.5) -> np.ndarray:
    g = np.arange(-half_mm, half_mm, step)
    return np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)


def test_value_noise_is_the_numpy_formula_to_the_bit():
    lattice = _pattern_params(5)[2]
    uv = np.random.default_rng(0).uniform(-700, 700, (5000, 2))
    i = np.floor(uv).astype(np.int64)
    f = uv - i
    f = f * f * (3 - 2 * f)
    i0, i1 = i % 256, (i + 1) % 256
    a, b = lattice[i0[:, 0], i0[:, 1]], lattice[i1[:, 0], i0[:, 1]]
    c, d = lattice[i0[:, 0], i1[:, 1]], lattice[i1[:, 0], i1[:, 1]]
    ref = (a * (1 - f[:, 0]) + b * f[:, 0]) * (1 - f[:, 1]) + (c * (1 - f[:, 0]) + d * f[:, 0]) * f[
        :, 1
    ]
    assert np.array_equal(_value_noise(uv, lattice), ref)
    # at the lattice's integer points the noise is the lattice itself
    pts = np.array([[3.0, 7.0], [-1.0, 300.0]])
    assert np.array_equal(_value_noise(pts, lattice), lattice[[3, 255], [7, 44]])


@pytest.mark.parametrize(
    ("seed", "scale", "stretch", "shift"), [(1, 3.0, 1.0, 0), (2, 15.0, 4.0, 7)]
)
def test_fused_grid_octaves_are_the_numpy_composition_to_the_bit(seed, scale, stretch, shift):
    xy = np.random.default_rng(seed).uniform(-900, 900, (5000, 2))
    ref = _octaves(_grid(xy, seed, scale, stretch, shift), _pattern_params(seed)[2])
    assert np.array_equal(_grid_octaves(xy, seed, scale, stretch, shift), ref)


@pytest.mark.parametrize("pattern", ["speckle", "wood", "brushed"])
def test_a_pattern_scales_by_one_plus_contrast_times_a_pattern(pattern):
    xy = grid(200.0)
    one = finish_factor(Finish(TableTexture(pattern, 4.0, 0.1, 2)), xy)
    two = finish_factor(Finish(TableTexture(pattern, 4.0, 0.2, 2)), xy)
    # the same pattern p in [-1, 1] at twice the contrast: (two - 1) = 2 (one - 1)
    assert np.allclose(two - 1, 2 * (one - 1), atol=1e-12)
    assert np.abs(one - 1).max() <= 0.1 + 1e-12 and np.std(one) > 0.02
    assert np.array_equal(
        finish_factor(Finish(TableTexture(pattern, 4.0, 0.0, 2)), xy), np.ones(len(xy))
    )
    other = finish_factor(Finish(TableTexture(pattern, 4.0, 0.1, 3)), xy)
    assert abs(np.corrcoef(one, other)[0, 1]) < 0.3  # another seed, another table


@pytest.mark.parametrize("pattern, scale", [("wood", 8.0), ("brushed", 2.0)])
def test_wood_and_brushed_metal_run_along_one_direction(pattern, scale):
    """Along the grain (or the brushing) the pattern stays alike for far
    longer than across it: the direction is the seed's angle."""
    finish = Finish(TableTexture(pattern, scale, 0.2, 4))
    angle = _pattern_params(4)[0]
    along = np.array([math.cos(angle), math.sin(angle)])
    across = np.array([-along[1], along[0]])
    base = np.random.default_rng(1).uniform(-300, 300, (4000, 2))
    p0 = finish_factor(finish, base)
    corr = {  # a feature's size along, half of it across
        name: np.corrcoef(p0, finish_factor(finish, base + step * d))[0, 1]
        for name, d, step in (("along", along, scale), ("across", across, scale / 2))
    }
    assert corr["along"] > 0.8 > 0.3 > corr["across"], corr


@pytest.mark.parametrize("amount", [0.05, 0.2])
def test_wear_scuffs_about_its_share_of_the_top_by_its_contrast(amount):
    f = finish_factor(Finish(None, Wear(amount, -0.1, 60.0, 3)), grid(600.0, 1.0))
    assert f.max() == 1.0 and f.min() == pytest.approx(0.9)  # darker by the contrast
    assert abs(np.mean(f < 0.95) - amount) < 0.3 * amount + 0.01
    lighter = finish_factor(Finish(None, Wear(amount, 0.1, 60.0, 3)), grid(600.0, 1.0))
    assert np.allclose(lighter - 1, -(f - 1))  # the same scuffs, lighter


def _scenes(cell, model, finish):
    """The bare table (no checker, fixtures) with one block on it, lit by a
    point light and the ambient, plain and with ``finish``."""
    block = load_objects(cell.file.replace("workcell.toml", "objects100.toml")).get(1)
    pose = np.eye(4)
    pose[:3, 3] = [0.05, -0.02, 0.02]  # the 80 x 60 x 40 mm block on the table
    light = LightSpec("point", (0.3, 0.2, 1.4), 1.5, "FL11", 0.0)
    out = []
    for f in (None, finish):
        c = dataclasses.replace(
            cell.with_colour(model=model), checker=None, fixtures=(), table_finish=f
        )
        lighting = dataclasses.replace(
            c.lighting["standard"], lights=(light,), ambient_intensity=0.2
        )
        out.append(RenderScene(c, lighting, (SceneObject(block, pose),)))
    return out


@pytest.mark.parametrize("model", ["spectral", "rgb"])
def test_raycast_shades_the_finish_where_the_rays_hit(cell, model):
    plain, finished = _scenes(cell, model, BOLD)
    cam = down_camera()
    a = RaycastRenderer().render(plain, cam)
    b = RaycastRenderer().render(finished, cam)
    table = a.instances == 0
    assert table.sum() > 0.5 * table.size and (~table).sum() > 500
    # the block, its shadow and everything but the table top are unchanged, bit for bit
    assert np.array_equal(a.rgb[~table], b.rgb[~table]) and np.array_equal(a.depth, b.depth)
    # a plain table is one material: one near-infrared reflectance, the cell's
    assert np.unique(a.ir[table]).tolist() == [np.float32(cell.table_ir)]
    # the finish scales the table's signal by its factor at the hit points (lights,
    # shadows and the ambient alike; the table has no specular term)
    hits = cam.centre + cam.rays() * a.depth[..., None]
    f = finish_factor(BOLD, hits[table][:, :2] * 1000.0)
    lit = a.rgb[table] > 1e-4
    ratio = b.rgb[table] / np.where(lit, a.rgb[table], 1.0)
    assert np.allclose(ratio[lit], np.repeat(f[:, None], 3, axis=1)[lit], rtol=1e-4)
    # the finish is a visible pattern: the Kinect's IR return does not see it
    assert np.array_equal(b.ir, a.ir)
    assert np.std(f) > 0.05  # the pattern shows


@pytest.mark.parametrize("model", ["spectral", "rgb"])
def test_mitsuba_renders_the_same_finish(cell, model):
    import sim.render.mitsuba as mitsuba

    dark = LightSpec("point", (0.0, 0.0, 1.5), 0.0, "A", 0.0)
    cam = down_camera()
    ratio = []
    for f in (None, BOLD):
        c = dataclasses.replace(
            cell.with_colour(model=model), checker=None, fixtures=(), table_finish=f
        )
        lighting = dataclasses.replace(
            c.lighting["standard"], lights=(dark,), ambient_intensity=0.5, ambient_spectrum="FL11"
        )
        # under a uniform surround a plane sends back its reflectance times it at any
        # path depth, so the finished table over the plain one is the factor itself
        ratio.append(mitsuba.MitsubaRenderer(spp=16).render(RenderScene(c, lighting), cam).rgb)
    measured = ratio[1][..., 1] / ratio[0][..., 1]
    plain = RaycastRenderer().render(RenderScene(c, lighting), cam)
    hits = cam.centre + cam.rays() * plain.depth[..., None]
    f = finish_factor(BOLD, hits[..., :2].reshape(-1, 2) * 1000.0)
    assert np.corrcoef(measured.ravel(), f)[0, 1] > 0.99
    assert np.abs(measured.ravel() - f).mean() < 0.02

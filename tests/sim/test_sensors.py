import dataclasses
from pathlib import Path

import numpy as np
import pytest

from sim.cell import sense, workspace
from sim.config import load_cell
from sim.defaults import DISPARITY_STEP, VIBRATION_RESIDUAL
from sim.objects import ObjectSpec, load_objects
from sim.placement import Placer, place_table
from sim.render import RenderScene, SceneObject, create_renderer
from sim.sensors.kinect import axial_sigma, kinect_depth, projector_centre, projector_reach
from sim.sensors.response import LUMA, camera_response, expose
from texrel.camera import Camera, transform_points
from texrel.colour import srgb_to_linear
from texrel.stereo import sgbm_depth

ROOT = Path(__file__).parents[2]


@pytest.fixture(scope="module")
def cell():
    return load_cell(ROOT / "scenes" / "workcell.toml")


@pytest.fixture(scope="module")
def objects():
    return load_objects(ROOT / "scenes" / "objects100.toml")


def place(cell, specs, seed):
    with Placer() as placer:
        poses, _ = place_table(placer, specs, workspace(cell), np.random.default_rng(seed))
    return tuple(SceneObject(s, p) for s, p in zip(specs, poses, strict=True))


def plane_view(cell, z):
    kin = cell.heads[0].kinect
    cam = Camera("k", kin.intrinsics.K, 640, 480, np.eye(4))
    depth = np.full((480, 640), z, np.float32)
    normals = np.zeros((480, 640, 3), np.float32)
    normals[..., 2] = -1.0
    return cam, kin, depth, normals


@pytest.mark.parametrize("z", [0.8, 1.2, 1.6, 2.0])
def test_axial_noise_follows_nguyen_and_the_disparity_lattice(cell, z):
    cam, kin, depth, normals = plane_view(cell, z)
    ones, zeros = np.ones(depth.shape, bool), np.zeros(depth.shape, int)
    out = kinect_depth(
        depth, normals, cam, kin, cell.sensors, ones, zeros, np.random.default_rng(int(z * 10))
    )
    centre = out[140:340, 220:420]  # surface angle below 12 degrees
    assert np.isfinite(centre).all()
    sigma = np.std(centre - z)
    assert sigma == pytest.approx(axial_sigma(z, np.radians(6.0)), rel=0.25)
    fb = cam.K[0, 0] * kin.projector_baseline
    steps = fb / out[np.isfinite(out)].astype(np.float64) / DISPARITY_STEP
    assert np.abs(steps - np.rint(steps)).max() < 2e-3  # on the 1/8 px lattice
    assert np.abs(np.median(centre) - z) < sigma


def test_depth_range_and_grazing_surfaces_drop_out(cell):
    cam, kin, depth, normals = plane_view(cell, 4.5)
    ones, zeros = np.ones(depth.shape, bool), np.zeros(depth.shape, int)
    rng = np.random.default_rng(0)
    assert np.isnan(kinect_depth(depth, normals, cam, kin, cell.sensors, ones, zeros, rng)).all()
    cam, kin, depth, normals = plane_view(cell, 1.0)
    normals[:] = [0.0, -np.sin(np.radians(80)), -np.cos(np.radians(80))]  # 80 deg off the ray
    grazing = kinect_depth(depth, normals, cam, kin, cell.sensors, ones, zeros, rng)
    assert np.isnan(grazing[200:280, 280:360]).all()


def test_projector_shadows_lie_away_from_the_projector(cell):
    box = ObjectSpec(1, "box", "box", (("x", 80.0), ("y", 80.0), ("z", 120.0)))
    pose = np.eye(4)
    pose[:3, 3] = [0.0, 0.0, 0.06]
    bare = dataclasses.replace(cell, checker=None)
    scene = RenderScene(bare, cell.lighting["standard"], (SceneObject(box, pose),))
    renderer = create_renderer("raycast")
    head = bare.heads[0]
    cam = head.cameras()[0]
    out = renderer.render(scene, cam)
    proj_pos = projector_centre(cam, head.kinect.projector_baseline)
    proj = Camera(
        "p",
        cam.K,
        640,
        480,
        np.vstack([np.column_stack([cam.world_from_camera[:3, :3], proj_pos]), [0, 0, 0, 1]]),
    )
    (lit,) = projector_reach(cam, out.depth, out.normals, [proj], renderer.visible_from)
    # geometric prediction: table points (inside the projector's field of view)
    # whose segment to the projector crosses the box, by the slab method
    table = (out.instances == 0) & np.isfinite(out.depth)
    pts = cam.lift(cam.pixel_grid()[table], out.depth[table])
    uv, _ = proj.project(pts)
    table[table] = proj.in_image(uv)
    pts = pts[proj.in_image(uv)]
    d = proj_pos - pts
    with np.errstate(divide="ignore", invalid="ignore"):
        lo = (np.array([-0.04, -0.04, 0.0]) - pts) / d
        hi = (np.array([0.04, 0.04, 0.12]) - pts) / d
    enter = np.nanmax(np.minimum(lo, hi), axis=1)
    leave = np.nanmin(np.maximum(lo, hi), axis=1)
    predicted = np.zeros(table.shape, bool)
    predicted[table] = (enter <= leave) & (leave > 1e-6) & (enter < 1.0)
    shadow = table & ~lit
    rows = np.flatnonzero(predicted.any(axis=1))
    assert len(rows) > 10
    for v in rows:
        assert abs(int(shadow[v].sum()) - int(predicted[v].sum())) <= 2
    # the band lies on the box's side away from the projector (image -x)
    box_u = np.nonzero(out.instances == 1)[1].mean()
    assert np.nonzero(shadow)[1].mean() < box_u
    noisy = kinect_depth(
        out.depth,
        out.normals,
        cam,
        head.kinect,
        cell.sensors,
        lit,
        np.zeros(lit.shape, int),
        np.random.default_rng(0),
    )
    # lateral noise lets edge pixels of the band read a lit neighbour now and then
    assert np.isnan(noisy[predicted]).mean() > 0.8


@pytest.fixture(scope="module")
def cluttered(cell, objects):
    specs = [objects.get(i) for i in (1, 4, 13, 36, 45, 52)]
    scene = RenderScene(cell, cell.lighting["standard"], place(cell, specs, 11))
    renderer = create_renderer("raycast")
    renders = {c.name: renderer.render(scene, c) for c in cell.cameras()}
    return scene, renderer, renders


def interference_run(cell, cluttered, sensors, kinect, n_active):
    _, renderer, renders = cluttered
    head = cell.heads[0]
    cam = head.cameras()[0]
    out = renders[cam.name]
    projectors = []
    for h in cell.heads[:n_active]:
        c = h.cameras()[0]
        T = c.world_from_camera.copy()
        T[:3, 3] = projector_centre(c, h.kinect.projector_baseline)
        projectors.append(Camera(f"{c.name}_p", c.K, c.width, c.height, T))
    reach = projector_reach(cam, out.depth, out.normals, projectors, renderer.visible_from)
    others = reach[1:].sum(axis=0)
    depth = kinect_depth(
        out.depth, out.normals, cam, kinect, sensors, reach[0], others, np.random.default_rng(5)
    )
    return depth, others, out.instances


def test_interference_loses_the_configured_fraction(cell, cluttered):
    still = dataclasses.replace(cell.heads[0].kinect, vibration=False)
    quiet = dataclasses.replace(cell.sensors, interference_loss=0.0, interference_corrupt=0.0)
    base, others, inst = interference_run(cell, cluttered, quiet, still, 3)
    hit, _, _ = interference_run(cell, cluttered, cell.sensors, still, 3)
    region = (inst > 0) & (others > 0) & np.isfinite(base)
    assert region.sum() > 2000
    lost = np.isnan(hit[region]).mean()
    assert lost == pytest.approx(cell.sensors.interference_loss, rel=0.2)
    shaken = dataclasses.replace(still, vibration=True)
    calm, _, _ = interference_run(cell, cluttered, cell.sensors, shaken, 3)
    assert np.isnan(calm[region]).mean() <= 0.2 * lost
    assert VIBRATION_RESIDUAL < 0.1
    alone, others1, _ = interference_run(cell, cluttered, cell.sensors, still, 1)
    assert others1.max() == 0
    assert np.array_equal(np.isnan(alone), np.isnan(base))


def test_stereo_sgbm_succeeds_on_texture_and_fails_on_plain(cell, objects):
    # printed (noise, dots) and plain objects, two tables
    # (periodic stripes and checkers are ambiguous for any matcher and left out)
    tables = [(60, 1, 53, 70, 75), (57, 4, 63, 13, 55)]
    counts = {"textured": [0, 0], "plain": [0, 0]}
    renderer = create_renderer("raycast")
    for seed, ids in enumerate(tables):
        specs = [objects.get(i) for i in ids]
        scene = RenderScene(cell, cell.lighting["standard"], place(cell, specs, seed))
        renders = {c.name: renderer.render(scene, c) for c in cell.cameras()}
        capture, _ = sense(scene, renders, renderer, seed)
        for left, right in capture.stereo_pairs().values():
            depth = sgbm_depth(left, right)
            truth = renders[left.name]
            good = np.abs(depth - truth.depth) < 0.005
            for k, obj in enumerate(scene.objects, start=1):
                mask = truth.instances == k
                acc = counts["textured" if obj.spec.texture else "plain"]
                acc[0] += int(good[mask].sum())
                acc[1] += int(mask.sum())
    textured = counts["textured"][0] / counts["textured"][1]
    plain = counts["plain"][0] / counts["plain"][1]
    assert textured >= 0.70 and plain <= 0.40, (textured, plain)


def patch(cell, img, cam, index):
    uv, _ = cam.project(cell.checker.geometry().centres[index : index + 1])
    u, v = np.rint(uv[0]).astype(int)
    return srgb_to_linear(img[v - 2 : v + 3, u - 2 : u + 3].reshape(-1, 3) / 255.0).mean(axis=0)


def test_two_cameras_record_the_same_grey_differently(cell):
    a, b = (camera_response(n, cell.sensors) for n in ("kinect1", "kinect2"))
    grey = np.full((1, 1, 3), 0.2)
    assert not np.allclose(grey @ a.mixing.T * a.gains, grey @ b.mixing.T * b.gains, rtol=0.01)
    assert np.allclose(a.mixing.sum(axis=1), 1.0)
    renderer = create_renderer("raycast")
    cam = cell.rgbd_cameras()[0]
    out = renderer.render(RenderScene(cell, cell.lighting["standard"]), cam)
    rng = np.random.default_rng(0)
    ra, _ = expose(out.rgb, a, cell.sensors, rng)
    rb, _ = expose(out.rgb, b, cell.sensors, rng)
    pa, pb = patch(cell, ra, cam, 21), patch(cell, rb, cam, 21)
    assert np.abs(pa / pa.sum() - pb / pb.sum()).max() > 0.01


def test_auto_exposure_holds_luma_while_chroma_shifts(cell):
    renderer = create_renderer("raycast")
    for cam in cell.rgbd_cameras():
        response = camera_response(cam.name, cell.sensors)
        luma, chroma = [], []
        for preset in cell.lighting.values():
            out = renderer.render(RenderScene(cell, preset), cam)
            img, _ = expose(out.rgb, response, cell.sensors, np.random.default_rng(1))
            p = patch(cell, img, cam, 21)  # neutral 5
            luma.append(p @ LUMA)
            chroma.append(p / p.sum())
        assert max(luma) / min(luma) <= 1.10, (cam.name, luma)
        assert np.ptp(np.array(chroma), axis=0).max() > 0.05


def test_vibration_blurs_the_colour_image(cell):
    renderer = create_renderer("raycast")
    cam = cell.rgbd_cameras()[0]
    out = renderer.render(RenderScene(cell, cell.lighting["standard"]), cam)
    response = camera_response(cam.name, cell.sensors)
    quiet = dataclasses.replace(cell.sensors, read_noise=0.0, full_well=1e9, optical_blur=0.0)
    sharp, _ = expose(out.rgb, response, quiet, np.random.default_rng(2))
    blurred, _ = expose(out.rgb, response, quiet, np.random.default_rng(2), blur=1.5)

    def sharpness(img):
        g = img.astype(float).mean(axis=2)
        return np.abs(np.diff(g, axis=1)).mean() + np.abs(np.diff(g, axis=0)).mean()

    assert sharpness(blurred) < 0.97 * sharpness(sharp)


def test_sense_is_deterministic_and_complete(cell, cluttered):
    scene, renderer, renders = cluttered
    a, truth = sense(scene, renders, renderer, 3)
    b, _ = sense(scene, renders, renderer, 3)
    c, _ = sense(scene, renders, renderer, 4)
    assert [v.name for v in a.views] == [cam.name for cam in cell.cameras()]
    assert len(a.rgbd_views) == 3 and len(a.stereo_pairs()) == 3
    for va, vb, vc in zip(a.views, b.views, c.views, strict=True):
        assert np.array_equal(va.rgb, vb.rgb) and not np.array_equal(va.rgb, vc.rgb)
        if va.depth is not None:
            assert np.array_equal(va.depth, vb.depth, equal_nan=True)
    assert a.checker is not None and a.lighting == "standard"
    assert [o.obj_id for o in truth.objects] == [o.spec.id for o in scene.objects]
    for obj, pose in zip(scene.objects, truth.objects, strict=True):
        assert np.allclose(
            transform_points(pose.world_from_object, [[0, 0, 0]]), obj.world_from_object[:3, 3]
        )

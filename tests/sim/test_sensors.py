import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest

from sim.calibration import DepthDistortion, depth_distortion, units
from sim.cell import photograph, sense, workspace
from sim.config import load_cell
from sim.defaults import CORRELATION_WINDOW, DISPARITY_STEP, IR_DETECTION, IR_FOCAL
from sim.objects import ObjectSpec
from sim.placement.layouts import place_table
from sim.placement.physics import Placer
from sim.render import RenderScene, SceneObject, create_renderer
from sim.sensors.kinect import (
    axial_sigma,
    kinect_depth,
    pattern_ratio,
    projector_centre,
    projector_reach,
)
from sim.sensors.lens import distort, lens_maps, vignetting
from sim.sensors.response import LUMA, camera_response, expose, grey_world
from texrel.camera import Camera, transform_points, undistort
from texrel.colour import srgb_to_linear
from texrel.stereo import sgbm_depth

ROOT = Path(__file__).parents[2]
CPUS = len(os.sched_getaffinity(0))


def place(cell, specs, seed):
    with Placer() as placer:
        poses, _ = place_table(placer, specs, workspace(cell), np.random.default_rng(seed))
    return tuple(SceneObject(s, p) for s, p in zip(specs, poses, strict=True))


NO_DISTORTION = DepthDistortion(0.0, 0.0, np.zeros((480, 640), np.float32))


def plane_view(cell, z, step=None):
    """A fronto-parallel plane at ``z`` before the default Kinect; with
    ``step`` (m), the right half of the image is that much nearer."""
    kin = cell.heads[0].kinect
    cam = Camera("k", kin.intrinsics.K, 640, 480, np.eye(4))
    depth = np.full((480, 640), z, np.float32)
    if step is not None:
        depth[:, 320:] -= step
    normals = np.zeros((480, 640, 3), np.float32)
    normals[..., 2] = -1.0
    return cam, kin, depth, normals


def plane_depth(
    cell, z, seed, effects=None, albedo=0.8, step=None, normals=None, specular=0.0, depth=None
):
    """The default Kinect's depth of :func:`plane_view`'s plane (or of ``depth``)."""
    cam, kin, plane, flat = plane_view(cell, z, step)
    depth = plane if depth is None else depth
    n = flat if normals is None else normals
    return kinect_depth(
        depth,
        n,
        np.full(depth.shape, albedo, np.float32),
        np.full(depth.shape, specular, np.float32),
        cam,
        kin,
        cell.sensors,
        effects or cell.effects,
        np.ones(depth.shape, bool),
        np.zeros(depth.shape, np.float32),
        NO_DISTORTION,
        np.random.default_rng(seed),
    )


def test_pattern_ratio_of_a_plane_is_the_closed_form_cos_over_r_squared(cell):
    # a fronto-parallel plane at 1 m, the own projector at the camera centre,
    # two others beside it; a point source lights p with n · (c - p) / |c - p|^3
    cam, _, depth, normals = plane_view(cell, 1.0)
    centres = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, -0.3, 0.2]])
    reach = np.ones((3, 480, 640), bool)
    reach[1, :, :320] = False  # the first other one lights the right half only
    reach[0, :100] = False  # the own one misses the top rows
    ratio = pattern_ratio(cam, depth, normals, reach, centres, 0)
    v, u = np.mgrid[0:480, 0:640]
    K = cam.K
    p = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones(u.shape)], -1)
    to = centres[:, None, None, :] - p[None]
    bright = (1.0 - centres[:, 2, None, None]) / np.linalg.norm(to, axis=-1) ** 3 * reach
    expected = (bright[1] + bright[2]) / np.where(reach[0], bright[0], np.inf)
    np.testing.assert_allclose(ratio, expected, rtol=1e-5)
    assert (ratio[:100] == 0).all()
    assert (pattern_ratio(cam, depth, normals, reach, centres, None) == 0).all()


@pytest.mark.parametrize("z", [0.8, 1.2, 1.6, 2.0])
def test_axial_noise_is_a_constant_disparity_error_with_the_correlation_window(cell, z):
    # sigma_z = a z^2 (a measured on the Object Segmentation Database's Kinect
    # captures, sim.defaults.AXIAL_NOISE), quantisation included
    out = plane_depth(cell, z, int(z * 10))
    centre = out[140:340, 220:420]  # surface angle below 12 degrees
    assert np.isfinite(centre).mean() > 0.99
    sigma = np.nanstd(centre - z)
    assert sigma == pytest.approx(axial_sigma(z), rel=0.25)
    fb = IR_FOCAL * cell.heads[0].kinect.projector_baseline
    valid = out[np.isfinite(out)].astype(np.float64)
    assert np.abs(valid * 1000 - np.rint(valid * 1000)).max() < 1e-3  # whole millimetres
    lattice = fb / (np.rint(fb / valid / DISPARITY_STEP) * DISPARITY_STEP)
    assert np.abs(valid - lattice).max() <= 0.5e-3  # a 1/8 px disparity, rounded to mm
    assert np.abs(np.nanmedian(centre) - z) < sigma


def _lag_correlation(err: np.ndarray, lag: int) -> float:
    a, b = err[:, :-lag], err[:, lag:]
    ok = np.isfinite(a) & np.isfinite(b)
    return float(np.corrcoef(a[ok], b[ok])[0, 1])


def test_depth_errors_are_correlated_over_the_window(cell):
    # a 9x9 correlation window (BlenSor, simkinect, Landau's simulator): errors
    # of pixels 2 px apart share most of their window; i.i.d. noise shares none
    err = plane_depth(cell, 1.0, 3)[100:380, 120:520] - 1.0
    assert _lag_correlation(err, 2) >= 0.5
    iid = cell.effects.without(["structured_light"])
    err = plane_depth(cell, 1.0, 3, iid)[100:380, 120:520] - 1.0
    assert abs(_lag_correlation(err, 2)) < 0.1


def _rise(out: np.ndarray, lo: float, hi: float) -> float:
    """10-90 % width (px) of the mean profile across the edge at column 320."""
    profile = np.nanmean(out[60:420, 290:350], axis=0)
    frac = (lo - profile) / (lo - hi)
    cols = np.arange(290, 350)
    return float(np.interp(0.9, frac, cols) - np.interp(0.1, frac, cols))


def test_a_step_edge_is_smoothed_over_the_window_and_a_cliff_stays_ragged(cell):
    # a 10 mm step at 1 m is 0.44 px of disparity: inside one window the match
    # averages it (a box of 9 px rises 10-90 % over 0.8 x 9 = 7.2 px)
    out = plane_depth(cell, 1.0, 4, step=0.01)
    assert _rise(out, 1.0, 0.99) == pytest.approx(0.8 * CORRELATION_WINDOW, abs=1.0)
    iid = cell.effects.without(["structured_light"])
    assert _rise(plane_depth(cell, 1.0, 4, iid, step=0.01), 1.0, 0.99) <= 3.0
    # a 100 mm cliff (4.8 px) is two surfaces: every pixel reads one of them
    cliff = plane_depth(cell, 1.0, 5, step=0.1)[60:420, 300:340]
    ok = np.isfinite(cliff)
    between = ok & (np.abs(cliff - 1.0) > 0.02) & (np.abs(cliff - 0.9) > 0.02)
    assert between.sum() < 0.005 * ok.sum()


def test_dark_surfaces_lose_depth_as_the_ir_model_predicts(cell):
    # Landau, Choo, Beling 2016: a dot returns 5.90e8 cos(theta) / r^2 (r in mm)
    # times the IR albedo, times Gamma(4.54, 0.196) speckle, plus N(-0.126, 10.4);
    # a dot (3x3 px) is found when its mean exceeds IR_DETECTION
    from scipy import stats

    valid = {
        a: np.isfinite(plane_depth(cell, 1.0, 6, albedo=a)[140:340, 220:420]).mean()
        for a in (0.05, 0.8)
    }
    assert valid[0.05] < 0.5 * valid[0.8]
    kin = cell.heads[0].kinect
    cam, *_ = plane_view(cell, 1.0)
    pixels = cam.pixel_grid()[140:340:5, 220:420:5].reshape(-1, 2)
    pts = cam.lift(pixels, np.ones(len(pixels)))
    to = np.array([kin.projector_offset, 0.0, 0.0]) - pts
    r = np.linalg.norm(to, axis=1)
    mean = 5.90e8 * 0.05 * (-to[:, 2] / r) / (r * 1000) ** 2
    g = np.linspace(0, 4, 4001)  # mean speckle of 9 pixels: Gamma(9 x 4.54, 0.196 / 9)
    pg = stats.gamma.pdf(g, 9 * 4.54, scale=0.196 / 9)
    found = stats.norm.sf(IR_DETECTION, loc=mean[:, None] * g - 0.126, scale=10.4 / 3)
    predicted = float(np.mean(np.trapezoid(found * pg, g, axis=1)))
    assert valid[0.05] == pytest.approx(predicted, rel=0.2)
    # a glossy white plane facing the unit at 0.8 m saturates the IR camera
    # at its highlight, where the mirror direction meets the IR camera
    glossy = np.isfinite(plane_depth(cell, 0.8, 6, specular=0.3)[140:340, 220:420])
    assert glossy.mean() < 0.9 * np.isfinite(plane_depth(cell, 0.8, 6)[140:340, 220:420]).mean()


def test_depth_range_and_grazing_surfaces_drop_out(cell):
    assert np.isnan(plane_depth(cell, 4.5, 0)).all()
    normals = np.zeros((480, 640, 3), np.float32)
    normals[:] = [0.0, -np.sin(np.radians(80)), -np.cos(np.radians(80))]  # 80 deg off the ray
    grazing = plane_depth(cell, 1.0, 0, normals=normals)
    assert np.isnan(grazing[200:280, 280:360]).all()


def test_projector_shadows_lie_away_from_the_projector(cell):
    box = ObjectSpec(1, "box", "box", (("x", 80.0), ("y", 80.0), ("z", 120.0)))
    pose = np.eye(4)
    pose[:3, 3] = [0.0, 0.0, 0.06]
    bare = dataclasses.replace(cell, checker=None, fixtures=())
    scene = RenderScene(bare, cell.lighting["standard"], (SceneObject(box, pose),))
    renderer = create_renderer("raycast")
    head = bare.heads[0]
    cam = head.cameras()[0]
    out = renderer.render(scene, cam)
    proj_pos = projector_centre(cam, head.kinect)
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
        out.ir,
        out.specular,
        cam,
        head.kinect,
        cell.sensors,
        cell.effects.without(["ir_dropout"]),
        lit,
        np.zeros(lit.shape, np.float32),
        NO_DISTORTION,
        np.random.default_rng(0),
    )
    # lateral noise lets edge pixels of the band read a lit neighbour now and then
    assert np.isnan(noisy[predicted]).mean() > 0.8


@pytest.fixture(scope="module")
def cluttered(cell, objects):
    specs = [objects.get(i) for i in (1, 4, 13, 36, 45, 52)]
    scene = RenderScene(cell, cell.lighting["standard"], place(cell, specs, 11))
    renderer = create_renderer("raycast")
    renders = {n: renderer.render(scene, u.true) for n, u in units(cell).items()}
    return scene, renderer, renders


def interference_run(cell, cluttered, sensors, kinect, n_active):
    _, renderer, renders = cluttered
    true = units(cell)
    cam = true[cell.heads[0].kinect.name].true
    out = renders[cam.name]
    projectors = []
    for h in cell.heads[:n_active]:
        c = true[h.kinect.name].true
        T = c.world_from_camera.copy()
        T[:3, 3] = projector_centre(c, h.kinect)
        projectors.append(Camera(f"{c.name}_p", c.K, c.width, c.height, T))
    reach = projector_reach(cam, out.depth, out.normals, projectors, renderer.visible_from)
    centres = np.array([p.centre for p in projectors])
    ratio = pattern_ratio(cam, out.depth, out.normals, reach, centres, 0)
    depth = kinect_depth(
        out.depth,
        out.normals,
        out.ir,
        out.specular,
        cam,
        kinect,
        sensors,
        cell.effects,
        reach[0],
        ratio,
        NO_DISTORTION,
        np.random.default_rng(5),
    )
    return depth, ratio


def test_interference_follows_the_other_patterns_brightness(cell, cluttered):
    still = dataclasses.replace(cell.heads[0].kinect, vibration=False)
    quiet = dataclasses.replace(cell.sensors, interference_loss=0.0, interference_corrupt=0.0)
    base, ratio = interference_run(cell, cluttered, quiet, still, 3)
    hit, _ = interference_run(cell, cluttered, cell.sensors, still, 3)
    region = (ratio > 0) & np.isfinite(base)
    assert region.sum() > 20000
    lost = np.isnan(hit[region]).mean()
    expected = np.minimum(cell.sensors.interference_loss * ratio[region], 1.0).mean()
    assert lost == pytest.approx(expected, rel=0.15)
    # nearer and more head-on projectors land brighter: the ratio is not constant
    assert np.percentile(ratio[region], 90) > 1.5 * np.percentile(ratio[region], 10)
    alone, ratio1 = interference_run(cell, cluttered, cell.sensors, still, 1)
    assert ratio1.max() == 0
    assert np.array_equal(np.isnan(alone), np.isnan(base))


def test_three_vibrating_units_cut_the_interference_error_by_82_percent(cell, cluttered):
    # Maimone & Fuchs 2012: with three units, vibration cut the interference
    # error (depth lost or wrong where patterns overlap) by 82 %
    still = dataclasses.replace(cell.heads[0].kinect, vibration=False)
    shaken = dataclasses.replace(still, vibration=True)
    quiet = dataclasses.replace(cell.sensors, interference_loss=0.0, interference_corrupt=0.0)
    base, ratio = interference_run(cell, cluttered, quiet, still, 3)
    region = (ratio > 0) & np.isfinite(base)

    def error(kinect):
        depth, _ = interference_run(cell, cluttered, cell.sensors, kinect, 3)
        with np.errstate(invalid="ignore"):
            bad = np.isnan(depth) | (np.abs(depth - base) > 0.003)
        return bad[region].mean()

    cut = 1.0 - error(shaken) / error(still)
    assert cut == pytest.approx(0.82, abs=0.05)


def _table_height(cell, view, world_box) -> float:
    """Mean world z of a Kinect's cloud over the table inside ``world_box``."""
    pts = view.points().reshape(-1, 3)
    pts = pts[np.isfinite(pts).all(axis=1)]
    (x0, x1), (y0, y1) = world_box
    inside = (pts[:, 0] > x0) & (pts[:, 0] < x1) & (pts[:, 1] > y0) & (pts[:, 1] < y1)
    return float(pts[inside, 2].mean())


def _predicted_height(cell, name, world_box) -> float:
    """The same from the drawn errors alone: each true table point seen by the
    true camera at depth z is reported at fb / (fb / z + D) (1 + s) + o along
    its pixel, and lifted with the calibrated camera."""
    unit = units(cell)[name]
    kin = next(h.kinect for h in cell.heads if h.kinect.name == name)
    dist = depth_distortion(cell, name, 480, 640)
    true, cal = unit.true, unit.calibrated
    rays = true.rays()  # world directions with camera z = 1
    z = -true.centre[2] / rays[..., 2]
    fx = kin.intrinsics.fx
    fb = fx * kin.projector_baseline
    v, u = np.mgrid[0:480, 0:640]
    u_ir = np.clip(np.rint(u - fx * kin.ir_offset / z).astype(int), 0, 639)
    reported = fb / (fb / z + dist.field[v, u_ir]) * (1 + dist.scale) + dist.offset
    pts = cal.lift(np.stack([u, v], axis=-1).reshape(-1, 2), reported.ravel())
    world = true.centre + rays.reshape(-1, 3) * z.reshape(-1, 1)
    (x0, x1), (y0, y1) = world_box
    inside = (world[:, 0] > x0) & (world[:, 0] < x1) & (world[:, 1] > y0) & (world[:, 1] < y1)
    return float(pts[inside, 2].mean())


def test_calibration_error_makes_two_views_of_one_surface_disagree(cell):
    # Each unit's true geometry is drawn from the cell's [calibration] spreads;
    # recorded as drawn (the spread method), two Kinects' clouds of the table
    # must disagree as those draws predict
    cell = dataclasses.replace(
        cell, calibration=dataclasses.replace(cell.calibration, method="spread")
    )
    box = ((-0.1, 0.1), (-0.1, 0.1))
    renderer = create_renderer("raycast")

    def heights(c):
        built = units(c)
        scene = RenderScene(c, c.lighting["standard"])
        renders = {n: renderer.render(scene, u.true) for n, u in built.items()}
        renderer.prepare(scene)
        capture, _ = sense(scene, renders, renderer, 0)
        return {v.name: _table_height(c, v.undistorted(), box) for v in capture.rgbd_views}

    measured = heights(cell)
    predicted = {n: _predicted_height(cell, n, box) for n in measured}
    gap = measured["kinect1"] - measured["kinect2"]
    expected = predicted["kinect1"] - predicted["kinect2"]
    assert abs(expected) > 0.002  # the configured errors are felt: a few mm
    assert gap == pytest.approx(expected, rel=0.3)
    perfect = heights(cell.without(["calibration_error"]))
    assert abs(perfect["kinect1"] - perfect["kinect2"]) < 0.0005


def test_stereo_sgbm_succeeds_on_texture_and_fails_on_plain(cell, objects):
    # printed (noise, dots) and plain objects, two tables
    # (periodic stripes and checkers are ambiguous for any matcher and left out);
    # every camera effect on, depth compared where the calibrated geometry is true
    cell = cell.without(["calibration_error"])
    tables = [(60, 1, 53, 70, 75), (57, 4, 63, 13, 55)]
    counts = {"textured": [0, 0], "plain": [0, 0]}
    renderer = create_renderer("raycast")
    for seed, ids in enumerate(tables):
        specs = [objects.get(i) for i in ids]
        scene = RenderScene(cell, cell.lighting["standard"], place(cell, specs, seed))
        renders = {c.name: renderer.render(scene, c) for c in cell.cameras()}
        capture, _ = sense(scene, renders, renderer, seed)
        for left, right in capture.undistorted().stereo_pairs().values():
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
    # (ideal colour cameras gave >= 0.70 here; demosaicing and the lens cost some)
    assert textured >= 0.60 and plain <= 0.40 and textured > 2 * plain, (textured, plain)


def patch(cell, img, cam, index):
    uv, _ = cam.project(cell.checker.geometry().centres[index : index + 1])
    u, v = np.rint(uv[0]).astype(int)
    return srgb_to_linear(img[v - 2 : v + 3, u - 2 : u + 3].reshape(-1, 3) / 255.0).mean(axis=0)


def test_two_cameras_record_the_same_grey_differently(cell):
    a, b = (camera_response(cell, n) for n in ("kinect1", "kinect2"))
    grey = np.full((1, 1, 3), 0.2)
    seen = [grey @ r.mixing.T * r.white_balance(grey @ r.mixing.T) for r in (a, b)]
    assert not np.allclose(*seen, rtol=0.01)
    assert np.allclose(a.mixing.sum(axis=1), 1.0)
    renderer = create_renderer("raycast")
    cam = cell.rgbd_cameras()[0]
    out = renderer.render(RenderScene(cell, cell.lighting["standard"]), cam)
    rng = np.random.default_rng(0)
    ra, _ = expose(out.rgb, a, cell.sensors, cell.effects, rng)
    rb, _ = expose(out.rgb, b, cell.sensors, cell.effects, rng)
    pa, pb = patch(cell, ra, cam, 21), patch(cell, rb, cam, 21)
    assert np.abs(pa / pa.sum() - pb / pb.sum()).max() > 0.01


def test_auto_exposure_holds_luma_while_chroma_shifts(cell):
    renderer = create_renderer("raycast")
    for cam in cell.rgbd_cameras():
        response = camera_response(cell, cam.name)
        luma, chroma = [], []
        for preset in cell.lighting.values():
            out = renderer.render(RenderScene(cell, preset), cam)
            img, _ = expose(out.rgb, response, cell.sensors, cell.effects, np.random.default_rng(1))
            p = patch(cell, img, cam, 21)  # neutral 5
            luma.append(p @ LUMA)
            chroma.append(p / p.sum())
        assert max(luma) / min(luma) <= 1.10, (cam.name, luma)
        assert np.ptp(np.array(chroma), axis=0).max() > 0.05


def test_vibration_blurs_the_colour_image(cell):
    renderer = create_renderer("raycast")
    cam = cell.rgbd_cameras()[0]
    out = renderer.render(RenderScene(cell, cell.lighting["standard"]), cam)
    response = camera_response(cell, cam.name)
    quiet = dataclasses.replace(cell.sensors, read_noise=0.0, full_well=1e9, optical_blur=0.0)
    free = cell.effects.without(["exposure_limit"])  # 1e9 electrons: no noise to speak of
    sharp, _ = expose(out.rgb, response, quiet, free, np.random.default_rng(2))
    blurred, _ = expose(out.rgb, response, quiet, free, np.random.default_rng(2), blur=1.5)

    def sharpness(img):
        g = img.astype(float).mean(axis=2)
        return np.abs(np.diff(g, axis=1)).mean() + np.abs(np.diff(g, axis=0)).mean()

    assert sharpness(blurred) < 0.97 * sharpness(sharp)


def _sites(img: np.ndarray, channel: int = 1) -> np.ndarray:
    """(H, W) bool: where an RGGB mosaic samples ``channel`` (0 red, 1 green, 2 blue)."""
    v, u = np.mgrid[0 : img.shape[0], 0 : img.shape[1]]
    return (v % 2) + (u % 2) == channel


@pytest.mark.parametrize("channel", [0, 1, 2])
def test_image_noise_follows_shot_noise_from_the_photon_count(cell, channel):
    # Poisson photon counts: var(e) = e, so after analogue gain g and white
    # balance w the linear signal m has var = (w g / full_well) m + const
    # (the RGB colour model: no colour matrix mixes the channels' noise);
    # at the sites of every channel of the mosaic
    cell = cell.with_colour(model="rgb")
    response = camera_response(cell, "kinect1")
    sensors = dataclasses.replace(cell.sensors, optical_blur=0.0)
    levels = np.linspace(0.01, 0.05, 8)  # radiance of 8 grey bands: dim, the gain rises
    rgb = np.broadcast_to(np.repeat(levels, 80)[None, :, None], (480, 640, 3)).astype(np.float32)
    img, exposure = expose(rgb, response, sensors, cell.effects, np.random.default_rng(7))
    assert exposure.time == sensors.max_exposure and exposure.gain > 2
    sites = _sites(img, channel)
    means, variances = [], []
    for k in range(8):
        cols = slice(80 * k + 8, 80 * (k + 1) - 8)
        code = img[:, cols, channel][sites[:, cols]].astype(np.float64)
        lin = srgb_to_linear(code / 255.0)
        step = np.gradient(srgb_to_linear(np.arange(256) / 255.0))[int(np.rint(code.mean()))]
        means.append(lin.mean())
        variances.append(lin.var() - step**2 / 12)  # less 8-bit rounding
    slope = np.polyfit(means, variances, 1)[0]
    model = response.white_balance(np.ones(3))[channel] * exposure.gain / sensors.full_well
    assert slope == pytest.approx(model, rel=0.15)


def _patch_snr(cell, img, cam, index) -> float:
    uv, _ = cam.project(cell.checker.geometry().centres[index : index + 1])
    u, v = np.rint(uv[0]).astype(int)
    window = (slice(v - 5, v + 6), slice(u - 5, u + 6))
    lin = srgb_to_linear(img[window][..., 1][_sites(img)[window]] / 255.0)
    return float(lin.mean() / lin.std())


def test_the_dark_preset_is_noisier_than_the_bright_one(cell):
    # the RGB colour model: no colour matrix mixes the channels' noise
    cell = cell.with_colour(model="rgb")
    renderer = create_renderer("raycast")
    cam = cell.rgbd_cameras()[0]
    response = camera_response(cell, cam.name)
    sensors = dataclasses.replace(cell.sensors, optical_blur=0.0)
    snr = {}
    for effects in (cell.effects, cell.effects.without(["exposure_limit"])):
        for preset in ("dark", "bright"):
            out = renderer.render(RenderScene(cell, cell.lighting[preset]), cam)
            img, _ = expose(out.rgb, response, sensors, effects, np.random.default_rng(8))
            snr[effects.exposure_limit, preset] = _patch_snr(cell, img, cam, 19)  # neutral 8
    assert snr[True, "dark"] < 0.8 * snr[True, "bright"]
    # free exposure collects the same electrons under any light
    assert snr[False, "dark"] == pytest.approx(snr[False, "bright"], rel=0.2)


def test_the_warm_dark_preset_starves_the_blue_channel(cell):
    # spectral model, white balance fixed for FL11: under 2900 K the blue raw signal
    # is a fraction of the red, the gain rises and the balance multiplies the
    # blue's few electrons, so the developed blue of a grey is the noisiest
    renderer = create_renderer("raycast")
    cam = cell.rgbd_cameras()[0]
    response = camera_response(cell, cam.name)
    sensors = dataclasses.replace(cell.sensors, optical_blur=0.0)
    snr, gain = {}, {}
    for preset in ("dark", "bright"):
        out = renderer.render(RenderScene(cell, cell.lighting[preset]), cam)
        img, exposure = expose(out.rgb, response, sensors, cell.effects, np.random.default_rng(8))
        uv, _ = cam.project(cell.checker.geometry().centres[22:23])  # neutral 3.5
        u, v = np.rint(uv[0]).astype(int)
        lin = srgb_to_linear(img[v - 5 : v + 6, u - 5 : u + 6].reshape(-1, 3) / 255.0)
        snr[preset], gain[preset] = lin.mean(axis=0) / lin.std(axis=0), exposure.gain
    assert gain["dark"] > 1.5 * gain["bright"]
    assert snr["dark"][2] < 0.8 * snr["bright"][2] and snr["dark"][2] == snr["dark"].min()


def test_bayer_mosaic_is_demosaiced_by_opencv(cell):
    response = camera_response(cell, "kinect1")
    sensors = dataclasses.replace(cell.sensors, read_noise=0.0, full_well=1e9, optical_blur=0.0)
    effects = cell.effects.without(["exposure_limit"])  # 1e9 electrons: no noise to speak of
    rgb = np.zeros((480, 640, 3), np.float32)
    rgb[:, :320] = [0.3, 0.05, 0.05]
    rgb[:, 320:] = [0.05, 0.05, 0.3]
    rng = np.random.default_rng(0)
    mosaic, _ = expose(rgb, response, sensors, effects, rng)
    full, _ = expose(rgb, response, sensors, effects.without(["bayer"]), rng)
    # flat areas come back as the full-colour camera records them
    assert np.abs(mosaic[:, 20:300].astype(int) - full[:, 20:300]).max() <= 1
    # the colour edge is interpolated from neighbours: colours differ there
    assert np.abs(mosaic[:, 318:322].astype(int) - full[:, 318:322]).max() > 10


def test_lens_distortion_is_undone_by_texrel_with_opencv(cell):
    unit = units(cell)["kinect1"]
    again = units(load_cell(ROOT / "scenes" / "workcell.toml"))["kinect1"]  # drawn from seeds
    assert unit.lens.any() and np.array_equal(unit.lens, again.lens)
    assert not np.array_equal(unit.lens, units(cell)["kinect2"].lens)
    K = unit.true.K
    v, u = np.mgrid[0:480, 0:640]
    ideal = (0.5 + 0.4 * np.sin(u / 12.0) * np.cos(v / 12.0)).astype(np.float32)  # smooth
    maps = lens_maps(K, unit.lens, 640, 480)
    taken = distort(ideal, maps)
    assert np.hypot(maps[0] - u, maps[1] - v).max() > 2  # pixels see ideal points px away
    back = undistort(taken, K, unit.lens)
    inner = (slice(40, 440), slice(60, 580))
    assert np.abs(back - ideal)[inner].mean() < 0.1 * np.abs(taken - ideal)[inner].mean()
    # natural vignetting: cos^4 of the ray angle (thin-lens law)
    falloff = vignetting(K, 640, 480)
    x, y = (0 - K[0, 2]) / K[0, 0], (0 - K[1, 2]) / K[1, 1]
    assert falloff[0, 0] == pytest.approx(np.cos(np.arctan(np.hypot(x, y))) ** 4, rel=1e-5)
    assert falloff[240, 320] == pytest.approx(1.0, abs=1e-5)


def test_switching_an_effect_off_leaves_the_other_draws_alone(cell, cluttered):
    scene, renderer, renders = cluttered
    built = units(cell)  # one calibration: the effects switch off in sensing only
    full, _ = sense(scene, renders, renderer, 3, built)
    # colour only: the depth stays bit for bit; the standard light needs less
    # than one frame time, so the exposure limit changes nothing there
    for off, colour_changes in (("bayer", True), ("exposure_limit", False)):
        alt = dataclasses.replace(scene, cell=cell.without([off]))
        other, _ = sense(alt, renders, renderer, 3, built)
        for a, b in zip(full.rgbd_views, other.rgbd_views, strict=True):
            assert np.array_equal(a.depth, b.depth, equal_nan=True)
            assert np.array_equal(a.rgb, b.rgb) != colour_changes
    ideal = dataclasses.replace(scene, cell=cell.without(["structured_light"]))
    iid, _ = sense(ideal, renders, renderer, 3, built)  # depth only: the colour stays bit for bit
    for a, b in zip(full.views, iid.views, strict=True):
        assert np.array_equal(a.rgb, b.rgb)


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


@pytest.mark.skipif(CPUS < 2, reason="one CPU: one task at a time")
def test_a_capture_is_the_same_to_the_bit_on_one_task_thread_and_on_two(cell, cluttered, tasks):
    """photograph renders and senses the cameras at once (texrel.workers.run_chains);
    every camera's render, images, depth and instance map are those of one
    camera after another."""
    scene, renderer, _ = cluttered
    built = units(cell)
    shots = []
    for threads in (1, 2):
        tasks(threads)
        shots.append(photograph(scene, renderer, 5, built))
    one, two = shots
    assert list(one.renders) == list(two.renders) == [c.name for c in cell.cameras()]
    for name, a in one.renders.items():
        b = two.renders[name]
        assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.depth, b.depth, equal_nan=True)
    for a, b in zip(one.capture.views, two.capture.views, strict=True):
        assert a.name == b.name and np.array_equal(a.rgb, b.rgb)
        assert (a.depth is None) == (b.depth is None)
        if a.depth is not None:
            assert np.array_equal(a.depth, b.depth, equal_nan=True)
    for name, mask in one.truth.masks.items():
        assert np.array_equal(mask, two.truth.masks[name])
    # and sense, given the renders, delivers what photograph delivered
    again, _ = sense(scene, one.renders, renderer, 5, built)
    for a, b in zip(one.capture.views, again.views, strict=True):
        assert np.array_equal(a.rgb, b.rgb)


def test_channel_means_are_numpys_to_the_bit():
    """The exposure meter's channel means (a compiled pass) equal numpy's
    float64 mean over the pixels, bit for bit, on skewed radiance."""
    from sim.sensors._kernels import channel_means

    rng = np.random.default_rng(4)
    for scale in (1e-3, 0.02, 5.0):
        rgb = (rng.random((480, 640, 3)) ** 3 * scale).astype(np.float32)
        assert np.array_equal(channel_means(rgb), rgb.reshape(-1, 3).mean(axis=0, dtype=np.float64))


def test_window_stats_are_the_brute_force_ones():
    """The correlation window's smallest and largest disparity and its sums
    (a pass along the rows, then the window's rows) equal those of every
    clipped window taken whole, ±inf where a window holds no detected pixel."""
    from numpy.lib.stride_tricks import sliding_window_view

    from sim.sensors._kernels import row_stats, window_stats

    rng = np.random.default_rng(5)
    depth = rng.uniform(0.5, 1.5, (40, 50)).astype(np.float32)
    ok = rng.random((40, 50)) < 0.3
    ok[:12, :12] = False  # windows with nothing detected
    fb, half = 580.0 * 0.075, 4
    weight = rng.uniform(10, 500, ok.shape).astype(np.float32)
    row = row_stats(depth, ok, weight, fb, half)
    got = np.array([[window_stats(row, r, c, half) for c in range(50)] for r in range(40)])
    disparity = fb / depth.astype(np.float64)
    pad = lambda a, v: np.pad(a, half, constant_values=v)  # noqa: E731
    windows = lambda a, v: sliding_window_view(pad(a, v), (9, 9))  # noqa: E731
    lo = windows(np.where(ok, disparity, np.inf), np.inf).min((2, 3))
    hi = windows(np.where(ok, disparity, -np.inf), -np.inf).max((2, 3))
    np.testing.assert_allclose(got[..., 0], lo, rtol=1e-12)  # (inf where lo is)
    np.testing.assert_allclose(got[..., 1], hi, rtol=1e-12)
    assert np.isinf(got[:8, :8, :2]).all()
    wt = np.where(ok, weight.astype(np.float64), 0.0)
    np.testing.assert_allclose(got[..., 2], windows(wt, 0.0).sum((2, 3)), rtol=1e-12)
    np.testing.assert_allclose(got[..., 3], windows(wt * disparity, 0.0).sum((2, 3)), rtol=1e-12)


def test_grey_world_gains_equalise_the_channel_means_on_green():
    gains = grey_world([0.2, 0.4, 0.8])
    assert gains.tolist() == [2.0, 1.0, 0.5]
    assert (gains * [0.2, 0.4, 0.8]).tolist() == [0.4, 0.4, 0.4]
    # a black channel gets a large finite gain, not a division by zero
    assert np.isfinite(grey_world([0.0, 0.3, 0.3])).all()


def test_each_camera_response_keeps_grey_and_a_unit_mean_white_balance_error():
    cell = load_cell(ROOT / "scenes" / "workcell.toml")
    rgb_cell = dataclasses.replace(cell, colour=dataclasses.replace(cell.colour, model="rgb"))
    a, b = camera_response(rgb_cell, "kinect1"), camera_response(rgb_cell, "kinect2")
    for r in (a, b):
        # the crosstalk mixes channels without tinting a grey, and leaves the
        # matrix to the sRGB identity; the white-balance error averages to one
        np.testing.assert_allclose(r.mixing.sum(axis=1), 1.0, atol=1e-12)
        off = r.mixing[~np.eye(3, dtype=bool)]
        assert (off > 0).all() and (np.diag(r.mixing) > off.max()).all()
        assert r.gains.tolist() == [1.0, 1.0, 1.0] and np.array_equal(r.matrix, np.eye(3))
        assert r.error.mean() == pytest.approx(1.0, abs=1e-12)
        assert r.error.std() > 0
    assert not np.allclose(a.error, b.error)  # each camera draws its own
    again = camera_response(rgb_cell, "kinect1")
    assert np.array_equal(again.mixing, a.mixing) and np.array_equal(again.error, a.error)
    # spectral model: no crosstalk beyond the sensitivities, fixed gains or
    # grey world per image, the camera's own matrix either way
    fixed = camera_response(cell, "kinect1")
    grey_colour = dataclasses.replace(cell.colour, white_balance="grey_world")
    grey = camera_response(dataclasses.replace(cell, colour=grey_colour), "kinect1")
    assert np.array_equal(fixed.mixing, np.eye(3)) and np.array_equal(grey.mixing, np.eye(3))
    assert fixed.gains is not None and grey.gains is None
    assert np.array_equal(fixed.matrix, grey.matrix) and not np.allclose(fixed.matrix, np.eye(3))
    assert np.array_equal(fixed.error, grey.error)
    mean = np.array([0.2, 0.4, 0.8])
    np.testing.assert_allclose(grey.white_balance(mean), grey_world(mean) * grey.error)


def test_motion_blur_spreads_a_point_along_a_line_of_its_length_keeping_its_energy():
    from sim.sensors.response import _motion_blur

    rgb = np.zeros((61, 61, 3), np.float32)
    rgb[30, 30] = 1.0
    for length in (4.0, 10.0):
        out = _motion_blur(rgb, length, np.random.default_rng(3))
        assert out[..., 0].sum() == pytest.approx(1.0, rel=1e-5)  # normalised kernel
        ys, xs = np.nonzero(out[..., 0] > 1e-6)  # above filter2D's rounding
        extent = np.hypot(ys.max() - ys.min(), xs.max() - xs.min())
        assert length - 1.5 <= extent <= length + 1.5, (length, extent)
        # centred on the point: as much of it on either side
        cy = (out[..., 0] * np.arange(61)[:, None]).sum()
        cx = (out[..., 0] * np.arange(61)[None, :]).sum()
        assert (cy, cx) == (pytest.approx(30.0, abs=0.5), pytest.approx(30.0, abs=0.5))
    flat = np.full((20, 20, 3), 0.3, np.float32)
    np.testing.assert_allclose(_motion_blur(flat, 6.0, np.random.default_rng(0)), flat, rtol=1e-5)


def test_exposure_metadata_names_the_dataset_keys():
    from sim.sensors.response import Exposure

    e = Exposure(time=0.02, gain=1.5, electrons=4000.0, exposure=0.3)
    assert e.metadata() == {"exposure": 0.3, "exposure_time": 0.02, "gain": 1.5}

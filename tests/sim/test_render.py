import dataclasses
import sys
from pathlib import Path

import colour
import numpy as np
import pytest

from sim.calibration import as_built
from sim.cell import workspace
from sim.defaults import BOX_MARGIN, FIXTURE_SECTIONS, SHADOW_OFFSET, TABLE_THICKNESS
from sim.objects import build_mesh, load_objects
from sim.placement.layouts import place_table
from sim.placement.physics import Placer
from sim.render import RenderOutput, RenderScene, SceneObject, create_renderer
from sim.render import _kernels as K
from sim.render.raycast import _box
from sim.render.scene import fixture_mesh, scene_parts, silhouettes
from sim.spectra import spectrum_rgb
from texrel.camera import Camera, transform_points
from texrel.colour import checker_reference
from texrel.errors import TexrelError

ROOT = Path(__file__).parents[2]
OBJECT_IDS = (1, 52, 60, 70, 75)  # block, printed block, tube... duck, lego


@pytest.fixture(scope="module")
def scene(cell):
    objects = load_objects(ROOT / "scenes" / "objects100.toml")
    specs = [objects.get(i) for i in OBJECT_IDS]
    with Placer() as placer:
        poses, _ = place_table(placer, specs, workspace(cell), np.random.default_rng(0))
    placed = tuple(SceneObject(s, p) for s, p in zip(specs, poses, strict=True))
    return RenderScene(cell, cell.lighting["standard"], placed)


@pytest.fixture(scope="module")
def renders(cell, scene):
    """Every backend's rendering of the fixed scene from two Kinects."""
    backends = {
        "raycast": create_renderer("raycast"),
        "pybullet": create_renderer("pybullet"),
        "mitsuba": create_renderer("mitsuba", spp=4),
    }
    cams = cell.rgbd_cameras()[:2]
    return {name: [r.render(scene, c) for c in cams] for name, r in backends.items()}


def test_a_plane_at_known_distance(cell):
    bare = RenderScene(
        dataclasses.replace(cell, checker=None, fixtures=()), cell.lighting["standard"]
    )
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = [0.05, -0.02, 1.0]
    cam = Camera("down", cell.rgbd_cameras()[0].K, 640, 480, T)
    for name, tol in (("raycast", 1e-4), ("pybullet", 1e-3), ("mitsuba", 1e-3)):
        out = create_renderer(name, **({"spp": 1} if name == "mitsuba" else {})).render(bare, cam)
        assert np.isfinite(out.depth).all(), name
        assert np.abs(out.depth - 1.0).max() <= tol, (name, np.abs(out.depth - 1.0).max())
        assert (out.instances == 0).all()
        assert np.abs(out.normals[100:-100, 100:-100] - [0, 0, -1]).max() < 1e-3, name


@pytest.mark.parametrize("backend", ["pybullet", "mitsuba"])
def test_backends_agree_with_raycast_on_geometry(renders, backend):
    for ref, out in zip(renders["raycast"], renders[backend], strict=True):
        both = np.isfinite(ref.depth) & np.isfinite(out.depth)
        assert both.mean() > 0.5
        assert (np.abs(ref.depth - out.depth)[both] <= 1e-3).mean() >= 0.99
        for k in range(1, len(OBJECT_IDS) + 1):
            a, b = ref.instances == k, out.instances == k
            if a.sum() + b.sum() == 0:
                continue
            assert (a & b).sum() / (a | b).sum() >= 0.98, (backend, k)


@pytest.mark.parametrize("backend", ["pybullet", "mitsuba"])
def test_backends_agree_for_an_off_centre_rolled_camera(cell, scene, backend):
    base = cell.rgbd_cameras()[0]
    roll = np.eye(4)
    c, s = np.cos(np.radians(20)), np.sin(np.radians(20))
    roll[:2, :2] = [[c, -s], [s, c]]
    K = np.array([[580.0, 0.0, 250.0], [0.0, 580.0, 200.0], [0.0, 0.0, 1.0]])
    cam = Camera("odd", K, 560, 440, base.world_from_camera @ roll)
    ref = create_renderer("raycast").render(scene, cam)
    out = create_renderer(backend, **({"spp": 1} if backend == "mitsuba" else {})).render(
        scene, cam
    )
    _agree(ref, out)


@pytest.mark.parametrize("backend", ["pybullet", "mitsuba"])
def test_backends_render_the_default_cell_as_built(cell, scene, backend):
    # the cameras as built have per-axis focal lengths (calibration_error):
    # mitsuba renders square pixels at the larger focal length and resamples
    cam = max((u.true for u in as_built(cell).values()), key=lambda c: abs(c.K[0, 0] - c.K[1, 1]))
    assert abs(cam.K[0, 0] - cam.K[1, 1]) > 0.1
    ref = create_renderer("raycast").render(scene, cam)
    out = create_renderer(backend, **({"spp": 1} if backend == "mitsuba" else {})).render(
        scene, cam
    )
    _agree(ref, out)
    both = np.isfinite(ref.depth) & np.isfinite(out.depth)
    assert out.rgb.shape == ref.rgb.shape and out.rgb[both].mean() > 0


def _agree(ref, out) -> None:
    """Another backend's rendering of one camera against the raycast's: depth
    within 1 mm on 99 % of the pixels both hit, instances on 99.5 %."""
    both = np.isfinite(ref.depth) & np.isfinite(out.depth)
    assert both.mean() > 0.5
    assert (np.abs(ref.depth - out.depth)[both] <= 1e-3).mean() >= 0.99
    assert (ref.instances == out.instances).mean() >= 0.995


def test_pybullet_shades_like_raycast(cell, renders):
    ref, out = renders["raycast"][0], renders["pybullet"][0]
    table = (ref.instances == 0) & (out.instances == 0) & np.isfinite(ref.depth)
    ratio = out.rgb[table].mean() / ref.rgb[table].mean()
    assert 0.5 < ratio < 2.0  # one directional light against the preset's lights


@pytest.mark.parametrize("backend", ["raycast", "pybullet", "mitsuba"])
def test_model_vertices_project_onto_their_depth(cell, scene, renders, backend):
    occluder = create_renderer("raycast")
    occluder.prepare(scene)
    for cam, out in zip(cell.rgbd_cameras()[:2], renders[backend], strict=True):
        for k, obj in enumerate(scene.objects, start=1):
            # the model's vertices, densified so that flat faces have inner vertices too
            mesh = build_mesh(obj.spec).subdivide_to_size(8.0)
            pts = transform_points(obj.world_from_object, mesh.vertices * 1e-3)
            # visible: nothing between the camera and a point just off the surface
            # (the shadow test, its ray starting a little towards the camera)
            towards = cam.centre - pts
            towards /= np.linalg.norm(towards, axis=1, keepdims=True)
            seen = occluder.visible_from(cam.centre, pts, towards)[0]
            uv, z = cam.project(pts[seen])
            inside = cam.in_image(uv) & (uv.min(axis=1) >= 1)
            inside &= (uv[:, 0] < cam.width - 2) & (uv[:, 1] < cam.height - 2)
            # 1/z is affine in the image over a plane: interpolate it between the
            # four pixel centres around the projection, all on the object
            uv = uv[inside]
            u0, v0 = np.floor(uv).astype(int).T
            fu, fv = (uv - np.floor(uv)).T
            corners = [(v0, u0), (v0, u0 + 1), (v0 + 1, u0), (v0 + 1, u0 + 1)]
            interior = np.all([out.instances[v, u] == k for v, u in corners], axis=0)
            quad = np.array([out.depth[v, u] for v, u in corners])
            interior &= np.ptp(quad, axis=0) < 5e-3  # no occlusion edge between them
            inv = list(1 / quad)
            w = [(1 - fu) * (1 - fv), fu * (1 - fv), (1 - fu) * fv, fu * fv]
            d = 1 / sum(wi * ii for wi, ii in zip(w, inv, strict=True))[interior]
            err = np.abs(d - z[inside][interior])
            assert interior.sum() >= 20, (backend, k)
            assert np.mean(err <= 2e-3) >= 0.99, (backend, k, np.mean(err <= 2e-3))


def patch_rgb(cell, out, cam, index):
    uv, _ = cam.project(cell.checker.geometry().centres[index : index + 1])
    u, v = np.rint(uv[0]).astype(int)
    return out.rgb[v - 1 : v + 2, u - 1 : u + 2].reshape(-1, 3).mean(axis=0)


@pytest.mark.parametrize("backend", ["raycast", "mitsuba"])
def test_lighting_presets_shift_the_colour_of_white(cell, backend):
    cam = cell.rgbd_cameras()[0]
    renderer = create_renderer(backend, **({"spp": 8} if backend == "mitsuba" else {}))
    chroma = {}
    for name, preset in cell.lighting.items():
        white = patch_rgb(cell, renderer.render(RenderScene(cell, preset), cam), cam, 18)
        chroma[name] = white / white.sum()
    for a, b in (("standard", "dark"), ("standard", "bright"), ("dark", "bright")):
        assert np.abs(chroma[a] - chroma[b]).max() > 0.02, (a, b, chroma)


def test_neutral_patches_stay_neutral_under_a_white_light(cell):
    """RGB colour model: under one light, a patch reflects its albedo times
    the light's colour; divided by the light's colour (a white light) the
    grey patches keep their published, near-neutral reflectance: shading
    adds no colour cast."""
    cell = cell.with_colour(model="rgb")
    preset = cell.lighting["bright"]
    one_light = dataclasses.replace(
        preset, lights=preset.lights[:1], ambient_spectrum=preset.lights[0].spectrum
    )
    cam = cell.rgbd_cameras()[1]
    out = create_renderer("raycast").render(RenderScene(cell, one_light), cam)
    light = spectrum_rgb(one_light.lights[0].spectrum)
    _, reference = checker_reference()
    for index in range(18, 24):
        rgb = patch_rgb(cell, out, cam, index) / light
        assert np.abs(rgb / rgb.sum() - reference[index] / reference[index].sum()).max() < 0.003
        assert np.ptp(rgb) / rgb.mean() < 0.07  # the chart's greys are neutral to a few %


def test_shadows_only_darken(cell, scene):
    cam = cell.rgbd_cameras()[0]
    lit = create_renderer("raycast", shadows=False).render(scene, cam)
    shadowed = create_renderer("raycast").render(scene, cam)
    assert np.all(shadowed.rgb <= lit.rgb + 1e-6)
    darker = (shadowed.rgb.sum(axis=2) < 0.8 * lit.rgb.sum(axis=2)).mean()
    assert 0.001 < darker < 0.2
    soft = create_renderer("raycast", soft_shadows=3).render(scene, cam)
    soft_lit = create_renderer("raycast", shadows=False, soft_shadows=3).render(scene, cam)
    assert np.all(soft.rgb <= soft_lit.rgb + 1e-6) and not np.allclose(soft.rgb, shadowed.rgb)


def test_silhouettes_cover_the_visible_pixels(cell, scene, renders):
    cam = cell.rgbd_cameras()[0]
    full = silhouettes(scene, cam)
    out = renders["raycast"][0]
    for k in range(len(scene.objects)):
        visible = out.instances == k + 1
        assert np.mean(full[k][visible]) > 0.999


@pytest.mark.parametrize("group", ["robot", "frame"])
def test_the_robots_and_the_frame_are_seen_and_in_no_object_mask(cell, scene, group):
    """Fig. 1a: every Kinect sees the cell's robot arms and its frame; a pixel
    whose depth is where a ray first meets those fixtures (cast at them
    alone) belongs to no object."""
    import open3d as o3d

    alone = o3d.t.geometry.RaycastingScene()
    for fixture in (f for f in cell.fixtures if f.name.startswith(group)):
        mesh = fixture_mesh(fixture)
        alone.add_triangles(
            o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
            o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)),
        )
    renderer = create_renderer("raycast")
    for cam in cell.rgbd_cameras():
        out = renderer.render(scene, cam)
        dirs = cam.rays().reshape(-1, 3)  # camera z = 1: t is planar depth
        rays = np.hstack([np.broadcast_to(cam.centre, dirs.shape), dirs]).astype(np.float32)
        t = alone.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy().reshape(out.depth.shape)
        seen = np.abs(t - out.depth) < 1e-4
        assert seen.sum() > 1000, (cam.name, group, int(seen.sum()))
        assert (out.instances[seen] == 0).all(), cam.name


def _embree(parts):
    """A ray-casting scene of ``parts`` alone, and the index of the table among them."""
    import open3d as o3d

    rays = o3d.t.geometry.RaycastingScene()
    for part in parts:
        rays.add_triangles(
            o3d.core.Tensor(part.vertices.astype(np.float32)),
            o3d.core.Tensor(part.faces.astype(np.uint32)),
        )
    return rays, [p.name for p in parts].index("table")


def _segments(seed: int, k: int = 40000, m: int = 6):
    """k random points with random unit normals and m random light positions
    spread over the whole cell: the posts from the floor up, the tubes, the
    robots, the table, the checker and the objects."""
    rng = np.random.default_rng(seed)
    lo, hi = np.array([-1.3, -1.0, -0.8]), np.array([1.3, 1.3, 1.1])
    pts = rng.uniform(lo, hi, (k, 3)).astype(np.float32)
    n = rng.normal(size=(k, 3))
    n = (n / np.linalg.norm(n, axis=1, keepdims=True)).astype(np.float32)
    return pts, n, rng.uniform(lo, hi, (m, 3)).astype(np.float32)


def _blocked(rays, pts, n, sources):
    """(m, k) bool: Embree finds something on the segment from each point
    (moved SHADOW_OFFSET along its normal) to each source."""
    import open3d as o3d

    start = pts + np.float32(SHADOW_OFFSET) * n
    out = []
    for src in sources:
        segments = np.hstack([start, src - start]).astype(np.float32)
        out.append(rays.test_occlusions(o3d.core.Tensor(segments), 0.0, 1.0).numpy())
    return np.array(out, bool)


def test_culled_shadow_rays_are_the_unblocked_ones(cell, scene):
    """visible_from casts shadow rays only where a segment meets a part's
    culling box: on random segments through the whole cell, and from the
    surface points of each Kinect's view to the lights (pixels culled in
    groups), it answers exactly as Embree does with every segment cast
    (conservative culling), a point facing away from a source does not
    see it, and pairs not asked about are False."""
    from sim.lighting import light_samples

    renderer = create_renderer("raycast")
    rays = _embree(scene_parts(scene))[0]
    lights = light_samples(scene.lighting).positions.astype(np.float32)
    sets = [_segments(seed=3)]
    for cam in cell.rgbd_cameras():
        out = renderer.render(scene, cam)
        hit = np.isfinite(out.depth.ravel())
        dirs = cam.rays().reshape(-1, 3)[hit]
        pts = (cam.centre + dirs * out.depth.ravel()[hit, None]).astype(np.float32)
        n = (out.normals.reshape(-1, 3)[hit] @ cam.camera_from_world[:3, :3]).astype(np.float32)
        sets.append((pts, n, lights))
    for pts, n, sources in sets:
        blocked = _blocked(rays, pts, n, sources)
        facing = np.einsum("kc,mkc->mk", n, sources[:, None] - pts[None]) > 0
        assert 0.01 < blocked[facing].mean() < 0.6  # the test has power
        assert np.array_equal(renderer.visible_from(sources, pts, n), facing & ~blocked)
        among = np.random.default_rng(len(pts)).random(facing.shape) < 0.5  # only these asked
        assert np.array_equal(
            renderer.visible_from(sources, pts, n, among), facing & ~blocked & among
        )


def test_culling_boxes_are_tight(cell, scene):
    """The culling boxes: a box fixture's is the fixture's own box, a
    cylinder's is as long as the cylinder and its facets wide (closed form);
    on random segments through the cell nearly every segment that meets a
    box is blocked (a part's bounding sphere, e.g. a post's 0.9 m one,
    fails this); no primary ray is settled wrongly on the table top (the
    analytic hit parameter within 1e-6 of Embree's, relative) or as a miss,
    and nearly every ray that ends on the open table top is settled."""
    import open3d as o3d

    for fixture in cell.fixtures:
        box = _box(np.asarray(fixture_mesh(fixture).vertices))
        if fixture.kind == "box":
            yaw = np.radians(fixture.yaw_deg)
            axes = np.array([[np.cos(yaw), np.sin(yaw), 0], [-np.sin(yaw), np.cos(yaw), 0]])
            assert np.allclose(box[0], fixture.a, atol=1e-9), fixture.name
            # each box axis is one of the fixture's, with its half size
            for axis, half in zip(box[1:4], box[4], strict=True):
                side = np.argmax(np.abs(np.vstack([axes, [0, 0, 1]]) @ axis))
                assert abs(half - fixture.b[side] / 2 - BOX_MARGIN) < 1e-9, fixture.name
        else:
            along = np.subtract(fixture.b, fixture.a)
            length = np.linalg.norm(along)
            long, *across = np.argsort(-np.abs(box[1:4] @ along))
            assert abs(box[4, long] - length / 2 - BOX_MARGIN) < 1e-9, fixture.name
            width = fixture.radius * np.cos(np.pi / FIXTURE_SECTIONS)  # facets' half width
            for a in across:
                assert width - 1e-9 < box[4, a] - BOX_MARGIN < fixture.radius + 1e-9, fixture.name
    renderer = create_renderer("raycast")
    renderer.prepare(scene)
    pts, n, sources = _segments(seed=4)
    rays, table = _embree(scene_parts(scene))
    among = np.ones((len(sources), len(pts)), bool)
    _, test = K.shadow_candidates(
        pts, n, sources, np.float32(SHADOW_OFFSET), renderer._boxes, among
    )
    assert test.mean() > 0.1
    assert _blocked(rays, pts, n, sources)[test].mean() > 0.95
    for cam in cell.cameras():
        centre, dirs = cam.centre.astype(np.float32), cam.rays(dtype=np.float32).reshape(-1, 3)
        half = np.asarray(cell.table_size) / 2
        boxes = renderer._boxes[1:]  # all but the table's
        t = K.table_hits(centre, dirs, half[0], half[1], TABLE_THICKNESS, boxes)
        cast = np.hstack([np.broadcast_to(centre, dirs.shape), dirs]).astype(np.float32)
        hits = rays.cast_rays(o3d.core.Tensor(cast))
        t_ref, part = hits["t_hit"].numpy(), hits["geometry_ids"].numpy()
        settled = t > 0
        assert (part[settled] == table).all(), cam.name
        assert np.abs(t[settled] / t_ref[settled] - 1).max() < 1e-6, cam.name
        assert np.isinf(t_ref[t == -1]).all(), cam.name
        on_top = (part == table) & (np.abs(centre[2] + t_ref * dirs[:, 2]) < 1e-5)
        assert settled.sum() > 0.95 * on_top.sum(), cam.name


def test_blackbodies_follow_the_planckian_locus():
    sRGB = colour.RGB_COLOURSPACES["sRGB"]
    for T in (2900.0, 4000.0, 5000.0, 6500.0, 9000.0):
        xy = colour.XYZ_to_xy(colour.RGB_to_XYZ(spectrum_rgb(f"blackbody:{T:g}"), sRGB))
        assert np.abs(xy - colour.temperature.CCT_to_xy_Kang2002(T)).max() < 3e-3, T
    warm, cool = spectrum_rgb("blackbody:2900"), spectrum_rgb("blackbody:9000")
    assert warm[0] > warm[2] and cool[2] > cool[0]
    # the CIE D series at 6504 K is D65's white: linear sRGB (1, 1, 1)
    assert spectrum_rgb("daylight:6504") == pytest.approx(np.ones(3), abs=0.01)


def test_checker_reference_matches_published_srgb():
    names, rgb = checker_reference()
    srgb8 = np.rint(colour.cctf_encoding(rgb) * 255).astype(int)
    expected = {
        "dark skin": (116, 79, 65),
        "orange": (224, 124, 48),
        "blue": (40, 62, 145),
        "white 9.5 (.05 D)": (241, 242, 235),
        "neutral 5 (.70 D)": (121, 121, 121),
        "black 2 (1.5 D)": (50, 50, 50),
    }
    for name, value in expected.items():
        assert np.abs(srgb8[names.index(name)] - value).max() <= 1, name


def test_factory_errors(monkeypatch):
    with pytest.raises(TexrelError, match="unknown render backend 'povray'"):
        create_renderer("povray")
    monkeypatch.setitem(sys.modules, "sim.render.mitsuba", None)
    with pytest.raises(TexrelError, match="render backend 'mitsuba' is not installed"):
        create_renderer("mitsuba")


def test_render_output_is_validated():
    z = np.zeros((4, 5), np.float32)
    with pytest.raises(TexrelError, match="render output"):
        RenderOutput(np.zeros((4, 5, 3)), z, np.zeros((4, 5, 3), np.float32), z.astype(np.int32))

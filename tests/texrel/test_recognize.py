import dataclasses
from pathlib import Path

import numpy as np
import pytest

from sim.cell import capture as shoot
from sim.config import load_cell
from sim.objects import load_objects
from sim.placement.physics import Placer
from sim.render import create_renderer
from texrel.camera import undistort
from texrel.capture import Capture, View
from texrel.classifier import TexletForest
from texrel.cluster_split import split_labels
from texrel.errors import TexrelError
from texrel.front_end import Settings, describe, texlets_of
from texrel.recognize import Model, Recognition, load_model
from texrel.segmentation import cluster_labels, segment, segmentation_scores
from texrel.table import _plane_inliers, above_plane, fit_plane, over_workspace
from texrel.training import evaluate

ROOT = Path(__file__).parents[2]
IDS = (1, 4, 17)  # red block, yellow cylinder, teal capsule


@pytest.fixture(scope="module")
def captures():
    """(obj_id, lighting, capture, truth): three objects, two poses under standard
    light and one under bright light, and an empty table; every sensor effect
    on but calibration error (these tests compare with the exact geometry)."""
    cell = load_cell(ROOT / "scenes" / "workcell.toml").without(["calibration_error"])
    objects = load_objects(ROOT / "scenes" / "objects100.toml")
    renderer = create_renderer("raycast")
    out = []
    with Placer() as placer:
        for k, obj_id in enumerate(IDS):
            for j, lighting in enumerate(("standard", "standard", "bright")):
                rng = np.random.default_rng(10 * k + j)
                shot = shoot(cell, [objects.get(obj_id)], lighting, renderer, rng, placer)
                out.append((obj_id, lighting, shot.capture, shot.truth))
        shot = shoot(cell, [], "standard", renderer, np.random.default_rng(99), placer)
        out.append((None, "standard", shot.capture, shot.truth))
    return out


def test_clusters_are_dbscan_components():
    rng = np.random.default_rng(0)
    # two dense 4 cm cubes 10 cm apart, and a point 5 cm from both
    cubes = [rng.uniform(0, 0.04, (3000, 3)) + np.array([x, 0, 0]) for x in (0.0, 0.14)]
    pts = np.vstack([cubes[0], cubes[1], [[0.09, 0.02, 0.02]]])
    labels = cluster_labels(pts)
    first, second = labels[:3000], labels[3000:6000]
    assert len(set(first)) == 1 and len(set(second)) == 1 and first[0] != second[0]
    assert first[0] >= 0 and second[0] >= 0 and labels[-1] == -1


def test_segmentation_survives_calibration_error_between_the_units():
    # each unit sees the table a few mm off: no strip of it may stand as an object;
    # nor may the cell's fixtures
    cell = load_cell(ROOT / "scenes" / "workcell.toml")
    objects = load_objects(ROOT / "scenes" / "objects100.toml")
    renderer = create_renderer("raycast")
    with Placer() as placer:
        for ids, seed in (((4,), 1), ((), 2)):
            specs = [objects.get(i) for i in ids]
            shot = shoot(cell, specs, "standard", renderer, np.random.default_rng(seed), placer)
            capture = shot.capture.undistorted()
            assert len(segment(capture)) == len(ids)
            # the robots and the frame stand above the table in the views, off the workspace
            pts = np.vstack([v.points().reshape(-1, 3) for v in capture.rgbd_views])
            tall = pts[pts[:, 2] > 0.05]
            assert (~over_workspace(capture, tall)).sum() > 10000


def test_segmentation_finds_the_object_in_every_view(captures):
    # lens distortion is undone first, as the recognition front end does
    for obj_id, _, taken, truth in captures:
        capture = taken.undistorted()
        clusters = segment(capture)
        if obj_id is None:
            assert clusters == []
            continue
        assert len(clusters) == 1
        hit = seen_total = 0
        for view, raw in zip(capture.rgbd_views, taken.rgbd_views, strict=True):
            lens = raw.metadata["dist_coeffs"]
            mask = undistort(truth.masks[view.name], view.camera.K, lens, True)
            found, true = clusters[0].masks[view.name], mask == 1
            seen = true & np.isfinite(view.depth)  # the IR return loses dark, oblique faces
            # precision: the window and the registration to colour blur the edges
            assert (found & true).sum() / max(found.sum(), 1) > 0.8
            hit, seen_total = hit + (found & seen).sum(), seen_total + seen.sum()
        assert hit / seen_total > 0.5  # recall over the views: the bottom 8 mm is cut


def test_texlets_of_a_box_lie_on_its_faces(captures):
    _, _, capture, truth = captures[0]  # the red block, 80 x 60 x 40 mm
    tex = texlets_of(capture, Settings())
    assert 200 <= len(tex) <= 3000
    R = truth.objects[0].world_from_object[:3, :3]
    local = np.abs(tex.normals @ R)  # normals in the box frame
    # (> 0.85 with i.i.d. depth noise; the 9 px correlation window rounds the edges)
    assert np.mean(local.max(axis=1) > np.cos(np.radians(15))) > 0.7
    centre = truth.objects[0].world_from_object[:3, 3]
    inside = np.abs((tex.pts - centre) @ R) <= np.array([0.04, 0.03, 0.02]) + 0.006
    assert inside.all(axis=1).mean() > 0.95


def test_train_recognise_and_round_trip_the_model(captures, tmp_path):
    settings = Settings()
    X, y, test = [], [], []
    for obj_id, lighting, capture, _ in captures:
        if obj_id is None:
            continue
        if lighting == "standard":
            X.append(describe(capture, settings))
            y.append(obj_id)
        else:
            test.append((obj_id, capture))
    # two samples per object: split every node (the paper's 5 would leave stumps)
    forest = TexletForest(min_samples_split=2, subsample=1.0, random_state=0)
    model = Model.from_forest(settings, forest.fit(np.array(X), np.array(y)))
    model.save(tmp_path / "m.npz")
    loaded = load_model(tmp_path / "m.npz")
    assert loaded.settings == settings and np.array_equal(loaded.classes, model.classes)
    assert np.array_equal(loaded.votes(np.array(X)), model.votes(np.array(X)))
    for obj_id, capture in test:  # held-out lighting
        result = loaded.recognise(capture)
        assert result.obj_id == obj_id, result
        assert result.candidates[0] == (obj_id, result.confidence)
    scores = evaluate(loaded, np.array(X), np.array(y))
    assert scores["accuracy"] == 1.0 and scores["samples"] == 6
    empty = captures[-1][2]
    assert loaded.recognise(empty) == Recognition(None, 0.0, ())


def test_stereo_sensor_and_view_selection(captures):
    _, _, capture, _ = captures[0]
    one = describe(capture, Settings(views=("kinect1",)))  # kinect2 loses the red block's IR
    stereo = describe(capture, Settings(sensor="stereo", views=("stereo1", "stereo3")))
    assert one is not None and stereo is not None and one.shape == stereo.shape
    with pytest.raises(TexrelError, match=r"no RGBD views \['kinect9'\]; it has \['kinect1'"):
        describe(capture, Settings(views=("kinect9",)))
    with pytest.raises(TexrelError, match=r"no RGBD views \['stereo1'\]"):
        describe(capture, Settings(views=("stereo1",)))  # a pair, but the sensor is kinect
    names = Settings(sensor="stereo", views=("stereo1", "stereo3_left")).view_names()
    assert names == {"stereo1_left", "stereo1_right", "stereo3_left", "stereo3_right"}
    assert Settings(views=("kinect2",)).view_names() == {"kinect2"}
    assert Settings().view_names() is None
    rgbd_only = Capture(capture.rgbd_views, capture.lighting, capture.checker)
    with pytest.raises(TexrelError, match=r"no stereo pairs; it has \[\]"):
        describe(rgbd_only, Settings(sensor="stereo"))


def test_bad_inputs_give_clear_errors(captures, tmp_path):
    _, _, capture, _ = captures[0]
    moved = dataclasses.replace(
        capture.checker, world_from_checker=np.eye(4) @ np.diag([1, 1, 1, 1.0])
    )
    far = moved.world_from_checker.copy()
    far[:3, 3] = [0.0, 3.0, 0.0]
    away = Capture(
        capture.views, capture.lighting, dataclasses.replace(moved, world_from_checker=far)
    )
    with pytest.raises(TexrelError, match="out of frame"):
        describe(away, Settings())
    with pytest.raises(TexrelError, match="needs the checker"):
        describe(Capture(capture.views, capture.lighting, None), Settings())
    blind = tuple(
        View(v.camera, v.rgb, np.full(v.rgb.shape[:2], np.nan, np.float32), v.kind)
        if v.kind == "rgbd"
        else v
        for v in capture.views
    )
    assert describe(Capture(blind, capture.lighting, capture.checker), Settings()) is None
    (tmp_path / "x.npz").write_bytes(b"not a model")
    with pytest.raises(TexrelError, match="not a texrel model"):
        load_model(tmp_path / "x.npz")


def test_signatures_are_pose_invariant_on_simulated_objects(captures):
    """Each object in three poses (two lights) is closer to itself than to the others."""
    sigs = {}
    for obj_id, _, capture, _ in captures:
        if obj_id is not None:
            sigs.setdefault(obj_id, []).append(describe(capture, Settings()))
    within = max(np.abs(a - b).sum() for s in sigs.values() for a in s for b in s)
    between = min(
        np.abs(a - b).sum() for i in sigs for j in sigs if i < j for a in sigs[i] for b in sigs[j]
    )
    assert within * 1.2 < between, (within, between)


def test_ten_poses_of_an_object_stay_closer_than_other_objects(captures):
    """The red block in ten random resting poses against the other objects."""
    cell = load_cell(ROOT / "scenes" / "workcell.toml")
    objects = load_objects(ROOT / "scenes" / "objects100.toml")
    renderer = create_renderer("raycast")
    block = objects.get(1)
    poses = []
    with Placer() as placer:
        for k in range(10):
            rng = np.random.default_rng(100 + k)
            shot = shoot(cell, [block], "standard", renderer, rng, placer)
            poses.append(describe(shot.capture, Settings()))
    others = [describe(c, Settings()) for obj_id, _, c, _ in captures if obj_id not in (None, 1)]
    within = max(np.abs(a - b).sum() for a in poses for b in poses)
    between = min(np.abs(a - b).sum() for a in poses for b in others)
    assert within * 1.2 < between, (within, between)


def test_segmentation_scores_count_correct_merged_and_split_clusters():
    # instances of 100, 100 and 50 px; cluster 0 takes all of instances 0 and
    # 1 (merged), clusters 1 and 2 take 30 and 20 px of instance 2 (split; the
    # first holds 60 % of it, so it is correct too), cluster 3 is 40 px of
    # table and 10 of instance 2 (neither)
    overlap = [[100, 100, 0], [0, 0, 30], [0, 0, 20], [0, 0, 10]]
    scores = segmentation_scores(overlap, [200, 30, 20, 50], [100, 100, 50])
    assert scores == {"clusters": 4, "instances": 3, "correct": 1, "merged": 1, "split": 1}
    # one cluster per instance, each with a fringe of table: all correct
    scores = segmentation_scores(np.diag([90, 80, 45]), [100, 100, 60], [100, 100, 50])
    assert scores == {"clusters": 3, "instances": 3, "correct": 3, "merged": 0, "split": 0}


def _box_surface(lo, hi, step, rng):
    """Points on the top and the four sides of an axis-aligned box, (n, 3)."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    xs, ys, zs = (np.arange(a, b + 1e-9, step) for a, b in ((x0, x1), (y0, y1), (z0, z1)))
    top = np.array([(x, y, z1) for x in xs for y in ys])
    sides = [np.array([(x, y, z) for y in ys for z in zs]) for x in (x0, x1)]
    sides += [np.array([(x, y, z) for x in xs for z in zs]) for y in (y0, y1)]
    pts = np.vstack([top, *sides])
    return pts + rng.normal(0, 0.001, pts.shape)  # Kinect-like noise at table range


def _noisy(colour, n, rng, gain=1.0):
    return np.clip(np.asarray(colour) * gain + rng.normal(0, 4, (n, 3)), 0, 255).astype(np.uint8)


def test_colour_regions_split_touching_objects_of_two_colours():
    rng = np.random.default_rng(3)
    # a red and a blue block of the same height side by side, in contact:
    # one Euclidean cluster, two objects (the faces in contact are unseen)
    red = _box_surface((0.0, 0.0, 0.0), (0.05, 0.05, 0.04), 0.002, rng)
    blue = _box_surface((0.0505, 0.0, 0.0), (0.1, 0.05, 0.04), 0.002, rng)
    red = red[(red[:, 0] < 0.049) | (red[:, 2] > 0.039)]
    blue = blue[(blue[:, 0] > 0.0515) | (blue[:, 2] > 0.039)]
    pts = np.vstack([red, blue])
    rgb = np.vstack([_noisy((184, 38, 43), len(red), rng), _noisy((31, 78, 156), len(blue), rng)])
    assert len(set(cluster_labels(pts)) - {-1}) == 1
    labels = split_labels(pts, rgb, np.zeros(len(pts), int))
    a, b = labels[: len(red)], labels[len(red) :]
    major_a, major_b = np.bincount(a[a >= 0]).argmax(), np.bincount(b[b >= 0]).argmax()
    assert major_a != major_b
    # the rest is the band of voxels straddling the contact, of mixed colour
    assert (a == major_a).mean() > 0.85 and (b == major_b).mean() > 0.85


def test_colour_regions_keep_a_shaded_one_coloured_object_whole_and_noise_out():
    rng = np.random.default_rng(4)
    # an L profile (two blocks in one colour, a concave crease between them)
    # whose faces are shaded differently, and a noise cluster left as it was
    low = _box_surface((0.0, 0.0, 0.0), (0.08, 0.03, 0.02), 0.002, rng)
    high = _box_surface((0.0, 0.03, 0.0), (0.02, 0.05, 0.06), 0.002, rng)
    pts = np.vstack([low, high, [[0.5, 0.5, 0.5]]])
    rgb = np.vstack(
        [
            _noisy((31, 78, 156), len(low), rng),
            _noisy((31, 78, 156), len(high), rng, gain=0.8),
            [[0, 0, 0]],
        ]
    )
    labels = split_labels(pts, rgb, np.r_[np.zeros(len(pts) - 1, int), -1])
    assert labels[-1] == -1
    assert len(set(labels[:-1])) == 1 and labels[0] >= 0


def test_plane_inlier_counts_and_points_above_equal_numpy():
    rng = np.random.default_rng(5)
    cloud = rng.normal(size=(5000, 3)) * 0.2
    cloud[rng.random(5000) < 0.1] = np.nan  # pixels without depth
    normals = rng.normal(size=(40, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    offsets = rng.normal(size=40) * 0.05
    finite = cloud[np.isfinite(cloud[:, 0])]
    counts = _plane_inliers(np.ascontiguousarray(finite.T), normals, offsets, 0.01)
    ref = (np.abs(finite @ normals.T + offsets) <= 0.01).sum(axis=0)
    assert np.array_equal(counts, ref)
    with np.errstate(invalid="ignore"):
        above = np.flatnonzero(cloud @ normals[0] + offsets[0] > 0.005)
    assert np.array_equal(above_plane(cloud, normals[0], offsets[0], 0.005), above)


def test_the_plane_fit_finds_a_tilted_table_under_clutter():
    rng = np.random.default_rng(6)
    xy = rng.uniform(-0.4, 0.4, (20000, 2))
    table = np.column_stack([xy, 0.02 * xy[:, 0] - 0.01 * xy[:, 1] + 0.003])
    table[:, 2] += rng.normal(0, 0.001, len(table))  # 1 mm noise
    clutter = np.column_stack([rng.uniform(-0.2, 0.2, (8000, 2)), rng.uniform(0.01, 0.2, 8000)])
    normal, d = fit_plane(np.vstack([table, clutter]), np.random.default_rng(0))
    truth = np.array([-0.02, 0.01, 1.0]) / np.linalg.norm([-0.02, 0.01, 1.0])
    normal, d = (normal, d) if normal[2] > 0 else (-normal, -d)
    assert np.degrees(np.arccos(min(1.0, normal @ truth))) < 0.2
    assert abs(d + 0.003 * truth[2]) < 5e-4  # the plane passes 3 mm up at the origin


def test_a_chart_an_object_hides_from_one_view_leaves_only_that_view_uncalibrated(captures):
    # a tall box between kinect1 and the chart: its face reads 10 cm nearer
    # than the patches and shows its own colour there; the other views keep
    # their calibration
    from texrel.front_end import table_objects

    _, _, capture, _ = captures[0]
    view = capture.view("kinect1").undistorted()
    uv, z = view.camera.project(capture.checker.centres)
    (u0, v0), (u1, v1) = (
        np.floor(uv.min(axis=0)).astype(int) - 8,
        np.ceil(uv.max(axis=0)).astype(int) + 8,
    )
    rgb, depth = view.rgb.copy(), view.depth.copy()
    rgb[v0:v1, u0:u1] = [230, 60, 160]
    depth[v0:v1, u0:u1] = z.min() - 0.1
    hidden = tuple(
        View(v.camera, rgb, depth, v.kind) if v.name == "kinect1" else v.undistorted()
        for v in capture.views
    )
    before = table_objects(capture, Settings())
    after = table_objects(Capture(hidden, capture.lighting, capture.checker), Settings())
    calibrated = {p.name: p.calibration is not None for p in after[0].views}
    assert calibrated == {"kinect1": False, "kinect2": True, "kinect3": True}
    assert all(p.calibration is not None for p in before[0].views)
    colours = np.random.default_rng(0).uniform(0, 255, (50, 3))
    for a, b in zip(before[0].views[1:], after[0].views[1:], strict=True):
        assert np.array_equal(a.calibration.correct(colours), b.calibration.correct(colours))

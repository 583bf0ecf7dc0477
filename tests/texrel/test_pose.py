from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

import texrel.registration
from sim.cell import capture as shoot
from sim.config import load_cell
from sim.objects import ObjectSet, export_models, load_objects
from sim.placement.physics import Placer
from sim.render import create_renderer
from sim.sensor_specs import EFFECTS
from texrel.bop import read_json, read_model_ply
from texrel.camera import transform_points
from texrel.classifier import TexletForest
from texrel.clouds import References, to_open3d
from texrel.defaults import (
    POSE_INLIER,
    POSE_REFINE_MARGIN,
    POSE_REFINE_MOST,
    POSE_TURN_STEP,
    UNKNOWN_CONFIDENCE,
    UNKNOWN_DISTANCE,
    UNKNOWN_HEIGHT,
)
from texrel.errors import TexrelError
from texrel.front_end import Settings, signature, table_objects
from texrel.harness.pose_eval import match
from texrel.metrics import pose_errors
from texrel.pose import estimate, height_error
from texrel.pose_targets import mesh_cloud
from texrel.recognize import Model
from texrel.registration import (
    _chosen,
    _first_round,
    _fits,
    _last_round,
    _starts,
    _turns,
    _winner,
    align,
    align_all,
)
from texrel.texlets import Texlets
from texrel.training import _object_frame

ROOT = Path(__file__).parents[2]
KNOWN = (70, 1)  # duck (no symmetry), red block (discrete symmetry)
ABSENT = 13  # red ball: not in training


def _capture(cell, objects, renderer, placer, ids, seed):
    specs = [objects.get(i) for i in ids]
    shot = shoot(cell, specs, "standard", renderer, np.random.default_rng(seed), placer)
    return shot.capture, shot.truth


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """A model trained on three resting poses of each known object, its
    meshes, and a table holding both known objects and an absent one, seen by
    ideal sensors: these tests hold the pose algorithm to millimetres (what the
    cell's sensor effects cost is measured by `texrel experiment realism`)."""
    cell = load_cell(ROOT / "scenes" / "workcell.toml").without(EFFECTS)
    objects = load_objects(ROOT / "scenes" / "objects100.toml")
    renderer = create_renderer("raycast")
    folder = tmp_path_factory.mktemp("set")
    ids = (*KNOWN, ABSENT)
    export_models(ObjectSet(objects.name, objects.file, tuple(objects.get(i) for i in ids)), folder)
    folder = folder / "models"
    settings = Settings()
    X, y, poses, clouds = [], [], [], []
    with Placer() as placer:
        for obj_id in KNOWN:
            for seed in range(3):
                capture, truth = _capture(cell, objects, renderer, placer, [obj_id], 50 + seed)
                (found,) = table_objects(capture, settings, clouds=True)
                X.append(signature(found.texlets, settings))
                y.append(obj_id)
                poses.append(truth.objects[0].world_from_object)
                clouds.append(_object_frame(found.cloud, poses[-1]))
        table = _capture(cell, objects, renderer, placer, list(ids), 7)
        empty = _capture(cell, objects, renderer, placer, [], 8)
    from texrel.clouds import References

    forest = TexletForest(min_samples_split=2, subsample=1.0, random_state=0)
    forest.fit(np.array(X), np.array(y))
    model = Model.from_forest(settings, forest, References.build(X, y, poses, clouds))
    models = {i: read_model_ply(folder / f"obj_{i:06d}.ply") for i in ids}
    infos = {int(k): v for k, v in read_json(folder / "models_info.json").items()}
    return model, models, infos, table, empty


@pytest.mark.parametrize("source", ["training", "mesh"])
def test_known_objects_are_posed_and_the_absent_one_is_rejected_or_flagged(world, source):
    model, models, infos, (capture, truth), _ = world
    meshes = {i: mesh_cloud(models[i]) for i in KNOWN}
    detections = estimate(capture, model, source, meshes)
    owners = match(detections, truth.masks)
    assert sorted(o for o in owners if o) == [1, 2, 3]  # every object is one cluster
    found = table_objects(capture, model.settings)  # the same clusters, in the same order
    for det, owner, obj in zip(detections, owners, found, strict=True):
        gt = truth.objects[owner - 1]
        x = signature(obj.texlets, model.settings)
        refs = model.references
        own = np.abs(refs.X[refs.obj_ids == det.obj_id].astype(np.float64) - x).sum(axis=1)
        assert det.novelty == (pytest.approx(own.min()) if det.obj_id else np.inf)
        if gt.obj_id == ABSENT:
            assert det.obj_id is None or not det.verified, det
            assert not det.known
            continue
        assert det.obj_id == gt.obj_id and det.verified
        assert det.confidence >= UNKNOWN_CONFIDENCE and det.novelty <= UNKNOWN_DISTANCE
        # the open-set height check, against the ground truth: the object's
        # true top on the table against its training samples' true tops
        pts = models[gt.obj_id].pts / 1000.0
        top = transform_points(gt.world_from_object, pts)[:, 2].max()
        tops = [transform_points(T, pts)[:, 2].max() for T in refs.poses[refs.obj_ids == gt.obj_id]]
        nearest = min(abs(top - t) for t in tops)
        if det.height_error is None:  # its foot unseen: not held against its height
            assert det.known, det
        elif nearest <= UNKNOWN_HEIGHT / 2:  # a rest the training saw: kept
            assert det.height_error <= UNKNOWN_HEIGHT and det.known, (gt.obj_id, nearest, det)
        elif nearest >= 2 * UNKNOWN_HEIGHT:  # a rest it never saw: flagged by its height
            assert det.height_error > UNKNOWN_HEIGHT and not det.known, (gt.obj_id, nearest, det)
        pts = models[gt.obj_id].pts / 1000.0
        e = pose_errors(det.world_from_object, gt.world_from_object, pts, infos[gt.obj_id])
        # against the mesh within 2 deg; against a training sample's cloud
        # (three views fused, each with its Kinect's noise and the units'
        # 1-2 mm misregistration, not the exact surface) within 3 deg:
        # object 1 is posed at 2.6 deg from it
        limit = {"mesh": 2.0, "training": 3.0}[source]
        assert e["re_sym"] <= limit and e["te_sym"] <= 3.0, (source, gt.obj_id, e)
        assert e["correct"] and 0.0 < det.score <= 1.0
        assert set(det.seconds) == {"segment", "recognise", "nearest", "hypotheses", "icp"}


def test_colour_regions_leave_separated_objects_as_euclidean_clusters(world):
    model, _, _, (capture, truth), _ = world
    euclidean = estimate(capture, model, segmentation="euclidean")
    regions = estimate(capture, model, segmentation="regions")
    assert match(regions, truth.masks) == match(euclidean, truth.masks)
    for a, b in zip(euclidean, regions, strict=True):
        for view, mask in a.cluster.masks.items():  # the same pixels, bar isolated voxels
            part = b.cluster.masks[view]
            assert not (part & ~mask).any() and part.sum() >= 0.995 * mask.sum()
    with pytest.raises(TexrelError, match="segmentation must be one of euclidean, regions"):
        estimate(capture, model, segmentation="lccp")


def test_an_empty_table_gives_no_detections(world):
    model, _, _, _, (capture, _) = world
    assert estimate(capture, model) == []


def test_bad_requests_are_clear_errors(world):
    model, _, _, (capture, _), _ = world
    with pytest.raises(TexrelError, match="model source"):
        estimate(capture, model, "cad")
    unposed = estimate(capture, model, "mesh", meshes={})  # recognised, nothing to align
    assert unposed and all(d.world_from_object is None and not d.verified for d in unposed)
    bare = Model(model.settings, model.classes, model.trees)
    with pytest.raises(TexrelError, match="no training references"):
        estimate(capture, bare)


def test_mesh_cloud_lies_on_the_mesh(world):
    _, models, _, _, _ = world
    cloud = mesh_cloud(models[1])  # the 80 x 60 x 40 mm block
    half = np.array([0.04, 0.03, 0.02])
    assert (np.abs(cloud.pts) <= half + 1e-9).all()
    # thinning averages the samples of a voxel: off a face only at the edges
    gap = (half - np.abs(cloud.pts)).min(axis=1)
    assert np.mean(gap < 1e-6) > 0.85 and gap.max() < 0.004
    # normals point outwards along the axis of the nearest face
    axis = np.argmin(half - np.abs(cloud.pts), axis=1)
    rows = np.arange(len(axis))
    along = cloud.normals[rows, axis] * np.sign(cloud.pts[rows, axis])
    assert np.mean(along > 0.99) > 0.85 and (along > 0).all()


def _box_cloud(bottom, top, n=2000, seed=0):
    """Points on the top face (at ``top``) and the sides (``bottom`` to ``top``)
    of a 4 cm box, world frame; a tenth of them on the top face."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-0.02, 0.02, (n, 2))
    z = np.where(np.arange(n) < n // 10, top, rng.uniform(bottom, top, n))
    pts = np.column_stack([xy, z])
    return Texlets(pts, np.tile([0.0, 0.0, 1.0], (n, 1)), np.full((n, 3), 0.5))


def test_height_error_compares_tops_of_objects_standing_on_the_table():
    from texrel.clouds import References

    # one training sample: the box's cloud in its own frame (top face at z = 0),
    # resting with its top 47 mm over the table
    sample = _box_cloud(-0.04, 0.0)
    rest = np.eye(4)
    rest[2, 3] = 0.047
    refs = References.build(np.zeros((1, 4)), [5], [rest], [sample])
    assert refs.tops == pytest.approx([0.047])
    standing = _box_cloud(0.009, 0.05)  # seen from the table clearance up
    assert height_error(standing, refs, 5) == pytest.approx(0.003)
    assert height_error(standing, refs, 6) is None  # no sample of that object
    assert height_error(standing, refs, None) is None
    lying_on_another = _box_cloud(0.03, 0.07)
    assert height_error(lying_on_another, refs, 5) is None


@pytest.mark.parametrize(
    "obj_id, confidence, novelty, height, known",
    [
        (5, UNKNOWN_CONFIDENCE, UNKNOWN_DISTANCE, UNKNOWN_HEIGHT, True),  # every limit reached
        (5, UNKNOWN_CONFIDENCE - 0.01, 1.0, 0.0, False),
        (5, 0.9, UNKNOWN_DISTANCE + 0.01, 0.0, False),
        (5, 0.9, 1.0, UNKNOWN_HEIGHT + 0.001, False),
        (5, 0.9, 1.0, None, True),  # no height to compare: not held against it
        (None, 0.9, 1.0, None, False),
    ],
)
def test_known_needs_every_open_set_check(obj_id, confidence, novelty, height, known):
    from texrel.pose import Detection

    det = Detection(obj_id, confidence, None, 0.0, 0.0, None, None, {}, False, novelty, height)
    assert det.known is known


def test_novelty_is_the_distance_to_the_recognised_objects_own_samples():
    # a signature next to object 2's sample but recognised as object 1 is as
    # novel as its distance to object 1's nearest sample, not to object 2's
    X = np.array([[1.0, 0.0, 0.0], [0.8, 0.2, 0.0], [0.0, 0.0, 1.0]])
    empty = np.empty((0, 3))
    refs = References.build(
        X, [1, 1, 2], np.tile(np.eye(4), (3, 1, 1)), [Texlets(empty, empty, empty)] * 3
    )
    x = np.array([0.1, 0.0, 0.9])
    assert refs.distance(x, 2) == pytest.approx(0.2)
    assert refs.distance(x, 1) == pytest.approx(1.8)  # 0.9 + 0.9 to either sample
    assert refs.distance(x, 3) == np.inf


def test_turn_hypotheses_and_their_fits_equal_a_loop_over_each_one():
    # the batched hypotheses against their definition, one hypothesis and one point
    # at a time: each resting orientation turned about the vertical in steps,
    # centred on the cluster's footprint, its top at the cluster's top
    rng = np.random.default_rng(3)
    unit = rng.normal(size=(300, 3))
    model = Texlets(
        rng.normal(size=(300, 3)) * 0.03,
        unit / np.linalg.norm(unit, axis=1)[:, None],
        rng.random((300, 3)),
    )
    scene = Texlets(model.pts[:200] * 1.1 + [0.1, 0.2, 0.05], model.normals[:200], model.rgb[:200])
    rests = Rotation.random(3, random_state=1).as_matrix()
    T = _turns(scene, model, rests)
    steps = round(360 / POSE_TURN_STEP)
    assert T.shape == (steps * len(rests), 4, 4)
    lo, hi = scene.pts.min(axis=0), scene.pts.max(axis=0)
    for h, Th in enumerate(T):
        turn = Rotation.from_euler("z", (h // len(rests)) * POSE_TURN_STEP, degrees=True)
        assert np.allclose(Th[:3, :3], turn.as_matrix() @ rests[h % len(rests)], atol=1e-12)
        posed = np.array([Th[:3, :3] @ q + Th[:3, 3] for q in model.pts])
        centre = (posed.min(axis=0) + posed.max(axis=0)) / 2
        assert np.allclose(centre[:2], (lo + hi)[:2] / 2, atol=1e-12)
        assert abs(posed[:, 2].max() - hi[2]) < 1e-12
    tree = cKDTree(model.pts)
    fits = _fits(tree, scene.pts, T)
    for h, Th in enumerate(T):
        local = np.array([Th[:3, :3].T @ (q - Th[:3, 3]) for q in scene.pts])
        assert fits[h] == np.mean(tree.query(local)[0] <= POSE_INLIER)


@pytest.mark.parametrize("tilt, ransac", [(0.0, 0), (55.0, 1)])
def test_ransac_poses_an_object_no_resting_turn_fits(world, monkeypatch, tilt, ransac):
    # the upper half (what cameras above see) of the duck's mesh cloud standing
    # as in a rest, turned by a multiple of the turn step, needs no RANSAC;
    # tilted 55 degrees about x no turn of a rest fits, and RANSAC's hypothesis
    # (counted through to Open3D) gives the pose, which ICP from the six
    # axis-up turns alone misses by 176 degrees
    _, models, infos, _, _ = world
    model = mesh_cloud(models[70], count=6000)
    calls = []

    def counted(*args):
        calls.append(1)
        return ransac_of(*args)

    ransac_of = texrel.registration._ransac
    monkeypatch.setattr(texrel.registration, "_ransac", counted)
    turn = Rotation.from_euler("z", 4 * POSE_TURN_STEP, degrees=True)
    T = np.eye(4)
    T[:3, :3] = (turn * Rotation.from_euler("x", tilt, degrees=True)).as_matrix()
    T[:3, 3] = [0.05, -0.02, 0.04]
    normals = model.normals @ T[:3, :3].T
    up = normals[:, 2] > 0.0
    scene = Texlets((model.pts @ T[:3, :3].T + T[:3, 3])[up], normals[up], model.rgb[up])
    pose, fit, _, _ = align(scene, model, np.eye(3)[None])
    e = pose_errors(pose, T, models[70].pts / 1000.0, infos[70])
    assert len(calls) == ransac
    assert e["re_sym"] <= 2.0 and e["te_sym"] <= 2.0, e
    assert fit > 0.95


def test_the_fine_round_takes_the_hypotheses_within_the_margin_of_the_best():
    cheap = np.array([0.50, 0.91, 0.80, 0.90, 0.89])
    assert _chosen(cheap, None, None) == [0, 1, 2, 3, 4]  # every one, in pool order
    assert _chosen(cheap, 0.05, None) == [1, 3, 4]  # best first
    assert _chosen(cheap, 0.05, 2) == [1, 3]
    assert _chosen(cheap, 0.0, None) == [1]


def test_each_models_best_is_told_by_colour_then_the_best_fitting_model_wins():
    pose = [np.eye(4) * k for k in range(5)]
    refined = [
        (0, (0.90, 0.1, pose[0])),
        (0, (0.89, 0.8, pose[1])),  # within POSE_TIE of its model's best: colour decides
        (1, (0.95, 0.0, pose[2])),
        (1, (0.80, 0.9, pose[3])),  # beyond the tie
        (2, (0.95, 0.5, pose[4])),  # as good as model 1's: the first model wins
    ]
    m, (fit, colour, T) = _winner(refined)
    assert (m, fit, colour) == (1, 0.95, 0.0) and T is pose[2]
    assert _winner(refined[:2])[1][2] is pose[1]


def _posed(models, obj_id, turn_steps=4, seed=0):
    """The upper half of an object's mesh cloud (what cameras above see),
    resting upright, turned about the vertical, with 1 mm noise."""
    model = mesh_cloud(models[obj_id], count=6000)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler(
        "z", turn_steps * POSE_TURN_STEP + 7.0, degrees=True
    ).as_matrix()
    T[:3, 3] = [0.05, -0.02, 0.04]
    normals = model.normals @ T[:3, :3].T
    up = normals[:, 2] > 0.0
    noise = np.random.default_rng(seed).normal(0.0, 0.001, (int(up.sum()), 3))
    pts = (model.pts @ T[:3, :3].T + T[:3, 3])[up] + noise
    return model, Texlets(pts, normals[up], model.rgb[up]), T


@pytest.mark.parametrize("obj_id", [1, 70])
def test_the_hypotheses_refined_include_the_full_searchs_choice(world, obj_id):
    # two models (the object's cloud and a copy missing a slab of it, as two
    # training samples differ) of an object at a known pose: the hypotheses
    # the default rule sends to the fine round include the one that refining
    # every hypothesis chooses, and both searches give the same, right pose
    # (the block's turns by 180 degrees fit alike: three hypotheses a model;
    # the duck's do not: one)
    _, models, infos, _, _ = world
    model, scene, truth = _posed(models, obj_id)
    partial = model.pts[:, 0] > model.pts[:, 0].min() + 0.01
    other = Texlets(model.pts[partial], model.normals[partial], model.rgb[partial])
    rests = np.eye(3)[None]
    targets = [(model, rests, True), (other, rests, False)]
    source = to_open3d(scene)
    pool, prepared = _starts(scene, source, targets, 0)
    moved, cheap = _first_round(source, pool, prepared)
    refined = [
        (m, _last_round(scene, source, targets[m][0], *prepared[m], T))
        for (m, _), T in zip(pool, moved, strict=True)
    ]
    full = _winner(refined)
    chosen = _chosen(cheap, POSE_REFINE_MARGIN, POSE_REFINE_MOST)
    assert len(chosen) < len(pool)  # some are left out
    assert any(refined[k][1] is full[1] for k in chosen)
    every = align_all(scene, targets, 0, None, None)
    default = align_all(scene, targets)
    assert every[0] == default[0] and np.allclose(every[1], default[1])
    e = pose_errors(default[1], truth, models[obj_id].pts / 1000.0, infos[obj_id])
    assert e["re_sym"] <= 2.0 and e["te_sym"] <= 2.0 and e["correct"], e

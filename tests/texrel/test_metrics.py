import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from texrel.metrics import add, adi, mssd, pose_errors, re, summarise, symmetry_transforms, te

# a ring of points every 10 degrees (radius 50 mm) at two heights: a 90-degree
# turn about z maps the set onto itself
_ANGLES = np.radians(np.arange(0, 360, 10))
RING = np.vstack(
    [
        np.column_stack([0.05 * np.cos(_ANGLES), 0.05 * np.sin(_ANGLES), np.full(36, h)])
        for h in (-0.02, 0.03)
    ]
)
CYLINDER = {"diameter": 110.0, "symmetries_continuous": [{"axis": [0, 0, 1], "offset": [0, 0, 0]}]}
PLAIN = {"diameter": 110.0}


def pose(R=None, t=(0, 0, 0)):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = np.eye(3) if R is None else R, t
    return T


def test_identity_gives_zero_errors():
    T = pose(Rotation.from_euler("xyz", [10, 20, 30], degrees=True).as_matrix(), (0.1, 0.2, 0.3))
    e = pose_errors(T, T, RING, PLAIN)
    for key in ("re", "te", "re_sym", "te_sym", "add", "adi", "mssd"):
        # arccos of the trace resolves angles near 0 to about 1e-5 degrees
        assert e[key] == pytest.approx(0.0, abs=1e-5), key
    assert e["correct"] and not e["symmetric"]


def test_pure_translation():
    shift = np.array([0.003, -0.004, 0.0])  # 5 mm
    e = pose_errors(pose(t=shift), pose(), RING, PLAIN)
    assert e["te"] == pytest.approx(5.0) and e["re"] == pytest.approx(0.0, abs=1e-6)
    assert e["add"] == pytest.approx(5.0) and e["mssd"] == pytest.approx(5.0)
    # ADD-S: each shifted point's nearest neighbour is at most 5 mm away
    assert 0.0 < e["adi"] <= 5.0 + 1e-9
    assert e["correct"]  # 5 mm < 0.1 x 110 mm


def test_a_turn_of_a_symmetric_object_costs_nothing_under_adds():
    turn = pose(Rotation.from_euler("z", 90, degrees=True).as_matrix())
    e = pose_errors(turn, pose(), RING, CYLINDER)
    assert e["adi"] == pytest.approx(0.0, abs=1e-9)
    # every point moves by the chord of a 90-degree turn at 50 mm
    assert e["add"] == pytest.approx(50.0 * np.sqrt(2.0))
    assert e["re"] == pytest.approx(90.0) and e["re_sym"] == pytest.approx(0.0, abs=0.6)
    assert e["mssd"] < 0.5  # the 315 sampled turns include 90 degrees to within 0.6
    assert e["symmetric"] and e["correct"]
    assert not pose_errors(turn, pose(), RING, PLAIN)["correct"]  # ADD counts without symmetry


def test_rotation_error_matches_the_angle_axis_angle():
    rng = np.random.default_rng(0)
    for _ in range(20):
        a, b = Rotation.random(2, random_state=rng.integers(1 << 31))
        expected = np.degrees((a * b.inv()).magnitude())
        assert re(a.as_matrix(), b.as_matrix()) == pytest.approx(expected, abs=1e-6)
    assert te([0, 0, 0], [0.001, 0, 0]) == pytest.approx(1.0)


def test_individual_errors_agree_with_brute_force():
    rng = np.random.default_rng(1)
    pts = rng.normal(scale=0.03, size=(200, 3))
    Te = pose(Rotation.random(random_state=2).as_matrix(), (0.01, 0, 0))
    Tg = pose(Rotation.random(random_state=3).as_matrix(), (0, 0.02, 0))
    pe = pts @ Te[:3, :3].T + Te[:3, 3]
    pg = pts @ Tg[:3, :3].T + Tg[:3, 3]
    dist = np.linalg.norm(pg[:, None] - pe[None], axis=2)
    assert add(Te, Tg, pts) == pytest.approx(np.linalg.norm(pe - pg, axis=1).mean() * 1000)
    assert adi(Te, Tg, pts) == pytest.approx(dist.min(axis=1).mean() * 1000)
    syms = symmetry_transforms(PLAIN)
    assert mssd(Te, Tg, pts, syms) == pytest.approx(np.linalg.norm(pe - pg, axis=1).max() * 1000)


def test_symmetry_transforms_follow_bop_toolkit():
    assert len(symmetry_transforms(PLAIN)) == 1
    steps = int(np.ceil(np.pi / 0.01))
    assert len(symmetry_transforms(CYLINDER)) == steps
    box = {"diameter": 1.0, "symmetries_discrete": [list(np.diag([-1.0, -1.0, 1.0, 1.0]).ravel())]}
    both = dict(box, **CYLINDER)
    assert len(symmetry_transforms(box)) == 2 and len(symmetry_transforms(both)) == 2 * steps
    for S in symmetry_transforms(both):
        assert np.allclose(S[:3, :3] @ S[:3, :3].T, np.eye(3)) and np.linalg.det(S[:3, :3]) > 0


def test_summary_counts_recall_and_medians():
    rows = [pose_errors(pose(t=(d, 0, 0)), pose(), RING, PLAIN) for d in (0.001, 0.002, 0.05)]
    s = summarise(rows)
    assert s["count"] == 3 and s["recall"] == pytest.approx(2 / 3)
    assert s["median_te"] == pytest.approx(2.0)
    assert summarise([]) == {"count": 0}


# ---------------------------------------------------------------- BOP 2019+ scores

K640 = np.array([[580.0, 0.0, 319.5], [0.0, 580.0, 239.5], [0.0, 0.0, 1.0]])


def _mesh(tm):
    from texrel.bop import MeshModel

    return MeshModel(tm.vertices, tm.vertex_normals, None, np.asarray(tm.faces))


def _camera():
    """A camera at the world origin looking along +z (camera frame = world frame)."""
    from texrel.camera import Camera

    return Camera("cam_a", K640, 640, 480, np.eye(4))


def _view(depth):
    from texrel.capture import View

    return View(_camera(), np.zeros((480, 640, 3), np.uint8), depth.astype(np.float32))


def test_ground_truth_as_the_estimate_scores_one():
    import trimesh

    from texrel.harness.pose_eval import bop_errors
    from texrel.metrics import bop_scores, model_depth

    box = _mesh(trimesh.creation.box((100.0, 80.0, 60.0)))
    info = {"diameter": float(np.linalg.norm([100, 80, 60]))}
    T = pose(Rotation.from_euler("xyz", [20, 30, 40], degrees=True).as_matrix(), (0, 0, 0.6))
    view = _view(model_depth(box, _camera(), T))  # the test depth: the object alone
    errors = bop_errors(T, T, box, info, view)
    assert errors["mssd"] == 0 and errors["mspd"] == 0 and errors["vsd"] == [0.0] * 10
    assert bop_scores([errors], 640) == {"ar": 1.0, "ar_vsd": 1.0, "ar_mssd": 1.0, "ar_mspd": 1.0}
    assert summarise([pose_errors(T, T, box.pts / 1000.0, info)])["recall"] == 1.0
    # a missed instance is a miss at every threshold: half the instances, half the recall
    assert bop_scores([errors, None], 640)["ar"] == 0.5


def test_a_pose_turned_half_round_about_a_non_symmetry_axis_scores_zero_on_mssd():
    import trimesh

    from texrel.metrics import bop_scores

    box = trimesh.creation.box((100.0, 80.0, 60.0))
    pts = box.vertices / 1000.0
    flipped = pose(Rotation.from_euler("x", 180, degrees=True).as_matrix())
    d = float(np.linalg.norm([100, 80, 60]))
    error = mssd(flipped, np.eye(4), pts, symmetry_transforms({"diameter": d}))
    # a corner (x, y, z) goes to (x, -y, -z): 2 sqrt(y² + z²) = sqrt(80² + 60²) = 100 mm
    assert error == pytest.approx(100.0)
    scores = bop_scores([{"mssd": error, "mspd": 0.0, "vsd": [0.0] * 10, "diameter": d}], 640)
    assert scores["ar_mssd"] == 0.0  # 100 mm is above 0.5 d = 70.7 mm


def test_mssd_mspd_vsd_of_a_cube_moved_away_along_the_axis_match_closed_forms():
    """A 400 mm cube whose front face fills the image, 250 mm in front of
    the camera, estimated 30 mm too far: every point moves 30 mm (MSSD), a
    vertex at (x, y, z) moves f·|(x, y)|·(1/z − 1/(z + 30)) px (MSPD), and a
    pixel whose ray makes r = sqrt(1 + x'² + y'²) with the axis sees its
    distance change by 30·r mm (VSD, test depth = the true surface)."""
    import trimesh

    from texrel.metrics import model_depth, mspd, vsd

    cube = _mesh(trimesh.creation.box((400.0, 400.0, 400.0)))
    d = 400.0 * np.sqrt(3)
    T_gt = pose(t=(0.0, 0.0, 0.45))  # centre 450 mm: the front face at 250 mm
    T_est = T_gt @ pose(t=(0.0, 0.0, 0.03))
    cube_syms = symmetry_transforms({"diameter": d})
    assert mssd(T_est, T_gt, cube.pts / 1000.0, cube_syms) == pytest.approx(30.0)
    v = cube.pts + np.array([0.0, 0.0, 450.0])  # the vertices in the camera frame, mm
    expected = (580.0 * np.hypot(v[:, 0], v[:, 1]) * (1 / v[:, 2] - 1 / (v[:, 2] + 30.0))).max()
    assert mspd(T_est, T_gt, cube.pts / 1000.0, cube_syms, K640) == pytest.approx(expected)
    d_gt = model_depth(cube, _camera(), T_gt)
    d_est = model_depth(cube, _camera(), T_est)
    assert np.allclose(d_gt, 0.25, atol=1e-6) and np.allclose(d_est, 0.28, atol=1e-6)
    u, w = np.meshgrid(np.arange(640), np.arange(480))
    r = np.sqrt(1 + ((u - 319.5) / 580.0) ** 2 + ((w - 239.5) / 580.0) ** 2)
    taus = np.arange(1, 11) * 0.05
    want = [np.mean(30.0 * r / d >= tau) for tau in taus]
    assert 0 < want[0] < 1 and want[1] == 0  # τ = 0.05 d splits the image, 0.1 d does not
    got = vsd(d_est, d_gt, d_gt, _camera(), d, taus)
    assert np.allclose(got, want, atol=2e-3)
    # nothing of the estimate where the truth is: every visible pixel is wrong
    far = model_depth(cube, _camera(), T_gt @ pose(t=(5.0, 0.0, 0.0)))
    assert np.all(vsd(far, d_gt, d_gt, _camera(), d, taus) == 1.0)


def test_a_cylinder_turned_about_its_axis_scores_perfectly():
    """Its continuous symmetry, sampled every 2π / ceil(π / 0.01) rad, leaves at
    most the chord 2 r sin(π / (2 · 315)) = 0.30 mm for r = 30 mm."""
    import trimesh

    from texrel.metrics import bop_scores, mspd

    info = {"diameter": 92.2, "symmetries_continuous": [{"axis": [0, 0, 1], "offset": [0, 0, 0]}]}
    pts = trimesh.creation.cylinder(30.0, 70.0, sections=64).vertices / 1000.0
    syms = symmetry_transforms(info)
    T_gt = pose(t=(0.0, 0.0, 0.6))
    T_est = T_gt @ pose(Rotation.from_euler("z", 37, degrees=True).as_matrix())
    chord = 2 * 30.0 * np.sin(np.pi / (2 * 315))
    error = mssd(T_est, T_gt, pts, syms)
    assert error <= chord + 1e-9
    assert mssd(T_est, T_gt, pts, symmetry_transforms({"diameter": 92.2})) > 10  # without it
    px = mspd(T_est, T_gt, pts, syms, K640)
    assert px <= 580.0 * chord / (600.0 - 35.0)  # the chord seen at the nearest cap
    scores = bop_scores([{"mssd": error, "mspd": px, "vsd": [0.0] * 10, "diameter": 92.2}], 640)
    assert scores["ar_mssd"] == 1.0 and scores["ar_mspd"] == 1.0


def test_symmetries_with_translations_are_read_in_metres():
    # bop_toolkit misc.get_symmetry_transformations: a discrete symmetry's t
    # is in mm; a continuous one turns about an axis through `offset` (mm),
    # t = offset - R @ offset
    flip = np.diag([-1.0, -1.0, 1.0, 1.0])
    flip[:3, 3] = [20.0, 0.0, 0.0]  # a half turn about the vertical line x = 10 mm
    syms = symmetry_transforms({"diameter": 100.0, "symmetries_discrete": [flip.ravel().tolist()]})
    assert len(syms) == 2 and np.array_equal(syms[0], np.eye(4))
    np.testing.assert_allclose(syms[1][:3, 3], [0.02, 0.0, 0.0])
    np.testing.assert_allclose(syms[1][:3, :3], np.diag([-1.0, -1.0, 1.0]))
    about = {
        "diameter": 100.0,
        "symmetries_continuous": [{"axis": [0.0, 0.0, 2.0], "offset": [10.0, 5.0, 0.0]}],
    }
    on_axis = np.array([0.010, 0.005, 0.03, 1.0])  # a point on the axis stays put
    off_axis = np.array([0.030, 0.005, 0.0, 1.0])  # 20 mm from it keeps that distance
    turns = symmetry_transforms(about, step=np.pi / 4)  # ceil(pi / step) = 4 turns
    assert len(turns) == 4
    for k, S in enumerate(turns):
        R = Rotation.from_rotvec([0.0, 0.0, np.pi / 2 * k]).as_matrix()
        np.testing.assert_allclose(S[:3, :3], R, atol=1e-12)  # the axis taken as unit
        np.testing.assert_allclose(S @ on_axis, on_axis, atol=1e-12)
        moved = S @ off_axis
        assert np.hypot(moved[0] - 0.010, moved[1] - 0.005) == pytest.approx(0.020)
    # without an offset the axis passes through the model's origin
    plain = symmetry_transforms({"diameter": 100.0, "symmetries_continuous": [{"axis": [0, 0, 1]}]})
    assert all(np.allclose(S[:3, 3], 0.0) for S in plain)


def test_bop_thresholds_are_strict_and_mspd_scales_with_the_width():
    from texrel.defaults import BOP_FRACTIONS, BOP_MSPD_PIXELS
    from texrel.metrics import bop_scores

    # bop_toolkit score.py counts an error as correct when e < threshold
    d = 100.0
    at = {"mssd": 0.05 * d, "mspd": 5.0, "vsd": [0.05] * 10, "diameter": d}
    s = bop_scores([at], 640)
    assert s["ar_mssd"] == pytest.approx(9 / 10)  # not below the 0.05 d threshold
    assert s["ar_mspd"] == pytest.approx(9 / 10)  # not below the 5 px threshold
    assert s["ar_vsd"] == pytest.approx(9 / 10)
    assert s["ar"] == pytest.approx(0.9)
    # an image twice as wide doubles the pixel thresholds (5, 10, ..., 50 px
    # at 640): 8 px beats 10..50 (9 of 10) at 640 px and 10..100 at 1280 px
    px = {"mssd": 0.0, "mspd": 8.0, "vsd": [0.0] * 10, "diameter": d}
    assert bop_scores([px], 640)["ar_mspd"] == pytest.approx(9 / 10)
    assert bop_scores([px], 1280)["ar_mspd"] == 1.0
    assert len(BOP_FRACTIONS) == len(BOP_MSPD_PIXELS) == 10
    # no instances: no figures
    assert bop_scores([], 640) == {"ar": None, "ar_vsd": None, "ar_mssd": None, "ar_mspd": None}
    # an instance without a pose misses everywhere, whatever comes after it
    assert bop_scores([None, px], 1280) == {
        "ar": pytest.approx(0.5),
        "ar_vsd": 0.5,
        "ar_mssd": 0.5,
        "ar_mspd": 0.5,
    }


def _strip(*depths):
    """(1, n) depth images seen by a camera whose rays are all along its
    axis to double precision (f = 1e12 px), so distance = depth."""
    from texrel.camera import Camera

    n = len(depths[0])
    K = np.array([[1e12, 0, 0], [0, 1e12, 0], [0, 0, 1]])
    rows = [np.array([d], np.float64) for d in depths]
    return (*rows, Camera("strip", K, n, 1, np.eye(4)))


def test_vsd_follows_bop_toolkit_on_pixels_worked_by_hand():
    # bop_toolkit pose_error.vsd (BOP 2019): a model pixel is visible where it
    # lies at most delta behind the test surface or where the test image has
    # no depth; the error is the share of the union of both visible masks
    # that is outside their intersection or misaligned by tau or more
    from texrel.metrics import vsd

    nan, d = np.nan, 100.0
    # one pixel, both poses on the test surface: no error at any tau
    est, gt, test, cam = _strip([0.5], [0.5], [0.5])
    assert vsd(est, gt, test, cam, d).tolist() == [0.0] * 10
    # the test image without depth there: still visible
    est, gt, test, cam = _strip([0.5], [0.5], [nan])
    assert vsd(est, gt, test, cam, d).tolist() == [0.0] * 10
    # the model exactly delta behind the test surface is visible, further is not
    gt_mm, test_mm = 0.515 * 1000.0, 0.5 * 1000.0
    delta = gt_mm - test_mm
    est, gt, test, cam = _strip([0.515], [0.515], [0.5])
    assert vsd(est, gt, test, cam, d, delta=delta).tolist() == [0.0] * 10
    assert vsd(est, gt, test, cam, d, delta=np.nextafter(delta, 0.0)).tolist() == [1.0] * 10
    # the truth on two pixels, the estimate on one of them: half the union
    est, gt, test, cam = _strip([nan, 0.5], [0.5, 0.5], [nan, nan])
    assert vsd(est, gt, test, cam, d).tolist() == [0.5] * 10
    # a misalignment of exactly tau counts as an error (step cost: e >= tau)
    est, gt, test, cam = _strip([0.505], [0.5], [nan])
    tau = abs(0.505 * 1000.0 - 0.5 * 1000.0) / d
    assert vsd(est, gt, test, cam, d, taus=(tau, np.nextafter(tau, 1.0))).tolist() == [1.0, 0.0]
    # nothing visible in either pose: the worst error
    est, gt, test, cam = _strip([nan], [nan], [0.5])
    assert vsd(est, gt, test, cam, d).tolist() == [1.0] * 10


def test_pose_errors_of_a_symmetric_object_take_its_nearest_symmetry():
    # a box symmetric under a half turn about the vertical line x = 10 mm
    # (bop_toolkit: t in mm): the estimate at that symmetry of the truth is
    # right, its rotation and translation errors 0 under the symmetry, not
    # 180 degrees and 20 mm
    flip = np.diag([-1.0, -1.0, 1.0, 1.0])
    flip[:3, 3] = [20.0, 0.0, 0.0]
    info = {"diameter": 100.0, "symmetries_discrete": [flip.ravel().tolist()]}
    pts = np.array([[x, y, z] for x in (-0.02, 0.04) for y in (-0.01, 0.01) for z in (0.0, 0.02)])
    S = np.diag([-1.0, -1.0, 1.0, 1.0])
    S[:3, 3] = [0.02, 0.0, 0.0]
    T_gt = pose(Rotation.from_euler("z", 30, degrees=True).as_matrix(), (0.1, 0.2, 0.0))
    e = pose_errors(T_gt @ S, T_gt, pts, info)
    assert e["symmetric"] is True and e["correct"] is True
    assert e["re"] == pytest.approx(180.0) and e["te"] == pytest.approx(20.0)
    assert e["re_sym"] == pytest.approx(0.0, abs=1e-5)
    assert e["te_sym"] == pytest.approx(0.0, abs=1e-9)
    assert e["adi"] == pytest.approx(0.0, abs=1e-9) and e["add"] > 10.0
    # the same estimate of an object without that symmetry is wrong
    plain = pose_errors(T_gt @ S, T_gt, pts, {"diameter": 100.0})
    assert plain["symmetric"] is False and plain["correct"] is False


def test_rotation_error_of_equal_and_half_turned_rotations_is_0_and_180():
    # closed form arccos((tr R - 1) / 2): tr = 3 for R_est = R_gt, -1 for a half
    # turn; rounding puts the cosine just past +-1, which must read as 0 and 180
    for k in range(20):
        R = Rotation.random(random_state=k).as_matrix()
        axis = Rotation.random(random_state=100 + k).apply([1.0, 0.0, 0.0])
        half = Rotation.from_rotvec(np.pi * axis).as_matrix()
        assert re(R, R) == pytest.approx(0.0, abs=1e-5)
        assert re(half @ R, R) == pytest.approx(180.0, abs=1e-5)


def test_a_pose_exactly_at_the_recall_threshold_is_not_correct():
    # pose_errors' "ADD(-S) < 0.1 d" (bop_toolkit pose_matching.match_poses:
    # an error below the threshold); binary fractions keep ADD exact
    from texrel.defaults import RECALL_FRACTION

    pts = np.array([[0.0, 0.0, 0.0], [0.0625, 0.0, 0.0], [0.0, 0.0625, 0.03125]])
    info = {"diameter": 156.25}
    assert RECALL_FRACTION * info["diameter"] == 15.625
    at = pose_errors(pose(t=(0.015625, 0.0, 0.0)), pose(), pts, info)
    # a pure translation moves every point by |t| = 15.625 mm
    assert at["add"] == 15.625 and at["correct"] is False
    below = pose_errors(pose(t=(0.015, 0.0, 0.0)), pose(), pts, info)
    assert below["add"] == pytest.approx(15.0) and below["correct"] is True


def test_summary_p95_is_the_linearly_interpolated_95th_percentile():
    # the 95th percentile of 0, 1, ..., 20 by linear interpolation: rank 0.95 * 20 = 19
    keys = ("re", "te", "re_sym", "te_sym", "add", "adi", "mssd")
    rows = [dict({key: float(v) for key in keys}, correct=v < 10) for v in range(21)]
    s = summarise(rows)
    for key in keys:
        assert s[f"p95_{key}"] == pytest.approx(19.0), key
        assert s[f"median_{key}"] == pytest.approx(10.0), key
    assert s["recall"] == pytest.approx(10 / 21)


def test_vsd_counts_any_surface_however_near_the_camera():
    # bop_toolkit visibility.py (bop19): a model pixel is a surface where its
    # distance is > 0, and the estimate is also visible wherever the truth is
    # visible and the estimate has a surface; here surfaces 0.5 and 0.8 mm away
    from texrel.metrics import vsd

    nan, d = np.nan, 100.0
    est, gt, test, cam = _strip([0.0005], [0.0005], [nan])
    assert vsd(est, gt, test, cam, d).tolist() == [0.0] * 10
    # the estimate 0.3 mm behind the test surface, beyond delta = 0.1 mm: visible
    # only through the truth; aligned to 0.3 mm / d = 0.003 < every tau
    est, gt, test, cam = _strip([0.0008], [0.0005], [0.0005])
    assert vsd(est, gt, test, cam, d, delta=0.1).tolist() == [0.0] * 10


def test_symmetries_given_as_integers_in_the_json_are_read():
    # models_info.json often holds discrete symmetries as integers (bop_toolkit
    # misc.get_symmetry_transformations: t in mm)
    flat = [-1, 0, 0, 20, 0, -1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]
    syms = symmetry_transforms({"diameter": 100.0, "symmetries_discrete": [flat]})
    assert len(syms) == 2 and syms[1].dtype == np.float64
    np.testing.assert_allclose(syms[1][:3, :3], np.diag([-1.0, -1.0, 1.0]))
    np.testing.assert_allclose(syms[1][:3, 3], [0.02, 0.0, 0.0])


def test_a_continuous_symmetry_without_an_offset_turns_about_the_origin():
    # bop_toolkit: t = offset - R @ offset, 0 for an axis through the origin,
    # whatever its direction (a symmetry about x leaves the origin in place)
    info = {"diameter": 100.0, "symmetries_continuous": [{"axis": [1, 0, 0]}]}
    syms = symmetry_transforms(info, step=np.pi / 4)
    assert len(syms) == 4
    for k, S in enumerate(syms):
        R = Rotation.from_rotvec([np.pi / 2 * k, 0.0, 0.0]).as_matrix()
        np.testing.assert_allclose(S[:3, :3], R, atol=1e-12)
        np.testing.assert_allclose(S[:3, 3], 0.0, atol=1e-15)

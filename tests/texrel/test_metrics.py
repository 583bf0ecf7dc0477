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

    from texrel.metrics import bop_scores, model_depth
    from texrel.pose_eval import bop_errors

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

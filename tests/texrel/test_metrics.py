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

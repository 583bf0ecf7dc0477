from pathlib import Path

import numpy as np
import pytest
import trimesh
from shapely.geometry import Polygon

from sim import defaults as D
from sim.cell import workspace
from sim.config import load_cell
from sim.objects import ObjectSpec, build_mesh, load_objects
from sim.placement.geometry import polygon_distance, surface_distance
from sim.placement.layouts import place_object, place_table
from sim.placement.physics import Placer, random_rotation
from texrel.camera import as_pose, transform_points
from texrel.errors import TexrelError

ROOT = Path(__file__).parents[2]
BOX = ObjectSpec(1, "box", "box", (("x", 80.0), ("y", 60.0), ("z", 40.0)))
SPHERE = ObjectSpec(2, "ball", "sphere", (("radius", 30.0),))
# a wedge has no Bullet primitive: it exercises the convex-hull collision path
HULL_BOX = ObjectSpec(3, "hull box", "wedge", (("x", 80.0), ("y", 60.0), ("z", 50.0)))


@pytest.fixture(scope="module")
def placer():
    with Placer() as p:
        yield p


@pytest.fixture(scope="module")
def ws():
    return workspace(load_cell(ROOT / "scenes" / "workcell.toml"))


@pytest.fixture(scope="module")
def objects100():
    return load_objects(ROOT / "scenes" / "objects100.toml")


def test_random_rotations_are_rotations_and_uniform():
    rng = np.random.default_rng(0)
    Rs = np.array([random_rotation(rng) for _ in range(4000)])
    assert np.allclose(np.einsum("nji,njk->nik", Rs, Rs), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(Rs), 1.0)
    # uniform on SO(3): each rotated axis is uniform on the sphere (mean 0, E[z²] = 1/3)
    z = Rs[:, :, 2]
    assert np.abs(z.mean(axis=0)).max() < 0.05
    assert np.allclose((z**2).mean(axis=0), 1 / 3, atol=0.03)


def test_a_dropped_box_rests_on_a_face_at_half_its_height(placer):
    rng = np.random.default_rng(1)
    half = np.array([40.0, 30.0, 20.0]) * 1e-3
    faces = set()
    for _ in range(12):
        rest = placer.settle(BOX, random_rotation(rng))
        assert rest.settled
        R, t = rest.world_from_object[:3, :3], rest.world_from_object[:3, 3]
        up = np.abs(R[2])  # |z component| of each box axis in the world
        axis = int(np.argmax(up))
        assert up[axis] > np.cos(np.radians(1.0))  # that axis is vertical: a face is down
        assert t[2] == pytest.approx(half[axis], abs=1e-3)
        faces.add(axis)
    assert len(faces) >= 2  # random drops do not always land the same way


def test_a_sphere_rests_at_its_radius(placer):
    rng = np.random.default_rng(2)
    for _ in range(3):
        rest = placer.settle(SPHERE, random_rotation(rng))
        assert rest.settled and rest.world_from_object[2, 3] == pytest.approx(0.030, abs=1e-3)


def test_free_fall_follows_half_g_t_squared(placer):
    height = 0.5
    rest = placer.settle(SPHERE, np.eye(3), drop_height=height, record=True)
    t, z = rest.trajectory.T
    z0 = height + 0.030
    falling = t < np.sqrt(2 * (height - 0.01) / D.GRAVITY)
    assert falling.sum() > 50
    exact = z0 - 0.5 * D.GRAVITY * t[falling] ** 2
    # Bullet's semi-implicit Euler lags the closed form by g·dt·t/2, no more
    bound = 0.5 * D.GRAVITY * D.TIME_STEP * t[falling] + 1e-6
    assert np.all(np.abs(z[falling] - exact) <= bound)
    assert np.abs(z[falling] - exact).max() / (z0 - z[falling].min()) < 0.02
    # and it ends at rest on the table
    assert rest.settled and z[-1] == pytest.approx(0.030, abs=1e-3)


def test_hull_shapes_neither_hover_nor_sink(placer):
    rng = np.random.default_rng(3)
    mesh = build_mesh(HULL_BOX)
    for _ in range(5):
        rest = placer.settle(HULL_BOX, random_rotation(rng))
        low = transform_points(rest.world_from_object, mesh.vertices * 1e-3)[:, 2].min()
        assert rest.settled and abs(low) < 1e-3


def test_every_object_rests_inside_the_workspace_on_the_table(placer, ws, objects100):
    rng = np.random.default_rng(4)
    for obj in objects100.objects:
        pose, rest = place_object(placer, obj, ws, rng)
        as_pose(pose)
        pts = transform_points(pose, build_mesh(obj).vertices * 1e-3)
        assert rest.settled, obj.name
        assert -1e-3 <= pts[:, 2].min() <= 1e-3, (obj.name, pts[:, 2].min())
        assert ws.contains(pts[:, :2]).all(), obj.name


def test_tables_keep_objects_apart(placer, ws, objects100):
    rng = np.random.default_rng(5)
    for _ in range(5):
        ids = rng.choice(len(objects100.objects), size=6, replace=False)
        specs = [objects100.objects[i] for i in ids]
        poses, _ = place_table(placer, specs, ws, rng, gap=0.02)
        clouds = []
        for spec, pose in zip(specs, poses, strict=True):
            mesh = build_mesh(spec)
            clouds.append(transform_points(pose, mesh.vertices * 1e-3))
            assert ws.contains(clouds[-1][:, :2]).all()
        for i in range(6):
            for j in range(i + 1, 6):
                gap = Polygon(clouds[i][:, :2]).convex_hull.distance(
                    Polygon(clouds[j][:, :2]).convex_hull
                )
                assert gap >= 0.02 - 1e-9


def test_placement_is_deterministic(ws, objects100):
    specs = list(objects100.objects[10:14])
    with Placer() as a, Placer() as b:
        b.settle(BOX, np.eye(3))  # a different history must not matter
        pa, _ = place_table(a, specs, ws, np.random.default_rng(42))
        pb, _ = place_table(b, specs, ws, np.random.default_rng(42))
        pc, _ = place_table(b, specs, ws, np.random.default_rng(43))
    for x, y in zip(pa, pb, strict=True):
        assert np.abs(x - y).max() < 1e-9
    assert not all(np.allclose(x, y) for x, y in zip(pa, pc, strict=True))


def test_an_impossible_table_is_a_clear_error(placer, ws, objects100):
    crate = next(o for o in objects100.objects if o.name == "warm pink crate")
    with pytest.raises(TexrelError, match=r"cannot place objects .*warm pink crate.* gap of 20 mm"):
        # twenty 200 x 150 mm crates cover more than the whole workspace
        place_table(placer, [crate] * 20, ws, np.random.default_rng(6))


def test_polygon_distance_matches_shapely():
    rng = np.random.default_rng(7)
    for _ in range(200):
        a = rng.normal(size=(8, 2)) * rng.uniform(0.1, 1)
        b = rng.normal(size=(8, 2)) * rng.uniform(0.1, 1) + rng.uniform(-3, 3, 2)
        pa, pb = Polygon(a).convex_hull, Polygon(b).convex_hull
        A = np.array(pa.exterior.coords)[:-1]
        B = np.array(pb.exterior.coords)[:-1]
        assert polygon_distance(A, B) == pytest.approx(pa.distance(pb), abs=1e-9)


@pytest.mark.parametrize(
    "shift, expected",
    [
        ((0.0825, 0.01, 0.0), 0.0025),  # faces 2.5 mm apart
        ((0.083, 0.064, 0.0), 0.005),  # vertical edges 3 mm and 4 mm off: 5 mm
        ((0.07, 0.0, 0.0), 0.0),  # crossing
    ],
)
def test_surface_distance_of_two_boxes_is_the_closed_form(shift, expected):
    # two 80 x 60 x 40 mm boxes side by side: the measured distance is at
    # least the true one and at most one subdivision edge more
    moved = np.eye(4)
    moved[:3, 3] = shift
    d = surface_distance(BOX, np.eye(4), BOX, moved)
    assert expected - 1e-6 <= d <= expected + D.CONTACT_EDGE


def test_a_box_dropped_on_a_box_rests_on_its_top(placer):
    small = ObjectSpec(4, "small box", "box", (("x", 40.0), ("y", 30.0), ("z", 20.0)))
    bottom, top = placer.pile([BOX, small], [np.eye(3), np.eye(3)], np.zeros((2, 2)))
    assert bottom.settled and top.settled
    # closed form: the bottom box on the table at half its height, the small
    # one centred on its top face at 40 mm plus half its own height
    assert bottom.world_from_object[2, 3] == pytest.approx(0.020, abs=1e-3)
    assert top.world_from_object[2, 3] == pytest.approx(0.040 + 0.010, abs=1e-3)
    assert top.contact_gap == pytest.approx(0.040, abs=1e-3)
    assert np.allclose(top.world_from_object[:2, 3], bottom.world_from_object[:2, 3], atol=1e-3)
    for rest in (bottom, top):  # upright, not turned
        assert np.allclose(rest.world_from_object[:3, :3], np.eye(3), atol=1e-2)
    # the pile's footprint (the bottom box's) is centred at the origin
    assert np.allclose(bottom.world_from_object[:2, 3], 0.0, atol=1e-6)


def _nearest(a: trimesh.Trimesh, b: trimesh.Trimesh) -> float:
    """Least distance between two meshes from each one's vertices and 3000
    points drawn on it to the other (trimesh's closest points)."""
    out = []
    for p, q in ((a, b), (b, a)):
        pts = np.vstack([p.vertices, trimesh.sample.sample_surface(p, 3000, seed=0)[0]])
        out.append(trimesh.proximity.closest_point(q, pts)[1].min())
    return float(min(out))


def test_pile_tables_rest_objects_on_each_other(placer, ws, objects100):
    rng = np.random.default_rng(8)
    for _ in range(2):
        ids = rng.choice(len(objects100.objects), size=3, replace=False)
        specs = [objects100.objects[i] for i in ids]
        poses, rests = place_table(placer, specs, ws, rng, layout="pile")
        assert all(r.settled for r in rests)
        meshes = []
        for spec, pose in zip(specs, poses, strict=True):
            mesh = build_mesh(spec).copy().apply_scale(1e-3).apply_transform(pose)
            assert ws.contains(mesh.vertices[:, :2]).all(), spec.name
            assert mesh.vertices[:, 2].min() > -1e-3, spec.name  # nothing sinks into the table
            meshes.append(mesh)
        low = [m.vertices[:, 2].min() for m in meshes]
        up = [k for k, z in enumerate(low) if z > D.PILE_LIFT]
        assert up, low
        for k in up:  # what is up rests on another object's surface
            near = min(_nearest(meshes[k], meshes[j]) for j in range(3) if j != k)
            assert near <= D.PILE_CONTACT, (specs[k].name, near)
    again, _ = place_table(placer, specs, ws, np.random.default_rng(8), layout="pile")
    first, _ = place_table(placer, specs, ws, np.random.default_rng(8), layout="pile")
    assert all(np.abs(a - b).max() < 1e-9 for a, b in zip(again, first, strict=True))

import itertools
import math
from collections import defaultdict
from pathlib import Path

import colour
import numpy as np
import pytest
import trimesh

from sim.objects import (
    PARTS,
    ObjectSet,
    build_mesh,
    diameter,
    export_models,
    load_objects,
    object_info,
    part_labels,
    surface_colour,
)
from sim.shapes import build_shape
from sim.textures import hex_to_rgb
from texrel.bop import model_path, read_model_ply
from texrel.errors import ConfigError
from texrel.harness.cues import cue_keys

OBJECTS = Path(__file__).parents[2] / "scenes" / "objects100.toml"


@pytest.fixture(scope="module")
def objects100():
    return load_objects(OBJECTS)


def shape_key(obj):
    return (obj.family, obj.dims, obj.mesh_ref, obj.scale)


def appearance_key(obj):
    tex = obj.texture
    return obj.colour, obj.part_colours, tex and (tex.pattern, tex.colour, tex.period, tex.image)


def test_every_object_builds_a_valid_mesh(objects100):
    assert len(objects100.objects) == 100
    assert [o.id for o in objects100.objects] == list(range(1, 101))
    for obj in objects100.objects:
        mesh = build_mesh(obj)
        assert len(mesh.faces) >= 4 and np.all(np.isfinite(mesh.vertices))
        assert np.allclose(mesh.bounds.mean(axis=0), 0.0, atol=1e-6)
        if obj.watertight:
            assert mesh.is_watertight and mesh.volume > 0, obj.name
        assert 30.0 <= mesh.extents.max() <= 250.0, (obj.name, mesh.extents)


def test_the_set_is_hard_in_the_papers_ways(objects100):
    objs = objects100.objects
    by_shape, by_colour = defaultdict(list), defaultdict(list)
    for o in objs:
        by_shape[shape_key(o)].append(o)
        if o.texture is None:
            by_colour[o.colour].append(o)
    same_shape = [g for g in by_shape.values() if len({o.colour for o in g}) >= 2]
    same_colour = [g for g in by_colour.values() if len({shape_key(o) for o in g}) >= 2]
    assert len(same_shape) >= 10
    assert len(same_colour) >= 5
    # each cue alone can at best tell apart its distinct values: at least the
    # paper's shape-only and colour-only accuracies (81 %, 74 %, §IV-C)
    assert len(by_shape) / len(objs) >= 0.81
    assert len({appearance_key(o) for o in objs}) / len(objs) >= 0.74

    # close colours within a same-shape group: CIEDE2000 below 10
    def lab(hex_colour):
        return colour.XYZ_to_Lab(colour.sRGB_to_XYZ(hex_to_rgb(hex_colour)))

    close = [
        (a.name, b.name)
        for g in same_shape
        for a, b in itertools.combinations(g, 2)
        if colour.delta_E(lab(a.colour), lab(b.colour), method="CIE 2000") < 10
    ]
    assert close, "no same-shape pair with close colours"

    # shapes of one colour and family that differ by a few millimetres only
    def few_mm(a, b):
        if a.family != b.family or a.family == "mesh":
            return False
        diffs = [abs(x[1] - y[1]) for x, y in zip(a.dims, b.dims, strict=True)]
        return 0 < max(diffs) <= 5

    near = [
        (a.name, b.name)
        for g in same_colour
        for a, b in itertools.combinations(g, 2)
        if few_mm(a, b)
    ]
    assert len(near) >= 3

    assert sum(o.texture is not None for o in objs) >= 20
    meshes = [o for o in objs if o.family == "mesh"]
    assert len(meshes) >= 10 and all(o.mesh_ref.startswith("pybullet_data:") for o in meshes)
    for o in meshes:  # random_urdfs 500-999 are held out for evaluation
        if "random_urdfs/" in o.mesh_ref:
            assert int(o.mesh_ref.split("random_urdfs/")[1].split("/")[0]) < 500
    families = {o.family for o in objs}
    assert families >= {
        "box",
        "open_box",
        "cylinder",
        "tube",
        "cone",
        "sphere",
        "capsule",
        "torus",
        "prism",
        "l_profile",
        "t_profile",
        "u_profile",
        "gear",
        "star",
        "wedge",
    }


@pytest.mark.parametrize(
    "family, dims, volume",
    [
        ("box", dict(x=80, y=60, z=40), 80 * 60 * 40),
        ("open_box", dict(x=120, y=90, z=50, wall=5), 120 * 90 * 50 - 110 * 80 * 45),
        ("cylinder", dict(radius=25, height=90), math.pi * 25**2 * 90),
        ("tube", dict(outer_radius=30, inner_radius=24, height=70), math.pi * (30**2 - 24**2) * 70),
        ("cone", dict(radius=30, height=70), math.pi * 30**2 * 70 / 3),
        ("sphere", dict(radius=30), 4 / 3 * math.pi * 30**3),
        ("capsule", dict(radius=15, length=60), math.pi * 15**2 * 60 + 4 / 3 * math.pi * 15**3),
        ("torus", dict(major_radius=40, minor_radius=12), 2 * math.pi**2 * 40 * 12**2),
        ("prism", dict(sides=6, radius=30, height=25), 3 * 30**2 * math.sin(math.pi / 3) * 25),
        ("l_profile", dict(width=60, height=40, thickness=8, length=120), (60 + 32) * 8 * 120),
        ("t_profile", dict(width=60, height=50, thickness=8, length=100), (60 + 42) * 8 * 100),
        ("u_profile", dict(width=70, height=40, thickness=6, length=110), (70 + 2 * 34) * 6 * 110),
        (
            "star",
            dict(points=5, outer_radius=45, inner_radius=20, thickness=20),
            5 * 45 * 20 * math.sin(math.pi / 5) * 20,
        ),
        ("wedge", dict(x=80, y=60, z=50), 80 * 60 * 50 / 2),
    ],
)
def test_families_match_closed_form_volumes(family, dims, volume):
    mesh = build_shape(family, dims)
    assert mesh.is_watertight
    # tessellated round shapes fall slightly short of the exact solid
    assert mesh.volume == pytest.approx(volume, rel=0.01)
    assert mesh.volume <= volume * (1 + 1e-9)


def test_diameter_is_the_largest_vertex_distance(objects100):
    from scipy.spatial.distance import pdist

    for obj in objects100.objects[::9]:
        mesh = build_mesh(obj)
        assert diameter(mesh) == pytest.approx(pdist(mesh.vertices).max())
    box = build_shape("box", dict(x=80, y=60, z=40))
    assert diameter(box) == pytest.approx(math.sqrt(80**2 + 60**2 + 40**2))


def test_part_labels_by_normal_and_cavity():
    mesh = build_shape("tube", dict(outer_radius=30, inner_radius=24, height=70))
    centres, normals = mesh.triangles_center, mesh.face_normals
    labels = part_labels(centres, normals)
    r = np.hypot(centres[:, 0], centres[:, 1])
    side = np.abs(normals[:, 2]) < 0.1
    assert np.all(labels[side & (r < 25)] == PARTS.index("inner"))
    assert np.all(labels[side & (r > 29)] == PARTS.index("side"))
    assert np.all(labels[normals[:, 2] > 0.99] == PARTS.index("top"))
    assert np.all(labels[normals[:, 2] < -0.99] == PARTS.index("bottom"))


def write_set(tmp_path, body, name="set.toml"):
    path = tmp_path / name
    path.write_text('[set]\nname = "test"\n\n' + body)
    return path


BOX = 'shape = { family = "box", x = 50, y = 40, z = 30 }\ncolour = "#ff0000"\n'


def error(tmp_path, body) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        load_objects(write_set(tmp_path, body))
    assert "\n" not in str(info.value) and str(info.value).startswith(str(tmp_path))
    return info.value


def test_surface_colour_plain_parts_and_texture(tmp_path):
    objs = load_objects(
        write_set(
            tmp_path,
            f"""
[[objects]]
id = 1
name = "plain"
{BOX}
[[objects]]
id = 2
name = "two-tone"
{BOX}colours = {{ top = "#00ff00" }}

[[objects]]
id = 3
name = "printed"
{BOX}texture = {{ pattern = "noise", colour = "#0000ff", period = 4.0, seed = 7 }}

[[objects]]
id = 4
name = "printed again"
{BOX}texture = {{ pattern = "noise", colour = "#0000ff", period = 4.0, seed = 8 }}
""",
        )
    )
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(-25, 25, 500), rng.uniform(-20, 20, 500), np.full(500, 15)])
    up = np.tile([0.0, 0.0, 1.0], (500, 1))
    side = np.tile([1.0, 0.0, 0.0], (500, 1))
    plain, two, printed, again = objs.objects
    assert np.allclose(surface_colour(plain, pts, up), [1, 0, 0])
    assert np.allclose(surface_colour(two, pts, up), [0, 1, 0])
    assert np.allclose(surface_colour(two, pts, side), [1, 0, 0])
    tex = surface_colour(printed, pts, up)
    ink = tex[:, 2]  # blue ink over red paint
    assert (ink > 0.9).mean() > 0.15 and (ink < 0.1).mean() > 0.15
    assert np.allclose(tex[:, 0] + tex[:, 2], 1.0)
    assert np.array_equal(tex, surface_colour(printed, pts, up))
    assert not np.allclose(tex, surface_colour(again, pts, up))


def test_object_info_lists_the_fields(objects100):
    info = object_info(objects100.get(1))
    assert info == {
        "id": 1,
        "name": "red block",
        "source": "box",
        "size_mm": [80.0, 60.0, 40.0],
        "diameter_mm": round(math.sqrt(80**2 + 60**2 + 40**2), 2),
        "colour": "#b8262b",
        "textured": False,
        "symmetry": "discrete",
    }


def write_obj(path, mesh):
    path.write_text(trimesh.exchange.obj.export_obj(mesh))


def test_mesh_paths_resolve_against_the_file_folder(tmp_path):
    (tmp_path / "parts").mkdir()
    write_obj(tmp_path / "parts" / "cube.obj", trimesh.creation.box([1, 1, 1]))
    objs = load_objects(
        write_set(
            tmp_path,
            """
[[objects]]
id = 1
name = "cube"
mesh = "parts/cube.obj"
scale = 40.0
watertight = true
colour = "#808080"
""",
        )
    )
    assert np.allclose(build_mesh(objs.objects[0]).extents, 40.0)


H = '[[objects]]\nid = 1\nname = "a"\n'
W = 'colour = "#ffffff"\n'


def mesh_obj(ref):
    return f'{H}mesh = "{ref}"\nscale = 1.0\n{W}'


def shape_obj(shape):
    return f"{H}shape = {{ {shape} }}\n{W}"


@pytest.mark.parametrize(
    "body, key, words",
    [
        (mesh_obj("nothere.obj"), "objects[0].mesh", "file not found"),
        (mesh_obj("../outside.obj"), "objects[0].mesh", "escapes its folder"),
        (mesh_obj("/etc/hostname"), "objects[0].mesh", "escapes its folder"),
        (mesh_obj("pybullet_data:../../x.obj"), "objects[0].mesh", "escapes its folder"),
        (shape_obj('family = "box", x = 0, y = 40, z = 30'), "objects[0].shape.x", "> 0, got 0"),
        (
            shape_obj('family = "cylinder", radius = -5, height = 30'),
            "objects[0].shape.radius",
            "got -5",
        ),
        (
            shape_obj('family = "tube", outer_radius = 20, inner_radius = 25, height = 30'),
            "objects[0].shape",
            "inner_radius 25",
        ),
        (shape_obj('family = "blob", x = 1'), "objects[0].shape.family", "'blob'"),
        (
            shape_obj('family = "box", x = 50, y = 40, z = 0.5'),
            "objects[0].shape",
            "must lie within",
        ),
        (f'{H}{BOX}\n[[objects]]\nid = 1\nname = "b"\n{BOX}', "objects[1].id", "duplicate id 1"),
        (f'[[objects]]\nid = 0\nname = "a"\n{BOX}', "objects[0].id", "must be >= 1"),
        (f"{H}{BOX}shine = 2\n", "objects[0].shine", "unknown key"),
        (f"{H}{BOX}".replace("#ff0000", "red"), "objects[0].colour", "'red'"),
        (
            f'{H}{BOX}symmetry = {{ kind = "continuous", axis = [0, 0, 1] }}\n',
            "objects[0].symmetry.axis",
            "does not map the object",
        ),
        (
            f'{H}{BOX}symmetry = {{ kind = "discrete", transforms = '
            "[[0, -1, 0, 0, 1, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]] }\n",
            "objects[0].symmetry.transforms",
            "does not map the object",
        ),
        (
            f'{H}{BOX}symmetry = {{ kind = "discrete", transforms = '
            "[[2, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]] }\n",
            "objects[0].symmetry.transforms[0]",
            "not a rigid transform",
        ),
        (
            f'{H}{BOX}texture = {{ pattern = "plaid", colour = "#000000", period = 3.0, '
            "seed = 1 }\n",
            "objects[0].texture.pattern",
            "'plaid'",
        ),
    ],
)
def test_bad_object_files(tmp_path, body, key, words):
    err = error(tmp_path, body)
    assert err.key == key and words in err.message, str(err)


def test_degenerate_and_open_meshes_are_rejected(tmp_path):
    (tmp_path / "flat.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    err = error(
        tmp_path,
        '[[objects]]\nid = 1\nname = "a"\nmesh = "flat.obj"\nscale = 50.0\ncolour = "#ffffff"\n',
    )
    assert err.key == "objects[0].mesh" and "degenerate" in err.message
    open_box = trimesh.creation.box([1, 1, 1])
    open_box.update_faces(np.arange(len(open_box.faces)) > 1)  # drop one side
    write_obj(tmp_path / "open.obj", open_box)
    body = '[[objects]]\nid = 1\nname = "a"\nmesh = "open.obj"\nscale = 50.0\ncolour = "#ffffff"\n'
    err = error(tmp_path, body + "watertight = true\n")
    assert err.key == "objects[0].mesh" and "not watertight" in err.message
    assert load_objects(write_set(tmp_path, body)).objects[0].watertight is False


def test_image_textures_tile_the_image(tmp_path):
    from PIL import Image

    img = np.zeros((2, 2, 3), np.uint8)
    img[0, 0], img[0, 1], img[1, 0], img[1, 1] = [255, 0, 0], [0, 255, 0], [0, 0, 255], [9, 9, 9]
    (tmp_path / "tex").mkdir()
    Image.fromarray(img).save(tmp_path / "tex" / "label.png")
    body = f'{H}{BOX}texture = {{ pattern = "image", image = "tex/label.png", size = 20.0 }}\n'
    obj = load_objects(write_set(tmp_path, body)).objects[0]
    # top face: u = x, v = y; one image pixel covers 10 mm, rows run down from v = 0
    pts = np.array([[5.0, -5.0, 15.0], [15.0, -5.0, 15.0], [5.0, -15.0, 15.0], [25.0, -5.0, 15.0]])
    rgb = surface_colour(obj, pts, np.tile([0.0, 0.0, 1.0], (4, 1)))
    assert np.allclose(rgb * 255, [[255, 0, 0], [0, 255, 0], [0, 0, 255], [255, 0, 0]])
    missing = f'{H}{BOX}texture = {{ pattern = "image", image = "tex/none.png", size = 20.0 }}\n'
    err = error(tmp_path, missing)
    assert err.key == "objects[0].texture.image" and "file not found" in err.message


def test_exported_models_keep_part_colours(tmp_path):
    from sim.objects import export_models
    from texrel.bop import read_model_ply

    objs = load_objects(write_set(tmp_path, f'{H}{BOX}colours = {{ top = "#00ff00" }}\n'))
    export_models(objs, tmp_path)
    ply = read_model_ply(tmp_path / "models" / "obj_000001.ply")
    up = ply.normals[:, 2] > 0.99
    assert up.sum() == 6  # two triangles, three vertices each
    assert np.all(ply.colors[up] == [0, 255, 0]) and np.all(ply.colors[~up] == [255, 0, 0])


def test_cue_keys_of_the_exported_models_follow_the_object_file(objects100, tmp_path):
    """texrel reads which objects share a shape or a colour from the models
    alone; on the exported set that matches the object file's groups."""
    ids = (1, 3, 40, 48, 49, 5, 41, 57)
    subset = ObjectSet("subset", objects100.file, tuple(objects100.get(i) for i in ids))
    export_models(subset, tmp_path)
    keys = cue_keys({i: read_model_ply(model_path(tmp_path, i)) for i in ids})
    for a, b in itertools.combinations(subset.objects, 2):
        same_shape = keys["shape"][a.id] == keys["shape"][b.id]
        same_colour = keys["colour"][a.id] == keys["colour"][b.id]
        assert same_shape == (shape_key(a) == shape_key(b)), (a.name, b.name)
        assert same_colour == (appearance_key(a) == appearance_key(b)), (a.name, b.name)
    assert keys["shape"][48] == keys["shape"][49] and keys["colour"][1] == keys["colour"][40]

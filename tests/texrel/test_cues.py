"""Cue ceilings (texrel.harness.cues): which objects share a shape or a colour, and
the best mean per-object recall that leaves a signature seeing some cues."""

import numpy as np
import pytest
import trimesh

from texrel.bop import MeshModel
from texrel.front_end import Settings
from texrel.harness.cues import ceiling, cue_groups, cue_keys, cues, told_apart
from texrel.harness.protocol import _protocol
from texrel.harness.results import Plan


def model(mesh: trimesh.Trimesh, rgb, order=None) -> MeshModel:
    """A BOP-style model: each face with its own vertices, one colour."""
    pts = mesh.vertices[mesh.faces].reshape(-1, 3)
    faces = np.arange(len(pts)).reshape(-1, 3)
    if order is not None:  # the same surface listed in another face order
        faces = faces[order]
    normals = np.repeat(mesh.face_normals, 3, axis=0)
    return MeshModel(pts, normals, np.tile(np.uint8(rgb), (len(pts), 1)), faces)


def box(*extents):
    return trimesh.creation.box(extents)


def test_shape_keys_ignore_tessellation_and_order_but_not_millimetres():
    a = box(80, 60, 40)
    finer = trimesh.Trimesh(*trimesh.remesh.subdivide_to_size(a.vertices, a.faces, 10.0))
    assert len(finer.faces) > 10 * len(a.faces)
    rng = np.random.default_rng(0)
    models = {
        1: model(a, (200, 30, 40)),
        2: model(finer, (30, 60, 200), order=rng.permutation(len(finer.faces))),
        3: model(box(80, 60, 41), (200, 30, 40)),
        4: model(trimesh.creation.cylinder(25, 90), (200, 30, 40)),
    }
    keys = cue_keys(models)
    shape, colour = keys["shape"], keys["colour"]
    assert shape[1] == shape[2] and len({shape[1], shape[3], shape[4]}) == 3
    assert colour[1] == colour[3] == colour[4] != colour[2]


def test_ceiling_is_the_number_of_cue_groups_over_the_objects():
    keys = {
        "shape": {1: "box", 2: "box", 3: "box", 4: "can", 5: "ball"},
        "colour": {1: "red", 2: "blue", 3: "red", 4: "red", 5: "red"},
    }
    assert ceiling(keys, ("shape",), range(1, 6)) == pytest.approx(3 / 5)
    assert ceiling(keys, ("colour",), range(1, 6)) == pytest.approx(2 / 5)
    # both cues: objects 1 and 3 (red boxes) stay together
    assert ceiling(keys, ("shape", "colour"), range(1, 6)) == pytest.approx(4 / 5)
    assert ceiling(keys, ("shape",), [4, 5, 5]) == 1.0
    assert cues([("angle", "distance")]) == ("shape",)
    assert cues([("L",), ("a", "b")]) == ("colour",)
    assert cues([("L",), ("angle",)]) == ("shape", "colour")


def test_told_apart_names_the_groups_whose_recalls_sum_above_one():
    keys = {
        "shape": {1: "box", 2: "box", 3: "box", 4: "tube", 5: "tube", 6: "ball"},
        "colour": {1: "red", 2: "blue", 3: "red", 4: "red", 5: "black", 6: "red"},
    }
    assert cue_groups(keys, ("shape",), range(1, 7)) == [(1, 2, 3), (4, 5)]
    assert cue_groups(keys, ("shape", "colour"), range(1, 7)) == [(1, 3)]
    # the boxes confused among themselves (recalls 1/3 each: sum 1), the tubes
    # told apart (0.9 + 0.8), the ball right; label 0: no object found
    labels = [0, 1, 2, 3, 4, 5, 6]
    confusion = [
        [0, 0, 0, 0, 0, 0, 0],
        [0, 3, 3, 3, 0, 0, 0],
        [0, 3, 3, 3, 0, 0, 0],
        [1, 3, 2, 3, 0, 0, 0],
        [0, 0, 0, 0, 9, 1, 0],
        [0, 0, 0, 0, 2, 8, 0],
        [0, 0, 0, 0, 0, 0, 9],
    ]
    groups = cue_groups(keys, ("shape",), range(1, 7))
    assert told_apart(labels, confusion, groups) == [{"objects": [4, 5], "recall_sum": 1.7}]
    # a group whose members each keep half their samples sums to exactly one
    half = [[0, 0, 0], [0, 5, 5], [0, 5, 5]]
    assert told_apart([0, 1, 2], half, [(1, 2)]) == []


def test_ceiling_counts_metamers_as_the_camera_saw_them_under_each_preset():
    # red boxes 1 and 3 share a model colour; the camera saw them 20 apart
    # under "fl" and 1 apart under "day" (a metamer pair for it in daylight);
    # 4 and 5 share no shape with them and stay as they were
    keys = {
        "shape": {1: "box", 2: "box", 3: "box", 4: "can", 5: "ball"},
        "colour": {1: "red", 2: "blue", 3: "red", 4: "red", 5: "red"},
    }
    red = np.array([50.0, 60.0, 40.0])
    colours = {
        (1, "fl"): red,
        (3, "fl"): red + np.array([0.0, 0.0, 20.0]),
        (1, "day"): red,
        (3, "day"): red + np.array([0.0, 0.0, 1.0]),
    }
    for k in (4, 5):
        colours[(k, "fl")] = colours[(k, "day")] = red
    # shape and colour: under fl all five apart (5/5), under day 1 and 3 alike (4/5)
    assert ceiling(keys, ("shape", "colour"), range(1, 6), colours) == pytest.approx(0.9)
    # colour alone: fl {1, 4, 5} {3} {2} = 3/5; day {1, 3, 4, 5} {2} = 2/5
    assert ceiling(keys, ("colour",), range(1, 6), colours) == pytest.approx(0.5)
    # shape alone does not look at colour
    assert ceiling(keys, ("shape",), range(1, 6), colours) == pytest.approx(3 / 5)


def test_no_forest_beats_the_ceiling_on_objects_it_cannot_tell_apart():
    """Objects 1 and 2 give signatures from one distribution (one shape, say):
    their recalls sum to 1 in expectation, so the protocol's accuracy (the
    mean per-object recall) is 3/4, the ceiling of groups {1, 2}, {3}, {4},
    up to the chance of finite test sets; the forest gets 3 and 4 right."""
    index = [
        (obj, 100 * p + k, obj, preset)
        for obj in (1, 2, 3, 4)
        for p, preset in enumerate(("standard", "dark", "bright"))
        for k in range(60)
    ]
    rng = np.random.default_rng(1)
    group = {1: 0, 2: 0, 3: 1, 4: 2}
    X = rng.normal(size=(len(index), 6)) + 8.0 * np.eye(6)[[group[r[2]] for r in index]]

    class Signatures:
        def signatures(self, ids, settings, bases=None):
            return X

    plan = Plan(train_per_object=20, test_per_object=60, seeds=2)
    result = _protocol(Signatures(), index, Settings(), plan, plan.seeds)
    bound = ceiling({"shape": group}, ("shape",), group)
    assert bound == 0.75
    confusion = np.array(result.confusion)
    recall = np.diag(confusion) / confusion.sum(axis=1)
    assert recall[2] == recall[3] == 1.0
    assert recall[0] + recall[1] == pytest.approx(1.0, abs=0.1)
    assert result.mean == pytest.approx(bound, abs=0.03)


def test_colour_keys_compare_each_colours_share_of_the_surface():
    """Two inks on the same shares give the same colour relations (pair means
    over all pairs); on other shares they do not."""
    mesh = box(80, 60, 40)

    def painted(axis):  # the two faces normal to `axis` black, the rest white
        black = np.abs(mesh.face_normals[:, axis]) > 0.5
        m = model(mesh, (235, 235, 230))
        m.colors[np.repeat(black, 3)] = (34, 34, 34)
        return m

    top, side = painted(2), painted(0)
    flipped = painted(2)
    flipped.faces[:] = flipped.faces[::-1]
    keys = cue_keys({1: top, 2: side, 3: flipped})["colour"]
    assert keys[1] == keys[3] != keys[2]
    # shares in 2 % steps: black is 2 x 80 x 60 of 20 800 mm² on the first
    assert dict(keys[1])[(34, 34, 34)] == round(9600 / 20800 / 0.02)


def test_a_row_above_its_ceiling_is_flagged_in_the_report():
    import dataclasses

    from texrel.harness.report import _config_row
    from texrel.harness.results import Row

    fields = {f.name: None for f in dataclasses.fields(Row)}
    base = fields | {
        "key": "shape",
        "name": "shape only",
        "departures": ["shape relations only"],
        "runs": 15,
        "mean": 0.615,
        "std": 0.02,
        "n_no_object": 0,
        "n_train_no_object": 0,
        "ceiling": 0.60,
        "paper": None,
        "told_apart": [],
    }
    above = _config_row(Row(**base))
    assert "| 60 % ✗ exceeded |" in above and "61.5 ± 2.0 %" in above
    within = _config_row(Row(**(base | {"mean": 0.59})))
    assert "| 60 % |" in within and "exceeded" not in within
    # with the groups it tells apart beside the flag
    told = [{"objects": [9, 10], "recall_sum": 1.83}, {"objects": [1, 3], "recall_sum": 1.04}]
    traced = _config_row(Row(**(base | {"told_apart": told})))
    assert "| 60 % ✗ exceeded (recalls summed: 9+10: 1.83, 1+3: 1.04) |" in traced

"""Assertion helpers and figures (texrel.harness.checks) on tables whose errors are known
in closed form: a box of 80 x 60 x 40 mm (diameter sqrt(80² + 60² + 40²) mm)."""

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from texrel.bop import MeshModel
from texrel.camera import Camera, look_at
from texrel.capture import Capture, GroundTruth, ObjectPose, View
from texrel.errors import TexrelError
from texrel.harness.checks import ObjectModel, assert_pose, assert_recognised, figures
from texrel.pose import STAGES, Detection
from texrel.recognize import Recognition
from texrel.segmentation import Cluster

DIAMETER = float(np.sqrt(80**2 + 60**2 + 40**2))


def _model() -> ObjectModel:
    box = trimesh.creation.box(extents=(80.0, 60.0, 40.0))
    mesh = MeshModel(box.vertices, box.vertex_normals, None, box.faces)
    return ObjectModel(mesh, {"diameter": DIAMETER})  # no symmetry given: ADD applies


MODELS = {70: _model(), 4: _model()}


def _pose(x, yaw_deg=0.0):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("z", yaw_deg, degrees=True).as_matrix()
    T[:3, 3] = (x, 0.0, 0.02)
    return T


def _table():
    """Two boxes: object 70 left (instance 1), object 4 right (instance 2),
    seen by one 10 x 10 camera whose left and right halves they cover."""
    instances = np.zeros((10, 10), np.int32)
    instances[:, :5], instances[:, 5:] = 1, 2
    objects = (ObjectPose(70, _pose(-0.1)), ObjectPose(4, _pose(0.1)))
    return GroundTruth(objects, {"cam": instances}), instances


def _found(instances, k, obj_id, T, confidence=0.8):
    mask = instances == k
    cluster = Cluster({"cam": mask}, np.zeros(3), int(mask.sum()))
    seconds = dict.fromkeys(STAGES, 0.01)
    return Detection(obj_id, confidence, T, 0.9, 0.9, cluster, None, seconds, True)


def test_right_objects_and_poses_pass():
    truth, inst = _table()
    found = [_found(inst, 1, 70, _pose(-0.1)), _found(inst, 2, 4, _pose(0.1))]
    assert_recognised(found, truth)
    assert_pose(found, truth, MODELS, max_rotation_deg=1, max_translation_mm=1)


def test_a_wrong_object_names_the_expected_and_the_found_one():
    truth, inst = _table()
    found = [_found(inst, 1, 4, _pose(-0.1), 0.61), _found(inst, 2, 4, _pose(0.1))]
    with pytest.raises(AssertionError) as err:
        assert_recognised(found, truth)
    assert "object 70 (instance 1): found object 4 (confidence 0.61)" in str(err.value)
    assert "instance 2" not in str(err.value)
    assert_recognised(found, truth, obj_id=4)  # only object 4 is checked: it is right


def test_unknown_and_uncovered_objects_are_named():
    truth, inst = _table()
    with pytest.raises(AssertionError) as err:
        assert_recognised([_found(inst, 1, None, None, 0.12)], truth)
    text = str(err.value)
    assert "object 70 (instance 1): found unknown (confidence 0.12)" in text
    assert "object 4 (instance 2): no cluster covers it" in text


def test_a_pose_off_by_20_mm_fails_with_its_errors():
    truth, inst = _table()
    found = [_found(inst, 1, 70, _pose(-0.08)), _found(inst, 2, 4, _pose(0.1))]
    with pytest.raises(AssertionError) as err:
        assert_pose(found, truth, MODELS, max_rotation_deg=5, max_translation_mm=5)
    text = str(err.value)
    # a pure translation: every model point moves 20 mm, so ADD = 20 mm
    assert "object 70 (instance 1): pose off: rotation 0.00° (max 5°)" in text
    assert "translation 20.00 mm (max 5 mm)" in text
    assert f"ADD 20.00 mm = {20 / DIAMETER:.3f} d (max {0.1 * DIAMETER:g} mm = 0.1 d)" in text
    assert "found object 70 (confidence 0.80)" in text and "instance 2" not in text
    # within limits that allow it (ADD 0.186 d < 0.2 d)
    assert_pose(found, truth, MODELS, max_translation_mm=25, add_s=0.2, obj_id=70)


def test_a_turned_pose_fails_on_rotation():
    truth, inst = _table()
    found = [_found(inst, 1, 70, _pose(-0.1, 10.0)), _found(inst, 2, 4, _pose(0.1))]
    with pytest.raises(AssertionError, match=r"rotation 10\.00° \(max 5°\)"):
        assert_pose(found, truth, MODELS, max_rotation_deg=5, add_s=None)


def test_bad_requests_are_clear_errors():
    truth, inst = _table()
    found = [_found(inst, 1, 70, _pose(-0.1))]
    with pytest.raises(TexrelError, match=r"obj_id \[13\]: not on the table"):
        assert_recognised(found, truth, obj_id=13)
    with pytest.raises(TexrelError, match="an empty list checks nothing"):
        assert_recognised(found, truth, obj_id=[])
    with pytest.raises(TexrelError, match="max_translation_mm must be > 0, got -1"):
        assert_pose(found, truth, MODELS, max_translation_mm=-1)
    with pytest.raises(TexrelError, match="a Recognition is one object"):
        assert_recognised(Recognition(70, 0.9, ((70, 0.9),)), truth)
    with pytest.raises(TexrelError, match="no model of object 70"):
        assert_pose(found, truth, {}, obj_id=70)


def test_a_recognition_of_a_single_object_capture():
    truth = GroundTruth((ObjectPose(70, _pose(0.0)),))
    assert_recognised(Recognition(70, 0.9, ((70, 0.9),)), truth)
    with pytest.raises(AssertionError, match=r"found object 4 \(confidence 0.50; candidates 4: "):
        assert_recognised(Recognition(4, 0.5, ((4, 0.5), (70, 0.3))), truth)


def _capture():
    """A 64 x 64 camera 1 m above the table: each box covers about 8 x 6 pixels."""
    K = np.array([[100.0, 0, 31.5], [0, 100.0, 31.5], [0, 0, 1]])
    camera = Camera("top", K, 64, 64, look_at((0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0)))
    depth = np.full((64, 64), np.nan, np.float32)  # no test depth: visible where it projects
    return Capture((View(camera, np.zeros((64, 64, 3), np.uint8), depth),), "standard", None)


def test_figures_of_a_table():
    truth, inst = _table()
    exact = [_found(inst, 1, 70, _pose(-0.1)), _found(inst, 2, 4, _pose(0.1))]
    f = figures(exact, truth, _capture(), MODELS)
    assert f["recognised"] == 1.0 and f["add_s_recall"] == 1.0 and f["ar"] == 1.0
    assert f["median_re_deg"] == pytest.approx(0.0, abs=1e-6)
    assert f["median_te_mm"] == pytest.approx(0.0, abs=1e-9)
    assert f["seconds_icp"] == pytest.approx(0.02)  # summed over the two detections
    # one object missed (an unposed instance scores 0), the other 20 mm off
    shifted = [_found(inst, 2, 4, _pose(0.12))]
    f = figures(shifted, truth, _capture(), MODELS)
    assert f["recognised"] == 0.5 and f["add_s_recall"] == 0.0 and f["ar"] < 0.5
    assert f["median_te_mm"] == pytest.approx(20.0)
    with pytest.raises(TexrelError, match="empty table"):
        figures([], GroundTruth(()), _capture(), MODELS)

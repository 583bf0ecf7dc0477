import colour
import numpy as np
import pytest

from texrel.camera import Camera
from texrel.capture import Capture, CheckerGeometry, GroundTruth, ObjectPose, View
from texrel.errors import TexrelError

K = np.array([[100.0, 0.0, 15.5], [0.0, 100.0, 11.5], [0.0, 0.0, 1.0]])


def cam(name):
    return Camera(name, K, 32, 24, np.eye(4))


def rgb():
    return np.zeros((24, 32, 3), np.uint8)


def depth():
    return np.ones((24, 32), np.float32)


def test_view_holds_read_only_arrays():
    v = View(cam("k1"), rgb(), depth(), "rgbd", {"exposure": 1.0})
    assert v.name == "k1" and v.metadata["exposure"] == 1.0
    with pytest.raises(ValueError):
        v.rgb[0, 0, 0] = 1
    with pytest.raises(TypeError):
        v.metadata["x"] = 1
    assert np.allclose(v.points()[..., 2], 1.0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"rgb": np.zeros((24, 32, 3), np.float32)}, "rgb must be uint8"),
        ({"rgb": np.zeros((24, 31, 3), np.uint8)}, "rgb must be uint8"),
        ({"depth": np.ones((24, 32), np.float64)}, "depth must be float32"),
        ({"depth": np.zeros((24, 32), np.float32)}, "depth must be > 0"),
        ({"depth": None}, "needs a depth"),
        ({"kind": "lidar"}, "kind must be one of"),
    ],
)
def test_bad_views_are_rejected(kwargs, match):
    args = {"camera": cam("k1"), "rgb": rgb(), "depth": depth(), "kind": "rgbd"}
    args.update(kwargs)
    with pytest.raises(TexrelError, match=match):
        View(**args)


def test_capture_pairs_stereo_views_by_name():
    views = (
        View(cam("kinect1"), rgb(), depth()),
        View(cam("stereo1_left"), rgb(), None, "stereo-left"),
        View(cam("stereo1_right"), rgb(), None, "stereo-right"),
    )
    c = Capture(views, "standard")
    assert [v.name for v in c.rgbd_views] == ["kinect1"]
    ((pair, (left, right)),) = c.stereo_pairs().items()
    assert pair == "stereo1" and left.name == "stereo1_left" and right.name == "stereo1_right"
    assert c.view("kinect1") is views[0]
    with pytest.raises(TexrelError, match="no view named"):
        c.view("kinect9")


def test_capture_rejects_duplicates_and_lone_stereo_views():
    v = View(cam("k1"), rgb(), depth())
    with pytest.raises(TexrelError, match="duplicate camera names"):
        Capture((v, v), "standard")
    with pytest.raises(TexrelError, match="lacks its other camera"):
        Capture((View(cam("s_left"), rgb(), None, "stereo-left"),), "standard")
    with pytest.raises(TexrelError, match="must end in '_right'"):
        Capture((View(cam("s_left"), rgb(), None, "stereo-right"),), "standard")
    with pytest.raises(TexrelError, match="no views"):
        Capture((), "standard")


def test_checker_geometry_follows_the_colorchecker_layout():
    T = np.eye(4)
    T[:3, 3] = [0.1, -0.4, 0.003]
    g = CheckerGeometry(T, scale=1.0)
    names = list(colour.CCS_COLOURCHECKERS["ColorChecker24 - After November 2014"].data)
    assert g.centres.shape == (len(names), 3) == (24, 3)
    assert np.allclose(g.centres[:, 2], 0.003)
    assert np.allclose(g.centres.mean(axis=0), T[:3, 3])
    # dark skin top-left (-x, -y), black bottom-right (+x, +y); 45 mm pitch
    assert g.centres[0, 0] < g.centres[5, 0] and g.centres[0, 1] < g.centres[23, 1]
    assert np.isclose(np.linalg.norm(g.centres[1] - g.centres[0]), 0.045)
    assert np.isclose(np.linalg.norm(g.centres[6] - g.centres[0]), 0.045)
    corners = g.board_corners()
    assert np.isclose(np.linalg.norm(corners[1] - corners[0]), 0.279)
    assert np.isclose(np.linalg.norm(corners[2] - corners[1]), 0.216)
    half = CheckerGeometry(T, scale=0.5)
    assert np.isclose(half.patch_size, 0.02)
    with pytest.raises(TexrelError, match="scale"):
        CheckerGeometry(T, scale=0.0)


def test_ground_truth_validates_ids_and_masks():
    pose = ObjectPose(3, np.eye(4))
    mask = np.zeros((24, 32), np.int32)
    mask[5:10, 5:10] = 1
    gt = GroundTruth((pose,), {"k1": mask})
    assert gt.objects[0].obj_id == 3 and gt.masks["k1"].sum() == 25
    with pytest.raises(TexrelError, match="1-based"):
        ObjectPose(0, np.eye(4))
    with pytest.raises(TexrelError, match="orthonormal"):
        ObjectPose(1, np.diag([2.0, 1.0, 1.0, 1.0]))
    with pytest.raises(TexrelError, match="int32"):
        GroundTruth((pose,), {"k1": mask.astype(np.uint8)})
    with pytest.raises(TexrelError, match=r"values must lie in 0\.\.1"):
        GroundTruth((pose,), {"k1": mask * 2})

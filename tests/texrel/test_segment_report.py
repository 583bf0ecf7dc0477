"""`texrel segment` on real Kinect captures against their labels, and its outputs.

The floors are the figures each method reaches on the eight shared learn
scenes of the Object Segmentation Database (tests/data/osd) on 2026-12-24;
a change that loses parts fails here.
"""

from pathlib import Path

import cv2
import numpy as np
import pytest
from pypcd4 import PointCloud

from texrel.cli import main
from texrel.harness.segment_report import OSD_CATEGORIES, category, run, score
from texrel.pcd import read_pcd
from texrel.segmentation import segment, segmentation_scores
from texrel.sources import Source, read_captures

OSD = Path(__file__).parents[1] / "data" / "osd"
FLOORS = {"euclidean": (22, 5, 0), "regions": (16, 3, 8), "convex": (27, 0, 1)}  # of 27 parts


@pytest.mark.parametrize("method", ["euclidean", "regions", "convex"])
def test_the_shared_learn_scenes_hold_their_floors(tmp_path, method):
    report = run([OSD], tmp_path / "out", method, log=lambda _: None)
    pooled = report["pooled"]
    whole, merged, split = FLOORS[method]
    assert pooled["captures"] == 8 and pooled["instances"] == 27
    assert pooled["correct"] >= whole and pooled["merged"] <= merged and pooled["split"] <= split
    assert pooled["recall"] == pytest.approx(pooled["correct"] / 27)
    assert pooled["precision"] == pytest.approx(pooled["correct"] / pooled["clusters"])
    # learn scenes have no test category; every capture is scored
    assert report["categories"] == {} and set(report["captures"]) == {
        p.stem for p in OSD.glob("*.pcd")
    }


def test_scores_count_pixels_with_depth_as_segmentation_scores_do(tmp_path):
    # recomputed by hand for one scene: the overlap of every cluster with every part
    (source,) = read_captures(OSD / "learn0.pcd")
    clusters = segment(source.capture)
    truth = source.masks[source.capture.views[0].name]
    depth = source.capture.views[0].depth
    ids = [k for k in np.unique(truth) if k > 0]
    overlap = [
        [int((c.masks[source.capture.views[0].name] & (truth == k)).sum()) for k in ids]
        for c in clusters
    ]
    sizes = [int(next(iter(c.masks.values())).sum()) for c in clusters]
    parts = [int(((truth == k) & np.isfinite(depth)).sum()) for k in ids]
    expected = segmentation_scores(np.array(overlap), np.array(sizes), np.array(parts))
    got = score(clusters, source)
    assert {k: got[k] for k in expected} == expected


def test_masks_and_overlays_are_written_per_capture(tmp_path):
    out = tmp_path / "out"
    run([OSD / "learn5.pcd"], out, "euclidean", log=lambda _: None)
    labels = cv2.imread(str(out / "learn5" / "clusters_learn5.png"), cv2.IMREAD_UNCHANGED)
    scan = read_pcd(OSD / "learn5.pcd")
    clusters = segment(scan.capture)
    assert labels.dtype == np.uint16 and labels.max() == len(clusters)
    for c, cluster in enumerate(clusters):
        assert np.array_equal(labels == c + 1, cluster.masks[scan.view.name])
    overlay = cv2.imread(str(out / "learn5" / "overlay_learn5.png"))
    assert overlay.shape == (*labels.shape, 3)
    assert (out / "segment.json").is_file() and "pooled (1)" in (out / "segment.md").read_text()


def test_a_cloud_without_labels_is_segmented_but_not_scored(tmp_path):
    cloud = PointCloud.from_path(OSD / "learn0.pcd")
    keep = [f for f in cloud.fields if f != "label"]
    bare = PointCloud.from_points(
        np.stack([cloud.numpy((f,)).ravel() for f in keep], axis=1),
        tuple(keep),
        tuple(cloud.types[cloud.fields.index(f)] for f in keep),
    )
    bare.metadata.width, bare.metadata.height = cloud.metadata.width, cloud.metadata.height
    path = tmp_path / "nolabels.pcd"
    bare.save(path)
    out = tmp_path / "out"
    report = run([path], out, "euclidean", log=lambda _: None)
    assert report["captures"] == {"nolabels": None} and report["pooled"] is None
    labels = cv2.imread(str(out / "nolabels" / "clusters_nolabels.png"), cv2.IMREAD_UNCHANGED)
    assert labels.max() >= 1  # the objects are found all the same


def test_categories_follow_the_database_numbering():
    def named(name):
        return Source(name, None, None, True, Path(name))

    assert [category(named(f"test{n}")) for n in (0, 15, 16, 24, 31, 43, 55, 65)] == [
        "boxes",
        "boxes",
        "stacked boxes",
        "occluded objects",
        "cylindrical objects",
        "mixed objects",
        "complex scenes",
        "complex scenes",
    ]
    assert category(named("learn3")) is None and category(named("test66")) is None
    assert [lo for _, lo, _ in OSD_CATEGORIES] == [0, 16, 24, 31, 43, 55]


def test_a_bad_cloud_is_one_line_exit_2_and_nothing_written(tmp_path, capsys):
    bad = tmp_path / "bad.pcd"
    bad.write_text("not a point cloud\n")
    out = tmp_path / "out"
    assert main(["segment", "--data", str(OSD / "learn0.pcd"), str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "bad.pcd" in err
    assert not out.exists() and not list(tmp_path.glob(".segment-*"))


def test_a_folder_leaves_out_a_cloud_that_is_no_capture_and_says_so(tmp_path):
    folder = tmp_path / "scenes"
    folder.mkdir()
    (folder / "learn0.pcd").write_bytes((OSD / "learn0.pcd").read_bytes())
    (folder / "broken.pcd").write_text("not a point cloud\n")
    said = []
    report = run([folder], tmp_path / "out", "euclidean", log=said.append)
    assert list(report["captures"]) == ["learn0"]
    assert list(report["skipped"]) == [str(folder / "broken.pcd")]
    assert any("broken.pcd" in line and line.startswith("skipped") for line in said)


def _boxes_cloud(boxes, h=240, w=320, f=300.0):
    """An organised camera-frame cloud of a table (z = 0) and axis-aligned
    boxes ((min, max) corners, world m), seen from 0.9 m up and 0.6 m back,
    looking down at the origin: the nearest hit of each pixel's ray."""
    from texrel.camera import look_at

    T = look_at((0.0, -0.6, 0.9), (0.0, 0.0, 0.0))
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    local = np.stack([(u - w / 2) / f, (v - h / 2) / f, np.ones_like(u)], -1)
    dirs = local @ T[:3, :3].T
    eye = T[:3, 3]
    t = np.where(dirs[..., 2] < 0, -eye[2] / dirs[..., 2], np.inf)  # the table
    for lo, hi in boxes:  # slab intersection
        with np.errstate(divide="ignore", invalid="ignore"):
            t0 = (np.asarray(lo) - eye) / dirs
            t1 = (np.asarray(hi) - eye) / dirs
        near = np.nanmax(np.minimum(t0, t1), axis=-1)
        far = np.nanmin(np.maximum(t0, t1), axis=-1)
        t = np.where((near <= far) & (near > 0) & (near < t), near, t)
    return local * (t[..., None] * 1.0)  # camera frame: z is the ray's t for unit-z rays


def test_convexity_parts_a_box_stacked_on_another_that_clustering_joins():
    from texrel.pcd import scan_from_points

    lower = ((-0.08, -0.06, 0.0), (0.08, 0.06, 0.06))
    upper = ((-0.05, -0.04, 0.06), (0.04, 0.03, 0.11))  # lying on the lower box's top
    xyz = _boxes_cloud([lower, upper])
    scan = scan_from_points(xyz, np.full(xyz.shape, 128, np.uint8), name="cam")
    assert len(segment(scan.capture, method="euclidean")) == 1  # touching: one cluster
    parts = segment(scan.capture, method="convex")
    assert len(parts) == 2
    # the two parts are the two boxes: the upper one's points lie above its base
    pts = scan.view.points()
    tops = sorted(float(np.median(pts[c.masks["cam"]][:, 2])) for c in parts)
    assert tops[0] < 0.06 < tops[1]
    # one box alone stays whole: its own edges are convex
    alone = scan_from_points(_boxes_cloud([lower]), np.full(xyz.shape, 128, np.uint8), name="cam")
    assert len(segment(alone.capture, method="convex")) == 1

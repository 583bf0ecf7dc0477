"""BOP datasets read back into captures (the BOP toolkit's layouts).

Two layouts are read (see :mod:`texrel.bop` for the files and texrel's
optional extension of them): the multi-sensor one (``rgb_<sensor>/``,
``scene_camera_<sensor>.json``, ...), each sensor a view of the kind its
camera entries give (``rgbd`` by default), and the classic single-sensor
one (``rgb/``, ``depth/``, ``scene_camera.json``), read as one RGBD view
named ``camera``. Samples are read lazily, one at a time; a missing or
corrupt file raises a :class:`~texrel.errors.TexrelError` naming it.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterator
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from texrel.bop import (
    MeshModel,
    camera_from_entry,
    image_path,
    mask_path,
    model_path,
    models_info_path,
    pose_from_gt,
    read_checker,
    read_depth,
    read_image,
    read_json,
    read_model_ply,
    scene_json_path,
    scene_sensors,
)
from texrel.camera import undistort
from texrel.capture import Capture, GroundTruth, ObjectPose, View
from texrel.dataset_info import DATASET_INFO, DatasetInfo, read_dataset_info
from texrel.errors import TexrelError

__all__ = ["CLASSIC_SENSOR", "BopDataset", "Sample"]

CLASSIC_SENSOR = "camera"  # the view name of a classic single-sensor dataset's camera


@dataclass(frozen=True)
class Sample:
    """One image of every sensor of a scene, with its ground truth."""

    scene_id: int
    im_id: int
    capture: Capture
    truth: GroundTruth


class BopDataset:
    """A BOP dataset split on disk.

    Parameters
    ----------
    root : str or Path
        Dataset folder (holding ``models/`` and the split folders).
    split : str
        Split folder name, e.g. ``test`` or ``train``.
    """

    def __init__(self, root, split: str = "test"):
        self.root, self.split = Path(root), split
        self.folder = self.root / split
        if not self.folder.is_dir():
            raise TexrelError(f"{self.folder}: missing split folder")

    def info(self) -> DatasetInfo | None:
        """What made the dataset (``dataset_info.json``), None when it does not say."""
        return read_dataset_info(self.root)

    def identity(self) -> str:
        """A hash of ``dataset_info.json`` and the split (of the folder path
        when there is none): what tells two datasets apart."""
        path = self.root / DATASET_INFO
        ident = path.read_bytes() if path.exists() else str(self.root.resolve()).encode()
        return hashlib.sha256(ident + self.split.encode()).hexdigest()[:16]

    def seed(self) -> int | None:
        """The random seed the dataset's samples came from, when it says."""
        info = self.info()
        return None if info is None else info.seed

    def scene_ids(self) -> list[int]:
        """Scene ids of the split, ascending."""
        return sorted(int(p.name) for p in self.folder.iterdir() if p.name.isdigit())

    def sensors(self, scene_id: int) -> list[str]:
        """Sensor names of a scene, in name order; ``[""]`` for the classic layout."""
        return scene_sensors(self._scene(scene_id))

    def view_kinds(self, scene_id: int) -> dict[str, str]:
        """Each sensor's view name and kind (``rgbd``, ``stereo-left``,
        ``stereo-right``), in name order: the camera entries' ``kind``,
        ``rgbd`` when absent."""
        out = {}
        for sensor in self.sensors(scene_id):
            table = self._json(scene_id, "scene_camera", sensor)
            first = table[min(table, key=int)] if table else {}
            out[sensor or CLASSIC_SENSOR] = first.get("kind", "rgbd")
        return out

    def rgbd_sensors(self) -> list[str]:
        """The RGBD views of the split's first scene, in name order; the first
        is the frame of pose results."""
        scenes = self.scene_ids()
        if not scenes:
            raise TexrelError(f"{self.folder}: no scenes")
        names = [n for n, k in self.view_kinds(scenes[0]).items() if k == "rgbd"]
        if not names:
            raise TexrelError(f"{self._scene(scenes[0])}: no RGBD sensor")
        return names

    def image_ids(self, scene_id: int) -> list[int]:
        """Image ids of a scene, ascending (from its first sensor's camera file)."""
        return sorted(
            int(k) for k in self._json(scene_id, "scene_camera", self.sensors(scene_id)[0])
        )

    def __iter__(self) -> Iterator[Sample]:
        for scene_id in self.scene_ids():
            for im_id in self.image_ids(scene_id):
                yield self.read(scene_id, im_id)

    def _scene(self, scene_id: int) -> Path:
        folder = self.folder / f"{scene_id:06d}"
        if not folder.is_dir():
            raise TexrelError(f"{folder}: missing scene folder")
        return folder

    @lru_cache(maxsize=64)  # noqa: B019  (one dataset object lives as long as its reads)
    def _json(self, scene_id: int, name: str, sensor: str) -> dict:
        return read_json(scene_json_path(self._scene(scene_id), name, sensor))

    def _entry(self, scene_id, name, sensor, im_id):
        table = self._json(scene_id, name, sensor)
        if str(im_id) not in table:
            path = scene_json_path(self._scene(scene_id), name, sensor)
            raise TexrelError(f"{path}: no image {im_id}")
        return table[str(im_id)]

    @lru_cache(maxsize=1)  # noqa: B019
    def models_info(self) -> dict[int, dict]:
        """``models/models_info.json`` keyed by obj_id."""
        return {int(k): v for k, v in read_json(models_info_path(self.root)).items()}

    def model(self, obj_id: int) -> MeshModel:
        """An object's ``models/obj_XXXXXX.ply`` (see :func:`texrel.bop.read_model_ply`)."""
        return read_model_ply(model_path(self.root, obj_id))

    def obj_ids(self, scene_id: int, im_id: int) -> list[int]:
        """The obj_ids of an image's ground-truth instances (from its first sensor)."""
        sensor = self.sensors(scene_id)[0]
        return [int(g["obj_id"]) for g in self._entry(scene_id, "scene_gt", sensor, im_id)]

    def read_lighting(self, scene_id: int, im_id: int) -> str:
        """The lighting an image was taken under (``unknown`` if not recorded)."""
        sensor = self.sensors(scene_id)[0]
        return self._entry(scene_id, "scene_camera", sensor, im_id).get("lighting", "unknown")

    def read_conditions(self, scene_id: int, im_id: int) -> dict[str, float | str]:
        """The conditions an image was taken under, when its camera entry
        records them (``conditions``, a texrel extension of BOP that a
        randomised dataset writes): nested keys joined by dots, scalars only
        (lists left out); empty for a plain BOP dataset."""
        sensor = self.sensors(scene_id)[0]
        found = self._entry(scene_id, "scene_camera", sensor, im_id).get("conditions", {})
        return dict(_scalars(found))

    def visible_fractions(self, scene_id: int, im_id: int) -> dict[str, np.ndarray]:
        """Per RGBD sensor, each instance's ``visib_fract`` (K,) from
        ``scene_gt_info_<sensor>.json``; sensors without the file are left out."""
        out = {}
        for sensor in self.rgbd_sensors():
            path = scene_json_path(self._scene(scene_id), "scene_gt_info", sensor)
            if path.exists():
                info = self._entry(scene_id, "scene_gt_info", sensor, im_id)
                out[sensor] = np.array([float(g["visib_fract"]) for g in info])
        return out

    def read(self, scene_id: int, im_id: int, kinds=None, masks: bool = True, names=None) -> Sample:
        """Read image ``im_id`` of scene ``scene_id``.

        Parameters
        ----------
        scene_id, im_id : int
        kinds : collection of str, optional
            Only the sensors of these view kinds (``rgbd``, ``stereo-left``,
            ``stereo-right``); default every sensor.
        masks : bool
            Read the ground-truth instance masks (else ``truth.masks`` is empty).
        names : collection of str, optional
            Only the sensors of these view names; the other sensors' image
            files are never opened. With ``kinds``, the capture's
            ``workspace`` is still that of every depth camera of those kinds.

        Images, depth and masks taken through a lens whose coefficients the
        camera entry records (``dist_coeffs``) are undistorted with OpenCV, so
        every view is an ideal pinhole image of its calibrated camera.
        """
        folder = self._scene(scene_id)
        views, instances, objects = [], {}, None
        lighting = "unknown"
        bounds: list | None = []  # every depth camera of the kinds read: the workspace
        for sensor in self.sensors(scene_id):
            entry = self._entry(scene_id, "scene_camera", sensor, im_id)
            kind = entry.get("kind", "rgbd")
            if kinds is not None and kind not in kinds:
                continue
            if names is not None and (sensor or CLASSIC_SENSOR) not in names:
                if kind in ("rgbd", "stereo-left") and bounds is not None:
                    path = scene_json_path(folder, "scene_camera", sensor)
                    bounds = _bound(bounds, entry, sensor, path, im_id)
                continue
            rgb = read_image(image_path(folder, "rgb", sensor, im_id))
            h, w = rgb.shape[:2]
            try:
                camera, scale = camera_from_entry(entry, sensor or CLASSIC_SENSOR, w, h)
            except (KeyError, ValueError) as exc:
                path = scene_json_path(folder, "scene_camera", sensor)
                raise TexrelError(f"{path}: image {im_id}: bad camera entry ({exc})") from None
            depth = None
            if kind == "rgbd":
                depth = read_depth(image_path(folder, "depth", sensor, im_id), scale)
            meta = {k: v for k, v in entry.items() if k in ("exposure", "dist_coeffs")}
            view = View(camera, rgb, depth, kind, meta)
            views.append(view.undistorted())
            if kind in ("rgbd", "stereo-left") and bounds is not None:
                bounds.append(camera)
            lighting = entry.get("lighting", lighting)
            gts = self._entry(scene_id, "scene_gt", sensor, im_id)
            if masks:
                instance = np.zeros((h, w), np.int32)
                for k in range(len(gts)):
                    instance[read_image(mask_path(folder, sensor, im_id, k), False) > 0] = k + 1
                if "dist_coeffs" in meta:
                    instance = undistort(instance, camera.K, meta["dist_coeffs"], True)
                instances[camera.name] = instance
            if objects is None:
                objects = tuple(
                    ObjectPose(g["obj_id"], camera.world_from_camera @ pose_from_gt(g)) for g in gts
                )
        # a read of some of one sensor's views keeps the workspace of all of
        # them (Capture.workspace)
        some = names is not None and kinds is not None
        workspace = tuple(bounds) if some and bounds is not None else None
        capture = Capture(tuple(views), lighting, read_checker(folder), workspace)
        return Sample(scene_id, im_id, capture, GroundTruth(objects or (), instances))


def _bound(bounds: list, entry: dict, sensor: str, path, im_id: int) -> list | None:
    """``bounds`` with the camera of a sensor left unread; None when its
    entry gives no image size (a classic dataset's): the workspace is then
    that of the views read."""
    if "width" not in entry or "height" not in entry:
        return None
    try:
        camera, _ = camera_from_entry(entry, sensor, int(entry["width"]), int(entry["height"]))
    except (KeyError, ValueError) as exc:
        raise TexrelError(f"{path}: image {im_id}: bad camera entry ({exc})") from None
    return [*bounds, camera]


def _scalars(tree: dict, prefix: str = ""):
    """(dotted key, value) of every number or string in a nested dict."""
    for key, value in tree.items():
        if isinstance(value, dict):
            yield from _scalars(value, f"{prefix}{key}.")
        elif isinstance(value, (int, float, str)) and not isinstance(value, bool):
            yield f"{prefix}{key}", value

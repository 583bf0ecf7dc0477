"""BOP datasets read back into captures (the BOP toolkit's layouts).

Two layouts are read: the multi-sensor one that the simulator writes
(``rgb_<sensor>/``, ``scene_camera_<sensor>.json``, ...; the camera entries
carry each view's ``kind`` and the image's ``lighting``), and the classic
single-sensor one (``rgb/``, ``depth/``, ``scene_camera.json``), read as one
RGBD view. Samples are read lazily, one at a time; a missing or corrupt file
raises a :class:`~texrel.errors.TexrelError` naming it.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from texrel.bop import _read_image, read_depth, read_json, read_model_ply
from texrel.camera import Camera, invert_pose
from texrel.capture import Capture, CheckerGeometry, GroundTruth, ObjectPose, View
from texrel.errors import TexrelError

__all__ = ["BopDataset", "Sample"]


@dataclass(frozen=True)
class Sample:
    """One image of every sensor of a scene, with its ground truth."""

    scene_id: int
    im_id: int
    capture: Capture
    truth: GroundTruth


def _pose(R, t_mm) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.asarray(R, np.float64).reshape(3, 3)
    T[:3, 3] = np.asarray(t_mm, np.float64) / 1000.0
    return T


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

    def scene_ids(self) -> list[int]:
        """Scene ids of the split, ascending."""
        return sorted(int(p.name) for p in self.folder.iterdir() if p.name.isdigit())

    def sensors(self, scene_id: int) -> list[str]:
        """Sensor names of a scene; ``[""]`` for the classic single-sensor layout."""
        folder = self._scene(scene_id)
        names = sorted(
            p.name[len("scene_camera_") : -5] for p in folder.glob("scene_camera_*.json")
        )
        if names:
            return names
        if (folder / "scene_camera.json").exists():
            return [""]
        raise TexrelError(f"{folder / 'scene_camera.json'}: missing (no camera file in the scene)")

    def view_kinds(self, scene_id: int) -> dict[str, str]:
        """Each sensor's view kind (``rgbd``, ``stereo-left``, ``stereo-right``),
        in name order: the camera entries' ``kind``, ``rgbd`` when absent."""
        out = {}
        for sensor in self.sensors(scene_id):
            table = self._json(scene_id, "scene_camera", sensor)
            first = table[min(table, key=int)] if table else {}
            out[sensor or "camera"] = first.get("kind", "rgbd")
        return out

    def rgbd_sensors(self) -> list[str]:
        """The RGBD sensors of the split's first scene, in name order (the
        frame of pose results is the first)."""
        scenes = self.scene_ids()
        if not scenes:
            raise TexrelError(f"{self.folder}: no scenes")
        names = [n for n, k in self.view_kinds(scenes[0]).items() if k == "rgbd"]
        if not names:
            raise TexrelError(f"{self.folder / f'{scenes[0]:06d}'}: no RGBD sensor")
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
        suffix = f"_{sensor}" if sensor else ""
        return read_json(self._scene(scene_id) / f"{name}{suffix}.json")

    def _entry(self, scene_id, name, sensor, im_id):
        table = self._json(scene_id, name, sensor)
        if str(im_id) not in table:
            suffix = f"_{sensor}" if sensor else ""
            raise TexrelError(f"{self._scene(scene_id) / f'{name}{suffix}.json'}: no image {im_id}")
        return table[str(im_id)]

    @lru_cache(maxsize=1)  # noqa: B019
    def models_info(self) -> dict[int, dict]:
        """``models/models_info.json`` keyed by obj_id."""
        return {int(k): v for k, v in read_json(self.root / "models" / "models_info.json").items()}

    def model(self, obj_id: int) -> dict[str, np.ndarray]:
        """An object's ``models/obj_XXXXXX.ply`` (see :func:`texrel.bop.read_model_ply`)."""
        path = self.root / "models" / f"obj_{obj_id:06d}.ply"
        if not path.exists():
            raise TexrelError(f"{path}: missing model")
        return read_model_ply(path)

    def obj_ids(self, scene_id: int, im_id: int) -> list[int]:
        """The obj_ids of an image's ground-truth instances (from its first sensor)."""
        sensor = self.sensors(scene_id)[0]
        return [int(g["obj_id"]) for g in self._entry(scene_id, "scene_gt", sensor, im_id)]

    def read_lighting(self, scene_id: int, im_id: int) -> str:
        """The lighting an image was taken under (``unknown`` if not recorded)."""
        sensor = self.sensors(scene_id)[0]
        return self._entry(scene_id, "scene_camera", sensor, im_id).get("lighting", "unknown")

    def read(self, scene_id: int, im_id: int, kinds=None, masks: bool = True) -> Sample:
        """Read image ``im_id`` of scene ``scene_id``.

        Parameters
        ----------
        scene_id, im_id : int
        kinds : collection of str, optional
            Only the sensors of these view kinds (``rgbd``, ``stereo-left``,
            ``stereo-right``); default every sensor.
        masks : bool
            Read the ground-truth instance masks (else ``truth.masks`` is empty).
        """
        import cv2

        folder = self._scene(scene_id)
        views, instances, objects = [], {}, None
        lighting = "unknown"
        for sensor in self.sensors(scene_id):
            sub = f"_{sensor}" if sensor else ""
            cam_json = folder / f"scene_camera{sub}.json"
            entry = self._entry(scene_id, "scene_camera", sensor, im_id)
            kind = entry.get("kind", "rgbd")
            if kinds is not None and kind not in kinds:
                continue
            try:
                K = np.asarray(entry["cam_K"], np.float64).reshape(3, 3)
                R = entry.get("cam_R_w2c", np.eye(3).ravel().tolist())
                t = entry.get("cam_t_w2c", [0.0, 0.0, 0.0])
                scale = float(entry.get("depth_scale", 1.0))
            except (KeyError, ValueError) as exc:
                raise TexrelError(f"{cam_json}: image {im_id}: bad camera entry ({exc})") from None
            bgr = _read_image(folder / f"rgb{sub}" / f"{im_id:06d}.png", cv2.IMREAD_COLOR)
            rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
            h, w = rgb.shape[:2]
            camera = Camera(sensor or "camera", K, w, h, invert_pose(_pose(R, t)))
            depth_file = folder / f"depth{sub}" / f"{im_id:06d}.png"
            depth = read_depth(depth_file, scale) if kind == "rgbd" else None
            meta = {k: v for k, v in entry.items() if k in ("exposure",)}
            views.append(View(camera, rgb, depth, kind, meta))
            lighting = entry.get("lighting", lighting)
            gts = self._entry(scene_id, "scene_gt", sensor, im_id)
            if masks:
                instance = np.zeros((h, w), np.int32)
                for k in range(len(gts)):
                    mask_file = folder / f"mask_visib{sub}" / f"{im_id:06d}_{k:06d}.png"
                    instance[_read_image(mask_file, cv2.IMREAD_GRAYSCALE) > 0] = k + 1
                instances[camera.name] = instance
            if objects is None:
                objects = tuple(
                    ObjectPose(
                        g["obj_id"],
                        camera.world_from_camera @ _pose(g["cam_R_m2c"], g["cam_t_m2c"]),
                    )
                    for g in gts
                )
        checker_file = folder / "scene_checker.json"
        checker = None
        if checker_file.exists():
            c = read_json(checker_file)
            checker = CheckerGeometry(np.asarray(c["world_from_checker"]).reshape(4, 4), c["scale"])
        capture = Capture(tuple(views), lighting, checker)
        return Sample(scene_id, im_id, capture, GroundTruth(objects or (), instances))

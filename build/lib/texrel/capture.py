"""What the cell's sensors deliver at one instant, and its ground truth (paper §III-B, C).

A :class:`Capture` holds the views of the cell's sensors (the paper's three
heads): one RGBD view per Kinect and a left/right view per stereo pair, the
lighting condition and,
when one lies in the scene, the geometry of the ColorChecker used for colour
calibration. :class:`GroundTruth` holds what only a simulator (or a careful
annotator) knows: which object sits where, and which pixels it covers.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from texrel.camera import Camera, as_pose, frozen, transform_points, undistort
from texrel.errors import TexrelError

__all__ = [
    "CHECKER_BOARD_SIZE",
    "CHECKER_COLS",
    "CHECKER_PATCH_PITCH",
    "CHECKER_PATCH_SIZE",
    "CHECKER_ROWS",
    "VIEW_KINDS",
    "Capture",
    "CheckerGeometry",
    "GroundTruth",
    "ObjectPose",
    "View",
]

VIEW_KINDS = ("rgbd", "stereo-left", "stereo-right")

# ColorChecker Classic 24 at scale 1: 4 rows x 6 columns of square patches on a
# 279 x 216 mm board. Patch index = row * 6 + column, in colour-science's order
# (row 0: dark skin ... bluish green; row 3: white 9.5 ... black 2).
CHECKER_ROWS, CHECKER_COLS = 4, 6
CHECKER_BOARD_SIZE = (0.279, 0.216)
CHECKER_PATCH_SIZE = 0.040
CHECKER_PATCH_PITCH = 0.045


@dataclass(frozen=True, eq=False)
class View:
    """One camera's image at one instant.

    Attributes
    ----------
    camera : Camera
    rgb : (H, W, 3) uint8
        sRGB colour image.
    depth : (H, W) float32 or None
        Planar depth z in metres, NaN where invalid. Required for ``rgbd``
        views; stereo views may carry an SGBM reconstruction or nothing.
    kind : str
        One of ``rgbd``, ``stereo-left``, ``stereo-right``.
    metadata : mapping
        Free-form facts about the view (exposure, sensor settings, ...).
    """

    camera: Camera
    rgb: np.ndarray
    depth: np.ndarray | None = None
    kind: str = "rgbd"
    metadata: Mapping = field(default_factory=dict)

    def __post_init__(self):
        cam = self.camera
        where = f"view {cam.name!r}"
        if self.kind not in VIEW_KINDS:
            raise TexrelError(f"{where}: kind must be one of {VIEW_KINDS}, got {self.kind!r}")
        rgb = np.asarray(self.rgb)
        if rgb.dtype != np.uint8 or rgb.shape != (cam.height, cam.width, 3):
            raise TexrelError(
                f"{where}: rgb must be uint8 of shape {(cam.height, cam.width, 3)}, "
                f"got {rgb.dtype} {rgb.shape}"
            )
        object.__setattr__(self, "rgb", frozen(rgb))
        if self.depth is None:
            if self.kind == "rgbd":
                raise TexrelError(f"{where}: an rgbd view needs a depth image")
        else:
            depth = np.asarray(self.depth)
            if depth.dtype != np.float32 or depth.shape != (cam.height, cam.width):
                raise TexrelError(
                    f"{where}: depth must be float32 of shape {(cam.height, cam.width)}, "
                    f"got {depth.dtype} {depth.shape}"
                )
            if np.any(depth <= 0) or np.any(np.isinf(depth)):
                raise TexrelError(f"{where}: depth must be > 0 and finite, or NaN where invalid")
            object.__setattr__(self, "depth", frozen(depth))
        object.__setattr__(self, "metadata", MappingProxyType(dict(self.metadata)))

    @property
    def name(self) -> str:
        """The camera's name."""
        return self.camera.name

    def undistorted(self) -> View:
        """This view as an ideal pinhole camera would see it: its colour and
        depth undistorted with the Brown–Conrady coefficients in its metadata
        (``dist_coeffs``, OpenCV's order), which the result no longer carries;
        the view itself when it has none."""
        coeffs = self.metadata.get("dist_coeffs")
        if coeffs is None:
            return self
        K = self.camera.K
        depth = None if self.depth is None else undistort(self.depth, K, coeffs, True)
        meta = {k: v for k, v in self.metadata.items() if k != "dist_coeffs"}
        return View(self.camera, undistort(self.rgb, K, coeffs), depth, self.kind, meta)

    def points(self) -> np.ndarray:
        """(H, W, 3) float64 world points of the depth image, NaN where invalid."""
        if self.depth is None:
            raise TexrelError(f"view {self.name!r}: has no depth")
        return self.camera.backproject(self.depth)


@dataclass(frozen=True, eq=False)
class CheckerGeometry:
    """Where a ColorChecker Classic 24 lies in the world.

    Checker frame: origin at the board centre, x along the long side (columns),
    y along the short side (rows, row 0 at -y), z out of the patch face.

    Attributes
    ----------
    world_from_checker : (4, 4) float64
    scale : float
        1 for the real chart; patch size, pitch and board scale with it.
    """

    world_from_checker: np.ndarray
    scale: float = 1.0

    def __post_init__(self):
        object.__setattr__(
            self, "world_from_checker", as_pose(self.world_from_checker, "checker pose")
        )
        if not np.isfinite(self.scale) or self.scale <= 0:
            raise TexrelError(f"checker scale must be > 0, got {self.scale!r}")
        object.__setattr__(self, "scale", float(self.scale))

    @property
    def patch_size(self) -> float:
        """Side of one square patch in metres."""
        return CHECKER_PATCH_SIZE * self.scale

    @property
    def board_size(self) -> tuple[float, float]:
        """(long, short) side of the board in metres."""
        return (CHECKER_BOARD_SIZE[0] * self.scale, CHECKER_BOARD_SIZE[1] * self.scale)

    @property
    def normal(self) -> np.ndarray:
        """(3,) float64 unit normal of the patch face in the world frame."""
        return self.world_from_checker[:3, 2].copy()

    def patch_centres_local(self) -> np.ndarray:
        """(24, 3) float64 patch centres in the checker frame, colour-science order."""
        row, col = np.divmod(np.arange(CHECKER_ROWS * CHECKER_COLS), CHECKER_COLS)
        pitch = CHECKER_PATCH_PITCH * self.scale
        x = (col - (CHECKER_COLS - 1) / 2) * pitch
        y = (row - (CHECKER_ROWS - 1) / 2) * pitch
        return np.stack([x, y, np.zeros_like(x)], axis=1)

    @property
    def centres(self) -> np.ndarray:
        """(24, 3) float64 patch centres in the world frame, colour-science order."""
        return transform_points(self.world_from_checker, self.patch_centres_local())

    def board_corners(self) -> np.ndarray:
        """(4, 3) float64 corners of the board in the world frame."""
        hx, hy = self.board_size[0] / 2, self.board_size[1] / 2
        local = np.array([[-hx, -hy, 0], [hx, -hy, 0], [hx, hy, 0], [-hx, hy, 0]])
        return transform_points(self.world_from_checker, local)


def _stereo_pair_name(name: str, kind: str) -> str:
    suffix = "_left" if kind == "stereo-left" else "_right"
    if not name.endswith(suffix):
        raise TexrelError(f"view {name!r}: a {kind} camera's name must end in {suffix!r}")
    return name[: -len(suffix)]


@dataclass(frozen=True, eq=False)
class Capture:
    """All views of one instant.

    Stereo views pair up by name: ``<pair>_left`` (kind ``stereo-left``) with
    ``<pair>_right`` (kind ``stereo-right``).

    Attributes
    ----------
    views : tuple of View
        Camera names are unique.
    lighting : str
        Name of the lighting condition (``standard``, ``dark``, ``bright``, ...).
    checker : CheckerGeometry or None
        The colour checker in the scene, if any.
    workspace : tuple of Camera or None
        The depth cameras whose common view of the table is the workspace
        (§III-B), when it is not that of the capture's RGBD views: a capture
        of some of a cell's views (an ablation, a read of a few sensors)
        keeps its cell's workspace.
    """

    views: tuple[View, ...]
    lighting: str
    checker: CheckerGeometry | None = None
    workspace: tuple[Camera, ...] | None = None

    def __post_init__(self):
        views = tuple(self.views)
        if not views:
            raise TexrelError("capture: has no views")
        names = [v.name for v in views]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise TexrelError(f"capture: duplicate camera names {dup}")
        sides: dict[str, set[str]] = {}
        for v in views:
            if v.kind != "rgbd":
                sides.setdefault(_stereo_pair_name(v.name, v.kind), set()).add(v.kind)
        for pair, kinds in sides.items():
            if len(kinds) != 2:
                raise TexrelError(f"capture: stereo pair {pair!r} lacks its other camera")
        object.__setattr__(self, "views", views)

    def undistorted(self) -> Capture:
        """Every view undistorted (:meth:`View.undistorted`)."""
        views = tuple(v.undistorted() for v in self.views)
        return Capture(views, self.lighting, self.checker, self.workspace)

    def view(self, name: str) -> View:
        """The view of camera ``name``."""
        for v in self.views:
            if v.name == name:
                return v
        raise TexrelError(f"capture: no view named {name!r}; have {[v.name for v in self.views]}")

    @property
    def rgbd_views(self) -> tuple[View, ...]:
        """The RGBD (Kinect) views, in capture order."""
        return tuple(v for v in self.views if v.kind == "rgbd")

    def stereo_pairs(self) -> dict[str, tuple[View, View]]:
        """Stereo pairs by pair name: ``{pair: (left, right)}``, in capture order."""
        pairs: dict[str, dict[str, View]] = {}
        for v in self.views:
            if v.kind != "rgbd":
                pairs.setdefault(_stereo_pair_name(v.name, v.kind), {})[v.kind] = v
        return {p: (s["stereo-left"], s["stereo-right"]) for p, s in pairs.items()}


@dataclass(frozen=True, eq=False)
class ObjectPose:
    """One object instance: BOP ``obj_id`` (1-based) and ``world_from_object`` (4, 4)."""

    obj_id: int
    world_from_object: np.ndarray

    def __post_init__(self):
        if isinstance(self.obj_id, bool) or not isinstance(self.obj_id, int | np.integer):
            raise TexrelError(f"obj_id must be an integer, got {self.obj_id!r}")
        if self.obj_id < 1:
            raise TexrelError(f"obj_id must be >= 1 (BOP ids are 1-based), got {self.obj_id}")
        object.__setattr__(self, "obj_id", int(self.obj_id))
        object.__setattr__(
            self,
            "world_from_object",
            as_pose(self.world_from_object, f"object {self.obj_id}: world_from_object"),
        )


@dataclass(frozen=True, eq=False)
class GroundTruth:
    """Known truth of a capture.

    Attributes
    ----------
    objects : tuple of ObjectPose
        Instances in the scene; instance index ``k`` (1-based) is ``objects[k - 1]``.
    masks : mapping of str to (H, W) int32
        Per camera name, the instance map: 0 = background, table or checker,
        ``k`` = visible pixels of instance ``k``.
    """

    objects: tuple[ObjectPose, ...]
    masks: Mapping[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self):
        objects = tuple(self.objects)
        masks = {}
        for name, mask in dict(self.masks).items():
            mask = np.asarray(mask)
            if mask.dtype != np.int32 or mask.ndim != 2:
                raise TexrelError(
                    f"ground truth mask {name!r}: must be a 2-D int32 array, "
                    f"got {mask.dtype} {mask.shape}"
                )
            if mask.size and (mask.min() < 0 or mask.max() > len(objects)):
                raise TexrelError(
                    f"ground truth mask {name!r}: values must lie in 0..{len(objects)}, "
                    f"got {mask.min()}..{mask.max()}"
                )
            masks[name] = frozen(mask)
        object.__setattr__(self, "objects", objects)
        object.__setattr__(self, "masks", MappingProxyType(masks))

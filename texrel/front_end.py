"""From a capture to the signatures of the objects on its table: the
recognition front end (paper §III-A, Fig. 2; §III-C–G).

Per view: colour calibration on the checker (§III-C), then texlets of each
object's cluster (§III-A, D); the views' texlets are fused and described by
the feature spec's histograms (§III-E–G). :func:`table_objects` is the one
front end: recognition (:meth:`texrel.recognize.Model.recognise`), pose
estimation (:func:`texrel.pose.estimate`), training and the feature cache
of the evaluation all read a capture's objects through it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from texrel.camera import Camera
from texrel.capture import Capture, View
from texrel.clouds import fuse_clouds, view_cloud
from texrel.colour import (
    calibrate,
    can_calibrate,
    check_method,
    correct_colours,
    patches_in_frame,
    patches_seen,
    read_patches,
    uncalibrated,
)
from texrel.defaults import CALIBRATION, SEGMENTATION
from texrel.errors import TexrelError
from texrel.features import DEFAULT, FeatureSpec
from texrel.segmentation import Cluster, segment
from texrel.stereo import sgbm_depth
from texrel.texlets import Texlets, extract, fuse

__all__ = [
    "SENSOR_KINDS",
    "Settings",
    "TableObject",
    "ViewTexlets",
    "corrected",
    "describe",
    "sensor_views",
    "signature",
    "table_objects",
    "texlets_of",
    "view_calibration",
    "workspace",
]


SENSOR_KINDS = {"kinect": ("rgbd",), "stereo": ("stereo-left", "stereo-right")}


@dataclass(frozen=True)
class Settings:
    """How objects are described: ``sensor`` (``kinect`` or ``stereo``), the
    ``views`` to use (RGBD view or stereo pair names; empty = all), whether to
    ``calibrate`` colours, the feature ``spec`` and the ``calibration`` method
    (see :mod:`texrel.colour`)."""

    sensor: str = "kinect"
    views: tuple[str, ...] = ()
    calibrate: bool = True
    spec: FeatureSpec = field(default=DEFAULT)
    calibration: str = CALIBRATION

    def __post_init__(self):
        check_method(self.calibration)

    @property
    def kinds(self) -> tuple[str, ...]:
        """The view kinds the sensor's depth comes from (what a dataset read needs)."""
        if self.sensor not in SENSOR_KINDS:
            raise TexrelError(f"sensor must be kinect or stereo, got {self.sensor!r}")
        return SENSOR_KINDS[self.sensor]

    def view_names(self) -> set[str] | None:
        """The camera names the chosen ``views`` need read (None: every camera
        of the sensor): an RGBD view's own name; a stereo pair ``p`` (or its
        left camera ``p_left``) as ``p_left`` and ``p_right``, by the stereo
        naming rule of :class:`~texrel.capture.Capture`."""
        if not self.views:
            return None
        if self.kinds == SENSOR_KINDS["kinect"]:
            return set(self.views)
        pairs = {v.removesuffix("_left") for v in self.views}
        return {f"{p}_{side}" for p in pairs for side in ("left", "right")}

    def to_dict(self) -> dict:
        return {
            "sensor": self.sensor,
            "views": list(self.views),
            "calibrate": self.calibrate,
            "spec": self.spec.to_dict(),
            "calibration": self.calibration,
        }

    @staticmethod
    def from_dict(d: dict) -> Settings:
        return Settings(
            d["sensor"],
            tuple(d["views"]),
            bool(d["calibrate"]),
            FeatureSpec.from_dict(d["spec"]),
            d.get("calibration", "paper"),  # files written before the linear method
        )


def sensor_views(capture: Capture, settings: Settings) -> list[View]:
    """The depth-carrying views of the chosen sensor and views (stereo depth by SGBM).

    ``settings.views`` names RGBD views, stereo pairs or their left cameras.
    """
    pairs = capture.stereo_pairs()
    rgbd = settings.kinds == SENSOR_KINDS["kinect"]
    if rgbd:  # each source by the names that choose it
        sources = {v.name: {v.name} for v in capture.rgbd_views}
    else:
        sources = {pair: {pair, left.name} for pair, (left, _) in pairs.items()}
    what = "RGBD views" if rgbd else "stereo pairs"
    unknown = sorted(set(settings.views) - set().union(*sources.values()))
    if not sources or unknown:
        named = f" {unknown}" if unknown else ""
        raise TexrelError(f"capture has no {what}{named}; it has {sorted(sources)}")
    wanted = set(settings.views)
    chosen = [k for k, names in sources.items() if not wanted or names & wanted]
    if rgbd:
        return [capture.view(name) for name in chosen]
    return [
        View(pairs[p][0].camera, pairs[p][0].rgb, sgbm_depth(*pairs[p]), "rgbd") for p in chosen
    ]


def workspace(capture: Capture, settings: Settings) -> tuple[Camera, ...]:
    """The cameras bounding the workspace of the chosen sensor (§III-B):
    the capture's own (``Capture.workspace``), else every RGBD camera, or
    every stereo pair's left camera, of the capture, whichever views are chosen."""
    if capture.workspace is not None:
        return capture.workspace
    if settings.kinds == SENSOR_KINDS["kinect"]:
        return tuple(v.camera for v in capture.rgbd_views)
    return tuple(left.camera for left, _ in capture.stereo_pairs().values())


def view_calibration(view: View, checker, method: str):
    """The ``method`` colour calibration of a view on the checker (§III-C),
    fitted to the patches it sees (objects may stand before some:
    :func:`patches_seen`); None when the checker is not fully in its frame
    or too few patches are seen (:func:`texrel.colour.can_calibrate`)."""
    if checker is None or not patches_in_frame(view, checker).all():
        return None
    seen = patches_seen(view, checker)
    if not can_calibrate(seen, method):
        return None
    return calibrate(read_patches(view, checker), method, seen)


def corrected(texlets: Texlets, calibration) -> Texlets:
    """Texlets with their mean colours corrected by a calibration (None: as they are).

    The texlet's mean colour is corrected: for the paper's affine map this
    equals averaging the corrected pixels, for the linear one on a uniform patch.
    """
    if calibration is None or not len(texlets):
        return texlets
    return Texlets(texlets.pts, texlets.normals, correct_colours(texlets.rgb, calibration))


@dataclass(frozen=True, eq=False)
class ViewTexlets:
    """One view's texlets of an object: ``raw`` (the camera's colours) and
    the ``calibration`` that corrects them (None: uncorrected)."""

    name: str
    raw: Texlets
    calibration: object | None = None

    @property
    def texlets(self) -> Texlets:
        """The texlets with corrected colours."""
        return corrected(self.raw, self.calibration)


@dataclass(frozen=True, eq=False)
class TableObject:
    """One cluster of a table: its masks (None when read back from a store),
    each view's texlets with its calibration and, when asked for, its fused
    ``cloud`` (see :mod:`texrel.clouds`)."""

    cluster: Cluster | None
    views: tuple[ViewTexlets, ...]
    cloud: Texlets | None = None

    @cached_property
    def texlets(self) -> Texlets:
        """The views' calibrated texlets fused (§III-D)."""
        return fuse(v.texlets for v in self.views)


def table_objects(
    capture: Capture,
    settings: Settings,
    limit: int | None = None,
    clouds: bool = False,
    segmentation: str = SEGMENTATION,
    points: dict | None = None,
) -> list[TableObject]:
    """Every object on the table with its calibrated, fused texlets: the
    recognition front end (§III-A, C, D), from a capture to texlets.

    Parameters
    ----------
    capture : Capture
        Its lighting, checker and workspace (that of every depth camera of
        the sensor, however few views are chosen: :func:`workspace`) serve
        every chosen view.
    settings : Settings
        Only the chosen sensor's chosen views are undistorted, segmented,
        calibrated and fused.
    limit : int, optional
        Keep only this many clusters, largest first.
    clouds : bool
        Also build each object's point cloud (for pose estimation).
    segmentation : {"euclidean", "regions"}
        How the table is segmented (:func:`texrel.segmentation.segment`).
    points : dict, optional
        View name -> :meth:`View.points` of the views already lifted; the
        views this call lifts are added, so that one lift serves several
        choices of views on one capture.

    Returns
    -------
    list of TableObject, largest cluster first; empty for an empty table.
    A view whose checker objects hide (too few patches seen) keeps its
    colours uncalibrated; one that sees enough is calibrated on those.

    Raises
    ------
    TexrelError
        When calibrating and a view's checker is out of its frame.
    """
    views = sensor_views(capture.undistorted(), settings)
    lifted = {} if points is None else points
    for v in views:
        if v.name not in lifted:
            lifted[v.name] = v.points()
    points = {v.name: lifted[v.name] for v in views}
    only = Capture(tuple(views), capture.lighting, capture.checker, workspace(capture, settings))
    clusters = segment(only, points=points, method=segmentation)[:limit]
    calibrations = dict.fromkeys((v.name for v in views), None)
    if settings.calibrate and clusters:
        if capture.checker is None:
            raise TexrelError(
                "colour calibration needs the checker's geometry (scene_checker.json); "
                "the capture has none (calibrate=False; texrel train --no-calibration)"
            )
        for view in views:
            # a checker out of frame is the cell's fault; one that objects on
            # this table hide (too few patches seen) leaves the view's colours
            # as they are
            if not patches_in_frame(view, capture.checker).all():
                raise TexrelError(uncalibrated(view.name))
            calibrations[view.name] = view_calibration(view, capture.checker, settings.calibration)
    out = []
    for cl in clusters:
        parts = tuple(
            ViewTexlets(
                v.name,
                extract(v, cl.masks[v.name], points=points[v.name]),
                calibrations[v.name],
            )
            for v in views
        )
        cloud = None
        if clouds:
            cloud = fuse_clouds(
                [
                    view_cloud(v, cl.masks[v.name], points[v.name], calibrations[v.name])
                    for v in views
                    if cl.masks[v.name].any()
                ]
            )
        out.append(TableObject(cl, parts, cloud))
    return out


def texlets_of(capture: Capture, settings: Settings, cluster: int = 0) -> Texlets | None:
    """The fused texlets of one object of a capture, None when nothing is on the table.

    Parameters
    ----------
    capture : Capture
    settings : Settings
    cluster : int
        Which cluster, largest first.
    """
    objects = table_objects(capture, settings, limit=cluster + 1)
    return objects[cluster].texlets if cluster < len(objects) else None


def signature(texlets: Texlets, settings: Settings) -> np.ndarray | None:
    """The signature of fused texlets, (spec.size,) float64; None below two texlets."""
    if len(texlets) < 2:
        return None
    return settings.spec.signature(texlets.pts, texlets.normals, texlets.rgb)


def describe(capture: Capture, settings: Settings, cluster: int = 0) -> np.ndarray | None:
    """The object's signature, (spec.size,) float64, or None when there is no object."""
    texlets = texlets_of(capture, settings, cluster)
    return None if texlets is None else signature(texlets, settings)

"""Rendering: what each camera of the cell sees, with ground truth (paper §III-B).

One protocol, :class:`Renderer`, and three backends behind
:func:`create_renderer`: ``raycast`` (Open3D/Embree rays, numpy shading; the
default), ``pybullet`` (TinyRenderer) and ``mitsuba`` (Mitsuba 3 path
tracing). A backend is imported only when asked for, so a missing one fails
with a one-line error when used and never at ``import sim``.

Every backend returns, per camera, linear RGB radiance, planar depth z (m,
NaN where nothing is hit), surface normals and an instance map, all in the
OpenCV frame of the :class:`~texrel.camera.Camera`.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from sim.cell_spec import CellSpec, LightingSpec
from sim.objects import ObjectSpec
from sim.sensor_specs import BoardSpec
from sim.spectra import WAVELENGTHS
from texrel.camera import Camera, as_pose
from texrel.errors import TexrelError

__all__ = [
    "BACKENDS",
    "RenderOutput",
    "RenderScene",
    "Renderer",
    "SceneObject",
    "create_renderer",
]

BACKENDS = {
    "raycast": ("sim.render.raycast", "RaycastRenderer"),
    "pybullet": ("sim.render.pybullet", "PybulletRenderer"),
    "mitsuba": ("sim.render.mitsuba", "MitsubaRenderer"),
}


@dataclass(frozen=True, eq=False)
class SceneObject:
    """An object instance placed in the world (instance index = position + 1)."""

    spec: ObjectSpec
    world_from_object: np.ndarray

    def __post_init__(self):
        object.__setattr__(
            self, "world_from_object", as_pose(self.world_from_object, f"object {self.spec.id}")
        )


@dataclass(frozen=True, eq=False)
class RenderScene:
    """Everything a renderer needs: the cell (table, checker), a lighting preset
    and the placed objects; ``chart`` (24, L), when given, replaces the
    checker's patch reflectances (a test chart of other samples, in chart
    order); ``board``, when given, is the calibration recipe's checkerboard,
    held in its pose ``board_pose``. Renderers may cache work per scene object."""

    cell: CellSpec
    lighting: LightingSpec
    objects: tuple[SceneObject, ...] = ()
    chart: np.ndarray | None = None
    board: BoardSpec | None = None
    board_pose: int = 0

    def __post_init__(self):
        if self.chart is not None and np.shape(self.chart) != (24, len(WAVELENGTHS)):
            raise TexrelError(
                f"chart: expected (24, {len(WAVELENGTHS)}) reflectances, got {np.shape(self.chart)}"
            )


@dataclass(frozen=True, eq=False)
class RenderOutput:
    """One camera's rendering.

    Attributes
    ----------
    rgb : (H, W, 3) float32
        What the camera's three channels receive (0 where nothing is hit):
        linear sRGB radiance in the RGB colour model; in the spectral model
        radiance weighted by the camera's sensitivities (its raw signal
        before exposure, :mod:`sim.spectra`).
    depth : (H, W) float32
        Planar depth z in metres, NaN where nothing is hit.
    normals : (H, W, 3) float32
        Unit surface normals in the camera frame, facing the camera; 0 where
        nothing is hit.
    instances : (H, W) int32
        0 for background, table and checker; k for object instance k.
    ir, specular : (H, W) float32 or None
        Each surface's near-infrared reflectance at the Kinect projector's
        830 nm (:attr:`sim.render.scene.Part.ir`) and its Blinn-Phong
        specular weight, 0 where nothing is hit; None when the backend does
        not give them.
    """

    rgb: np.ndarray
    depth: np.ndarray
    normals: np.ndarray
    instances: np.ndarray
    ir: np.ndarray | None = None
    specular: np.ndarray | None = None

    def __post_init__(self):
        h, w = self.depth.shape
        extra = tuple((a, np.float32, (h, w)) for a in (self.ir, self.specular) if a is not None)
        checks = (
            (self.rgb, np.float32, (h, w, 3)),
            (self.depth, np.float32, (h, w)),
            (self.normals, np.float32, (h, w, 3)),
            (self.instances, np.int32, (h, w)),
            *extra,
        )
        for arr, dtype, shape in checks:
            if arr.dtype != dtype or arr.shape != shape:
                raise TexrelError(
                    f"render output: expected {dtype} {shape}, got {arr.dtype} {arr.shape}"
                )


class Renderer(Protocol):
    """A render backend; ``concurrent``: after ``prepare(scene)``, it may
    render several cameras of that scene at once from threads."""

    name: str
    concurrent: bool

    def prepare(self, scene: RenderScene) -> None:
        """Build what rendering ``scene`` needs (once per scene)."""
        ...

    def render(self, scene: RenderScene, camera: Camera) -> RenderOutput:
        """Render ``scene`` as ``camera`` sees it."""
        ...


def create_renderer(name: str, **options) -> Renderer:
    """Instantiate the backend ``name`` (``raycast``, ``pybullet`` or ``mitsuba``).

    Raises
    ------
    TexrelError
        For an unknown backend, or one whose library cannot be imported.
    """
    if name not in BACKENDS:
        raise TexrelError(f"unknown render backend {name!r}; choose one of {list(BACKENDS)}")
    module, cls = BACKENDS[name]
    try:
        backend = importlib.import_module(module)
    except ImportError as exc:
        raise TexrelError(f"render backend {name!r} is not installed ({exc})") from None
    return getattr(backend, cls)(**options)

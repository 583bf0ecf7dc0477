"""The Mitsuba 3 backend: path-traced colour plus an AOV pass for ground truth.

``llvm_ad_rgb`` when a usable libLLVM is present (LLVM 19; set
``DRJIT_LIBLLVM_PATH`` to override), else ``scalar_rgb``. Colour: a path
tracer with the preset's lights (point lights, area lights as emitting
squares facing down, the ambient term as a constant environment), in
Mitsuba's RGB mode so blackbody colours enter as linear sRGB. Ground truth:
an AOV pass at one sample per pixel gives the world position (planar depth
follows exactly, with no near-clip offset), the geometric normal and the
shape index; shape indices differ between variants, so each is matched to
its surface by where its hits lie.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
import trimesh

from sim.defaults import LLVM_LIBRARY, MITSUBA_FAR, MITSUBA_MAX_DEPTH, MITSUBA_NEAR, MITSUBA_SPP
from sim.lighting import kelvin_to_rgb
from sim.render import RenderOutput, RenderScene
from sim.render.scene import Part, scene_parts
from texrel.bop import write_model_ply
from texrel.camera import Camera
from texrel.errors import TexrelError

os.environ.setdefault("DRJIT_LIBLLVM_PATH", LLVM_LIBRARY)
import mitsuba as mi

__all__ = ["MitsubaRenderer", "choose_variant"]

MI_FROM_CV = np.diag([-1.0, -1.0, 1.0, 1.0])  # Mitsuba cameras: x left, y up, z forward


def choose_variant() -> str:
    """``llvm_ad_rgb`` if it initialises here, else ``scalar_rgb``."""
    if Path(os.environ["DRJIT_LIBLLVM_PATH"]).is_file():
        try:
            mi.set_variant("llvm_ad_rgb")
            return "llvm_ad_rgb"
        except (ImportError, RuntimeError):
            pass
    mi.set_variant("scalar_rgb")
    return "scalar_rgb"


def _write_ply(path: Path, part: Part) -> None:
    mesh = trimesh.Trimesh(part.vertices, part.faces, process=False)
    write_model_ply(path, part.vertices, part.faces, mesh.vertex_normals)  # the BSDF colours it


class MitsubaRenderer:
    """Mitsuba 3 backend.

    Parameters
    ----------
    spp : int
        Samples per pixel of the colour pass.
    variant : str or None
        A Mitsuba variant; None picks :func:`choose_variant`.
    """

    name = "mitsuba"

    def __init__(self, spp: int = MITSUBA_SPP, variant: str | None = None):
        if variant is None:
            self.variant = choose_variant()
        else:
            try:
                mi.set_variant(variant)
            except (ImportError, AttributeError, RuntimeError) as exc:
                raise TexrelError(f"mitsuba variant {variant!r} is not available ({exc})") from None
            self.variant = variant
        self.spp = int(spp)
        self._scene: RenderScene | None = None

    def prepare(self, scene: RenderScene) -> None:
        """Turn the scene's surfaces into Mitsuba shapes (done once per scene)."""
        if scene is self._scene:
            return
        self._parts = scene_parts(scene)
        shapes, emitters = {}, {}
        with tempfile.TemporaryDirectory(prefix="texrel-mitsuba-") as tmp:
            for k, part in enumerate(self._parts):
                path = Path(tmp) / f"part{k:04d}.ply"
                _write_ply(path, part)
                shapes[f"part{k:04d}"] = {
                    "type": "ply",
                    "filename": str(path),
                    "face_normals": True,
                    "bsdf": {
                        "type": "diffuse",
                        "reflectance": {"type": "rgb", "value": part.mean_albedo.tolist()},
                    },
                }
            lighting = scene.lighting
            ambient = lighting.ambient_intensity * kelvin_to_rgb(lighting.ambient_temperature)
            emitters["ambient"] = {
                "type": "constant",
                "radiance": {"type": "rgb", "value": ambient.tolist()},
            }
            for j, light in enumerate(lighting.lights):
                rgb = (light.intensity * kelvin_to_rgb(light.temperature)).tolist()
                if light.kind == "point":
                    emitters[f"light{j}"] = {
                        "type": "point",
                        "position": list(light.position),
                        "intensity": {"type": "rgb", "value": rgb},
                    }
                else:
                    h = light.size / 2
                    to_world = (
                        mi.ScalarTransform4f.translate(list(light.position))
                        @ mi.ScalarTransform4f.scale([h, h, 1.0])
                        @ mi.ScalarTransform4f.rotate([1, 0, 0], 180)
                    )  # face down
                    emitters[f"light{j}"] = {
                        "type": "rectangle",
                        "to_world": to_world,
                        "emitter": {"type": "area", "radiance": {"type": "rgb", "value": rgb}},
                    }
            self._colour = mi.load_dict(
                {
                    "type": "scene",
                    **shapes,
                    **emitters,
                    "integrator": {"type": "path", "max_depth": MITSUBA_MAX_DEPTH},
                }
            )
            self._aov = mi.load_dict(
                {
                    "type": "scene",
                    **shapes,
                    "integrator": {
                        "type": "aov",
                        "aovs": "pos:position,nn:geo_normal,si:shape_index",
                    },
                }
            )
        self._scene = scene

    def _sensor(self, camera: Camera, spp: int):
        K, w, h = camera.K, camera.width, camera.height
        if not np.isclose(K[0, 0], K[1, 1]) or K[0, 1] != 0:
            raise TexrelError(
                f"camera {camera.name!r}: the mitsuba backend needs fx = fy and no skew"
            )
        fov = np.degrees(2 * np.arctan(h / (2 * K[1, 1])))
        to_world = mi.ScalarTransform4f((camera.world_from_camera @ MI_FROM_CV).tolist())
        return mi.load_dict(
            {
                "type": "perspective",
                "fov_axis": "y",
                "fov": float(fov),
                "principal_point_offset_x": float(((w - 1) / 2 - K[0, 2]) / w),
                "principal_point_offset_y": float(((h - 1) / 2 - K[1, 2]) / h),
                "near_clip": MITSUBA_NEAR,
                "far_clip": MITSUBA_FAR,
                "to_world": to_world,
                "film": {
                    "type": "hdrfilm",
                    "width": w,
                    "height": h,
                    "pixel_format": "rgb",
                    "rfilter": {"type": "box"},
                },
                # one sample: the pixel centre, where the other backends sample too
                "sampler": {"type": "stratified", "sample_count": spp, "jitter": spp > 1},
            }
        )

    def _instances(self, pos: np.ndarray, index: np.ndarray) -> np.ndarray:
        """Instance map from the AOV pass.

        Mitsuba may merge meshes that share a material into one shape, and
        numbers shapes differently per variant, so a shape index is matched to
        the surface its hits lie on; where hits of one index lie on several
        surfaces, each pixel takes the surface closest to its hit.
        """
        import open3d as o3d

        rays = o3d.t.geometry.RaycastingScene()
        for part in self._parts:
            rays.add_triangles(
                o3d.core.Tensor(part.vertices.astype(np.float32)),
                o3d.core.Tensor(part.faces.astype(np.uint32)),
            )
        instance_of = np.array([p.instance for p in self._parts], np.int32)

        def closest(sel):
            probe = o3d.core.Tensor(flat_pos[sel].astype(np.float32))
            return rays.compute_closest_points(probe)["geometry_ids"].numpy().astype(np.int64)

        out = np.zeros(index.size, np.int32)
        flat_pos, flat_index = pos.reshape(-1, 3), index.reshape(-1)
        for value in np.unique(flat_index[flat_index > 0]):
            sel = np.flatnonzero(flat_index == value)
            ids = closest(sel[:: max(1, len(sel) // 64)])
            if np.all(ids == ids[0]):
                out[sel] = instance_of[ids[0]]
            else:
                out[sel] = instance_of[closest(sel)]
        return out.reshape(index.shape)

    def render(self, scene: RenderScene, camera: Camera) -> RenderOutput:
        """Render ``scene`` as ``camera`` sees it."""
        self.prepare(scene)
        h, w = camera.height, camera.width
        rgb = np.array(mi.render(self._colour, sensor=self._sensor(camera, self.spp)))
        aov = np.array(mi.render(self._aov, sensor=self._sensor(camera, 1)))
        pos, normal, index = aov[..., :3], aov[..., 3:6], np.rint(aov[..., 6]).astype(np.int64)
        hit = index > 0
        local = (pos - camera.centre) @ camera.world_from_camera[:3, :3]
        depth = np.where(hit, local[..., 2], np.nan).astype(np.float32)
        n = normal @ camera.world_from_camera[:3, :3]
        n *= -np.sign(np.einsum("hwc,hwc->hw", n, local))[..., None]
        n[~hit] = 0.0
        rgb[~hit] = 0.0
        return RenderOutput(
            rgb[..., :3].astype(np.float32).reshape(h, w, 3),
            depth,
            n.astype(np.float32),
            self._instances(pos, index),
        )

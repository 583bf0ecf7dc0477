"""The pybullet backend: TinyRenderer through ``getCameraImage``.

The OpenCV intrinsics become an OpenGL projection (pixel centres and the
flipped y axis accounted for), the depth buffer is linearised to planar z,
and the segmentation buffer becomes the instance map. TinyRenderer has one
directional light: the preset's strongest light gives its direction and
colour, the ambient term the ambient coefficient. Surfaces are drawn in
their part's mean colour as the camera records it under that light, relative
to a white (TinyRenderer has no per-pixel materials or spectra here), and
normals come from the depth buffer by finite differences, as TinyRenderer
returns none.
"""

from __future__ import annotations

import numpy as np
import pybullet

from sim.defaults import PYBULLET_DIFFUSE, PYBULLET_FAR, PYBULLET_NEAR, PYBULLET_SPECULAR
from sim.render import RenderOutput, RenderScene
from sim.render.scene import part_responses, scene_parts
from texrel.camera import Camera
from texrel.colour import linear_to_srgb, srgb_to_linear

__all__ = ["PybulletRenderer", "opengl_projection"]

GL_FROM_CV = np.diag([1.0, -1.0, -1.0, 1.0])


def opengl_projection(camera: Camera, near: float, far: float) -> np.ndarray:
    """(4, 4) OpenGL projection equivalent to the camera's K (row-major).

    TinyRenderer samples its pixel grid one row off the OpenGL convention;
    the ``cy + 1`` below was fixed by matching the raycast backend's depth
    and instance maps pixel for pixel (tests/sim/test_render.py).
    """
    K, w, h = camera.K, camera.width, camera.height
    fx, fy, cx, cy, skew = K[0, 0], K[1, 1], K[0, 2], K[1, 2], K[0, 1]
    return np.array(
        [
            [2 * fx / w, -2 * skew / w, 1 - 2 * cx / w, 0.0],
            [0.0, 2 * fy / h, 2 * (cy + 1) / h - 1, 0.0],
            [0.0, 0.0, -(far + near) / (far - near), -2 * far * near / (far - near)],
            [0.0, 0.0, -1.0, 0.0],
        ]
    )


def normals_from_depth(camera: Camera, depth: np.ndarray) -> np.ndarray:
    """(H, W, 3) float32 camera-frame normals from central differences of a
    depth image, facing the camera; 0 where a neighbour is missing."""
    pts = camera.rays("camera") * np.asarray(depth, np.float64)[..., None]
    du = np.zeros_like(pts)
    dv = np.zeros_like(pts)
    du[:, 1:-1] = pts[:, 2:] - pts[:, :-2]
    dv[1:-1] = pts[2:] - pts[:-2]
    n = np.cross(dv, du)
    norm = np.linalg.norm(n, axis=2, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        n = np.where(norm > 0, n / norm, 0.0)
    n *= -np.sign(np.einsum("hwc,hwc->hw", n, pts))[..., None]
    return np.nan_to_num(n).astype(np.float32)


class PybulletRenderer:
    """TinyRenderer backend.

    Parameters
    ----------
    shadows : bool
        TinyRenderer's shadow map for its directional light.
    """

    name = "pybullet"
    concurrent = False

    def __init__(self, shadows: bool = True):
        self.shadows = shadows
        self._client = pybullet.connect(pybullet.DIRECT)
        self._scene: RenderScene | None = None
        self._model: str | None = None
        self._body_instance: dict[int, int] = {}

    def close(self) -> None:
        """Disconnect the physics client."""
        if self._client is not None:
            pybullet.disconnect(self._client)
            self._client = None

    def prepare(self, scene: RenderScene, camera: str | None = None) -> None:
        """Load the scene's surfaces as visual shapes, coloured as camera
        ``camera`` (by default the first RGBD camera) records them under the
        strongest light (done once per scene and camera make)."""
        camera = camera or scene.cell.rgbd_cameras()[0].name
        model = scene.cell.camera_model(camera)
        if scene is self._scene and model == self._model:
            return
        cid = self._client
        pybullet.resetSimulation(physicsClientId=cid)
        self._body_instance = {}
        parts = scene_parts(scene)
        lighting = scene.lighting
        s = lighting.spectra.index(_strongest(lighting.lights).spectrum)
        responses, maps = part_responses(parts, scene.cell, lighting.spectra, camera)
        white = maps[s].sum(axis=0)
        self._light_colour = white / white.max()
        for part, response in zip(parts, responses[:, s], strict=True):
            # TinyRenderer colours are display (sRGB) values; flat faces need
            # their own vertices so that each carries its face's normal
            rgb = linear_to_srgb(np.clip(response / white, 0.0, 1.0))
            tris = part.vertices[part.faces]
            normals = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
            normals /= np.linalg.norm(normals, axis=1, keepdims=True)
            shape = pybullet.createVisualShape(
                pybullet.GEOM_MESH,
                vertices=tris.reshape(-1, 3).tolist(),
                indices=list(range(3 * len(tris))),
                normals=np.repeat(normals, 3, axis=0).tolist(),
                rgbaColor=[*rgb.tolist(), 1.0],
                specularColor=[part.specular] * 3,
                physicsClientId=cid,
            )
            body = pybullet.createMultiBody(baseVisualShapeIndex=shape, physicsClientId=cid)
            self._body_instance[body] = part.instance
        self._scene, self._model = scene, model

    def _light(self, scene: RenderScene) -> dict:
        key = _strongest(scene.lighting.lights)
        return {
            "lightDirection": list(key.position),  # towards the light from the origin
            "lightColor": self._light_colour.tolist(),
            "lightDistance": float(np.linalg.norm(key.position)),
            "lightAmbientCoeff": float(np.clip(scene.lighting.ambient_intensity, 0.0, 1.0)),
            "lightDiffuseCoeff": PYBULLET_DIFFUSE,
            "lightSpecularCoeff": PYBULLET_SPECULAR,
            "shadow": int(self.shadows),
        }

    def render(self, scene: RenderScene, camera: Camera) -> RenderOutput:
        """Render ``scene`` as ``camera`` sees it."""
        self.prepare(scene, camera.name)
        w, h = camera.width, camera.height
        view = GL_FROM_CV @ camera.camera_from_world
        proj = opengl_projection(camera, PYBULLET_NEAR, PYBULLET_FAR)
        _, _, rgba, zbuf, seg = pybullet.getCameraImage(
            w,
            h,
            viewMatrix=view.T.ravel().tolist(),
            projectionMatrix=proj.T.ravel().tolist(),
            renderer=pybullet.ER_TINY_RENDERER,
            physicsClientId=self._client,
            **self._light(scene),
        )
        rgba = np.asarray(rgba, np.uint8).reshape(h, w, 4)
        zbuf = np.asarray(zbuf, np.float64).reshape(h, w)
        seg = np.asarray(seg, np.int64).reshape(h, w)
        near, far = PYBULLET_NEAR, PYBULLET_FAR
        depth = far * near / (far - (far - near) * zbuf)
        depth[seg < 0] = np.nan
        lut = np.zeros(max(self._body_instance, default=0) + 2, np.int32)
        for body, inst in self._body_instance.items():
            lut[body] = inst
        instances = np.where(seg >= 0, lut[np.clip(seg, 0, len(lut) - 1)], 0).astype(np.int32)
        rgb = srgb_to_linear(rgba[..., :3] / 255.0)
        rgb[seg < 0] = 0.0
        depth = depth.astype(np.float32)
        return RenderOutput(
            rgb.astype(np.float32), depth, normals_from_depth(camera, depth), instances
        )


def _strongest(lights):
    """The light of most power (an area light's intensity is per unit area)."""
    return max(lights, key=lambda lt: lt.intensity * (lt.size**2 if lt.kind == "area" else 1))

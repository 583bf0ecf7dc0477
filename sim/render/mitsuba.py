"""The Mitsuba 3 backend: path-traced colour plus an AOV pass for ground truth.

Variants follow the cell's colour model: ``llvm_ad_spectral`` (spectral
model) or ``llvm_ad_rgb`` (RGB model) when a usable libLLVM is present
(LLVM 19; set ``DRJIT_LIBLLVM_PATH`` to override), else ``scalar_spectral``
or ``scalar_rgb``. Mitsuba's variant is global to the process, so every
:meth:`MitsubaRenderer.prepare` sets it, and a scene is rebuilt when it
changed.

Colour: a path tracer (``MITSUBA_MAX_DEPTH``) with the preset's lights
(point lights, area lights as emitting squares facing down, the ambient term
as a constant environment), so unlike the raycast backend it has
interreflections and occluded ambient light.

- **Spectral model**: lights emit their illuminant spectra, constant
  surfaces (the table, the checker, objects of one colour) reflect their
  reflectance spectra (measured, or their linear sRGB albedo upsampled by
  Mallett & Yuksel as in :func:`sim.lighting.channel_maps`), and the film is
  a ``specfilm`` with one band per camera channel. Every spectrum is handed
  over as a step function, constant across the ``Δλ`` bin around each
  wavelength of :data:`sim.spectra.WAVELENGTHS`, so Mitsuba's wavelength
  integral of a product of spectra is ``Δλ`` times the raycast's sum over the
  grid. ``specfilm`` records ``∫ L(λ) b_c(λ) dλ`` in band ``b_c`` (it draws
  wavelengths in proportion to the sum of its bands and divides by it). A
  fluorescent tube's lines would make wavelengths drawn along the camera's
  sensitivities alone very noisy, so the lights emit their spectra relative
  to the preset's mean light ``Ē``, the bands are ``S_c · Ē`` (each of sum 1,
  for an even share of samples per channel), and the channels are scaled
  back: the product along every path, and so the signal, is unchanged, and
  it equals the raycast's raw camera signal ``Σ ρ E S_c``. Surfaces coloured
  on the surface (printed textures, part colours) carry linear sRGB vertex
  colours, which Mitsuba upsamples its own way (Jakob & Hanika 2019), not by
  Mallett & Yuksel: the two spectra of one sRGB colour are metamers under
  D65 for the eye, not for a camera, so there colours differ from the
  raycast's (for the ColorChecker's colours by up to 3 ΔE00 under D65, up
  to 7 under FL11).
- **RGB model**: linear sRGB albedo and each light's linear sRGB colour
  (:func:`sim.spectra.spectrum_rgb`), as the raycast backend.

The parts' meshes, BSDFs (the table's finish, specular parts) and the
preset's lights are built by :mod:`sim.render.mitsuba_scene`.

Ground truth: an AOV pass at one sample per pixel gives the world position
(planar depth follows exactly, with no near-clip offset), the geometric
normal and the shape index; shape indices differ between variants, so each
is matched to its surface by where its hits lie.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from sim.defaults import (
    MITSUBA_DEPTH_EDGE,
    MITSUBA_FAR,
    MITSUBA_MAX_DEPTH,
    MITSUBA_NEAR,
    MITSUBA_SPP,
)
from sim.render import RenderOutput, RenderScene

# Mitsuba (mi) is loaded by mitsuba_scene, once Dr.Jit knows where libLLVM is
from sim.render.mitsuba_scene import emitters, mean_light, mi, part_shapes, step_spectrum
from sim.render.scene import scene_parts
from sim.spectra import WAVELENGTHS, camera_sensitivities
from texrel.camera import Camera, remap
from texrel.errors import TexrelError

__all__ = ["MitsubaRenderer", "choose_variant"]

MI_FROM_CV = np.diag([-1.0, -1.0, 1.0, 1.0])  # Mitsuba cameras: x left, y up, z forward
VARIANTS = {  # colour model -> (fast, fallback) variants
    "spectral": ("llvm_ad_spectral", "scalar_spectral"),
    "rgb": ("llvm_ad_rgb", "scalar_rgb"),
}
BANDS = ("band0_red", "band1_green", "band2_blue")  # specfilm channels sort by name


def choose_variant(model: str) -> str:
    """Set and return the fastest Mitsuba variant of colour ``model``
    (``spectral`` or ``rgb``) that initialises here: LLVM, else scalar."""
    fast, fallback = VARIANTS[model]
    if Path(os.environ["DRJIT_LIBLLVM_PATH"]).is_file():
        try:
            mi.set_variant(fast)
            return fast
        except (ImportError, RuntimeError):
            pass
    mi.set_variant(fallback)
    return fallback


def _variant_model(variant: str) -> str:
    """The colour model a Mitsuba variant renders."""
    for model in VARIANTS:
        if variant.endswith(f"_{model}"):
            return model
    raise TexrelError(
        f"mitsuba variant {variant!r} renders neither rgb nor spectral colour;"
        f" use one of {[v for pair in VARIANTS.values() for v in pair]}"
    )


def _bands(sensitivities: np.ndarray, mean: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The specfilm bands of a camera under lights relative to ``mean``.

    Parameters
    ----------
    sensitivities : (3, L) float, the camera's (:func:`camera_sensitivities`).
    mean : (L,) float, the preset's mean light (:func:`sim.render.mitsuba_scene.mean_light`).

    Returns
    -------
    bands : (3, L) float64
        ``S_c · mean``, each scaled to sum 1, so that each channel draws
        its share of wavelength samples where it records the light.
    gains : (3,) float64
        What turns the film's channels into raw signals: ``Σ S_c · mean / Δλ``.
    """
    weighted = np.asarray(sensitivities) * mean
    total = weighted.sum(axis=1)
    return weighted / total[:, None], total / (WAVELENGTHS[1] - WAVELENGTHS[0])


def _film(camera: Camera, spectral_bands: np.ndarray | None = None) -> dict:
    """A film of the camera's size: linear RGB, or the three ``spectral_bands``
    (3, L) of :func:`_bands`."""
    film = {"width": camera.width, "height": camera.height, "rfilter": {"type": "box"}}
    if spectral_bands is None:
        return {"type": "hdrfilm", "pixel_format": "rgb", **film}
    channels = dict(zip(BANDS, map(step_spectrum, spectral_bands), strict=True))
    return {"type": "specfilm", **film, **channels}


def _sampler(spp: int) -> dict:
    """One sample: the pixel centre, where the other backends sample too;
    more: multi-jittered (Mitsuba 3.9's stratified sampler at 16 spp biases
    spectral renders by about 10 %, seed or not)."""
    if spp == 1:
        return {"type": "stratified", "sample_count": 1, "jitter": False}
    return {"type": "multijitter", "sample_count": spp}


class MitsubaRenderer:
    """Mitsuba 3 backend.

    Parameters
    ----------
    spp : int
        Samples per pixel of the colour pass.
    variant : str or None
        A Mitsuba variant, rgb for cells of the RGB colour model and
        spectral for the spectral one; None picks :func:`choose_variant`
        for each cell's model.

    Raises
    ------
    TexrelError
        For a variant that is not available, or renders neither rgb nor
        spectral colour.
    """

    name = "mitsuba"
    concurrent = False

    def __init__(self, spp: int = MITSUBA_SPP, variant: str | None = None):
        if variant is not None:
            _variant_model(variant)
            try:
                mi.set_variant(variant)
            except (ImportError, AttributeError, RuntimeError) as exc:
                raise TexrelError(f"mitsuba variant {variant!r} is not available ({exc})") from None
        self.variant = variant
        self.spp = int(spp)
        self._scene: RenderScene | None = None
        self._built: str | None = None
        self._mean: np.ndarray | None = None  # the spectral model's mean light

    def _set_variant(self, scene: RenderScene) -> str:
        """Set (and return) the variant for the scene's colour model."""
        model = scene.cell.colour.model
        if self.variant is None:
            return choose_variant(model)
        if _variant_model(self.variant) != model:
            raise TexrelError(
                f"mitsuba variant {self.variant!r} cannot render the {model!r} colour model"
            )
        mi.set_variant(self.variant)
        return self.variant

    def prepare(self, scene: RenderScene) -> None:
        """Set the scene's variant and turn its surfaces into Mitsuba shapes
        (done once per scene and variant)."""
        variant = self._set_variant(scene)
        if scene is self._scene and variant == self._built:
            return
        spectral = _variant_model(variant) == "spectral"
        self._mean = mean_light(scene.lighting) if spectral else None
        self._parts = scene_parts(scene)
        shapes, bare = part_shapes(self._parts, scene.cell.table_size, spectral)
        self._colour = mi.load_dict(
            {
                "type": "scene",
                **shapes,
                **emitters(scene.lighting, self._mean),
                "integrator": {"type": "path", "max_depth": MITSUBA_MAX_DEPTH},
            }
        )
        self._aov = mi.load_dict(
            {
                "type": "scene",
                **bare,
                "integrator": {
                    "type": "aov",
                    "aovs": "pos:position,nn:geo_normal,si:shape_index",
                },
            }
        )
        self._scene, self._built = scene, variant

    def _sensor(self, camera: Camera, film: dict, spp: int):
        K, w, h = camera.K, camera.width, camera.height
        if not np.isclose(K[0, 0], K[1, 1]) or K[0, 1] != 0:  # see _square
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
                "film": film,
                "sampler": _sampler(spp),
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
        """Render ``scene`` as ``camera`` sees it.

        Mitsuba's perspective camera has square pixels: a camera whose focal
        lengths differ per axis (or that has skew) is rendered as a square-pixel
        camera at the larger focal length, which samples at least as finely
        on both axes, and resampled to its own pixels (:func:`_square`)."""
        square, maps = _square(camera)
        if maps is None:
            return self._render(scene, camera)
        out = self._render(scene, square)
        mx, my = maps
        near = remap(out.depth, mx, my, True)
        with np.errstate(invalid="ignore"):
            smooth = remap(out.depth, mx, my, False)
            # interpolated on one surface, the nearest sample across a depth edge
            depth = np.where(np.abs(smooth - near) < MITSUBA_DEPTH_EDGE, smooth, near)
        return RenderOutput(
            remap(out.rgb, mx, my, False),
            depth.astype(np.float32),
            remap(out.normals, mx, my, True),
            remap(out.instances, mx, my, True),
        )

    def _render(self, scene: RenderScene, camera: Camera) -> RenderOutput:
        self.prepare(scene)
        h, w = camera.height, camera.width
        film, gains = _film(camera), np.ones(3)
        if self._mean is not None:
            sens = camera_sensitivities(scene.cell.camera_model(camera.name))
            spectral_bands, gains = _bands(sens, self._mean)
            film = _film(camera, spectral_bands)
        rgb = np.array(mi.render(self._colour, sensor=self._sensor(camera, film, self.spp)))
        rgb = rgb[..., :3] * gains
        aov = np.array(mi.render(self._aov, sensor=self._sensor(camera, _film(camera), 1)))
        pos, normal, index = aov[..., :3], aov[..., 3:6], np.rint(aov[..., 6]).astype(np.int64)
        hit = index > 0
        local = (pos - camera.centre) @ camera.world_from_camera[:3, :3]
        depth = np.where(hit, local[..., 2], np.nan).astype(np.float32)
        n = normal @ camera.world_from_camera[:3, :3]
        n *= -np.sign(np.einsum("hwc,hwc->hw", n, local))[..., None]
        n[~hit] = 0.0
        rgb[~hit] = 0.0
        return RenderOutput(
            rgb.astype(np.float32).reshape(h, w, 3),
            depth,
            n.astype(np.float32),
            self._instances(pos, index),
        )


def _square(camera: Camera):
    """A square-pixel camera covering ``camera``'s view and, for each of
    ``camera``'s pixels, where it lies in the square one's image.

    Returns
    -------
    (Camera, (map_x, map_y)), or (camera, None) when its pixels are square
    already. The square camera has focal length f = max(fx, fy), no skew and
    the same pose; pixel u of ``camera`` lies at ``K_sq · K⁻¹ · u``.
    """
    K, w, h = camera.K, camera.width, camera.height
    if np.isclose(K[0, 0], K[1, 1]) and K[0, 1] == 0:
        return camera, None
    f = max(K[0, 0], K[1, 1])
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    ray = np.stack([u, v, np.ones_like(u)], axis=-1) @ np.linalg.inv(K).T
    x, y = ray[..., 0] / ray[..., 2], ray[..., 1] / ray[..., 2]
    margin = 2.0  # px around the footprint, so that no sample falls off the square image
    cx, cy = margin - f * x.min(), margin - f * y.min()
    sw = int(np.ceil(f * x.max() + cx + margin)) + 1
    sh = int(np.ceil(f * y.max() + cy + margin)) + 1
    Ks = np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])
    maps = ((f * x + cx).astype(np.float32), (f * y + cy).astype(np.float32))
    return Camera(camera.name, Ks, sw, sh, camera.world_from_camera), maps

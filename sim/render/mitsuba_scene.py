"""The render scene as Mitsuba sees it: the parts' meshes and BSDFs, and the lights.

Mitsuba loads here, with Dr.Jit pointed at libLLVM first
(``DRJIT_LIBLLVM_PATH``, :data:`sim.defaults.LLVM_LIBRARY` unless set);
:mod:`sim.render.mitsuba` sets the variant (and so the colour model).

Lights: point lights, area lights as emitting squares facing down, the
ambient term as a constant environment (:func:`emitters`). In the spectral
model each light emits its illuminant spectrum relative to the preset's mean
light (:func:`mean_light`), and every spectrum is a step function on the
spectral grid (:func:`step_spectrum`); in the RGB model, its linear sRGB
colour (:func:`sim.spectra.spectrum_rgb`).

The table's finish (:class:`sim.textures.Finish`) scales its reflectance
by a factor ``f`` over the top: its BSDF is a blend of two diffuse BSDFs of
reflectance ``f_lo·ρ`` and ``f_hi·ρ`` (the factor's range) weighted by a
bitmap of ``(f − f_lo) / (f_hi − f_lo)`` sampled every ``TABLE_TEXEL`` over
the top (texture coordinates from world x, y), which is diffuse of
reflectance ``f·ρ`` in both colour models.

Materials: diffuse; a part with a Blinn-Phong weight ``specular > 0`` is a
blend of its diffuse (reflectance divided by ``1 - specular``, so its
diffuse albedo stays exact) and, with weight ``specular``, a white rough
mirror whose Beckmann roughness ``α = sqrt(2 / (n + 2))`` matches the lobe
of exponent ``n = shininess`` (that lobe also mirrors the ambient light and
other surfaces, which the raycast's does not). Vertex colours are sampled with
:func:`sim.render.scene.albedo_at` at the corners of each face (faces split
apart, so colours follow them) after splitting edges to at most
``TEXTURE_EDGE_MM``.
"""

from __future__ import annotations

import os
from functools import lru_cache

import numpy as np
import trimesh

from sim.cell_spec import LightingSpec
from sim.defaults import LLVM_LIBRARY, MITSUBA_STEP_RAMP, TABLE_TEXEL, TEXTURE_EDGE_MM
from sim.render.scene import Part, albedo_at
from sim.spectra import WAVELENGTHS, illuminant, mallett_basis, spectrum_rgb
from sim.textures import Finish, finish_factor

os.environ.setdefault("DRJIT_LIBLLVM_PATH", LLVM_LIBRARY)  # read when Mitsuba loads
import mitsuba as mi

__all__ = ["emitters", "mean_light", "part_shapes", "step_spectrum"]


def step_spectrum(values) -> dict:
    """A Mitsuba ``irregular`` spectrum of values (L,) on the spectral grid,
    constant across the bin of width Δλ around each grid wavelength.

    The steps rise over ``MITSUBA_STEP_RAMP`` nm, so ``∫ f g h dλ`` of such spectra
    is ``Δλ · Σ f g h`` up to a relative ``MITSUBA_STEP_RAMP / Δλ``. An all-zero
    spectrum is a ``uniform`` 0 (Mitsuba refuses a tabulated one).
    """
    values = np.asarray(values, np.float64)
    if not values.any():
        return {"type": "uniform", "value": 0.0}
    half = (WAVELENGTHS[1] - WAVELENGTHS[0]) / 2
    edges = np.append(WAVELENGTHS - half, WAVELENGTHS[-1] + half)
    # each bin holds its value from just after its lower edge to its upper edge
    ramp = MITSUBA_STEP_RAMP / 2
    wavelengths = np.ravel([edges[:-1] + ramp, edges[1:] - ramp], order="F")
    return {
        "type": "irregular",
        "wavelengths": ", ".join(f"{w:.6f}" for w in wavelengths),
        "values": ", ".join(f"{v:.9g}" for v in np.repeat(values, 2)),
    }


def mean_light(lighting: LightingSpec) -> np.ndarray:
    """(L,) the mean of a preset's illuminant spectra (each of luminance 1)."""
    return np.mean([illuminant(name) for name in lighting.spectra], axis=0)


def _light(name: str, intensity: float, mean: np.ndarray | None) -> dict:
    """A Mitsuba colour of a light of spectrum ``name``: linear sRGB (``mean``
    None, the RGB model), else its illuminant relative to the preset's
    ``mean`` (L,) (zero where the mean is)."""
    if mean is None:
        return {"type": "rgb", "value": (intensity * spectrum_rgb(name)).tolist()}
    e = illuminant(name)
    return step_spectrum(intensity * np.divide(e, mean, out=np.zeros_like(e), where=mean > 0))


def emitters(lighting: LightingSpec, mean: np.ndarray | None) -> dict:
    """The preset's lights as Mitsuba emitters (colours as :func:`_light`)."""
    out = {
        "ambient": {
            "type": "constant",
            "radiance": _light(lighting.ambient_spectrum, lighting.ambient_intensity, mean),
        }
    }
    for j, light in enumerate(lighting.lights):
        colour = _light(light.spectrum, light.intensity, mean)
        if light.kind == "point":
            out[f"light{j}"] = {
                "type": "point",
                "position": list(light.position),
                "intensity": colour,
            }
        else:
            h = light.size / 2
            to_world = (
                mi.ScalarTransform4f().translate(list(light.position))
                @ mi.ScalarTransform4f().scale([h, h, 1.0])
                @ mi.ScalarTransform4f().rotate([1, 0, 0], 180)
            )  # face down
            out[f"light{j}"] = {
                "type": "rectangle",
                "to_world": to_world,
                "emitter": {"type": "area", "radiance": colour},
            }
    return out


def _coloured_mesh(part: Part) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A part's mesh with its linear albedo as Mitsuba draws it.

    Parameters
    ----------
    part : Part

    Returns
    -------
    vertices : (n, 3) float64, world (m).
    faces : (m, 3) int64.
    albedo : (1, 3) float64 for a part of one colour (its own mesh), else
        (n, 3) per vertex: the part's faces split to edges of at most
        ``TEXTURE_EDGE_MM``, each with its own three corners, coloured
        by :func:`albedo_at` with the face's normal.
    """
    if part.albedo is not None:  # one colour, or one under a finish (a bitmap, _bsdf)
        return part.vertices, part.faces, part.albedo[None]
    v, f = trimesh.remesh.subdivide_to_size(part.vertices, part.faces, TEXTURE_EDGE_MM / 1000)
    pts = v[f].reshape(-1, 3)
    normals = np.repeat(trimesh.Trimesh(v, f, process=False).face_normals, 3, axis=0)
    albedo = albedo_at(part, pts, normals)
    if np.all(albedo == albedo[0]):
        return part.vertices, part.faces, albedo[:1]
    return pts, np.arange(len(pts)).reshape(-1, 3), albedo


@lru_cache(maxsize=4)
def _finish_map(finish: Finish, size: tuple[float, float]) -> tuple[np.ndarray, float, float]:
    """The finish's factor over a table top of ``size`` (m) centred at the
    origin, sampled at texel centres every ``TABLE_TEXEL``: the (rows along y,
    columns along x) blend weights in [0, 1] and the factor's range."""
    nx, ny = (max(2, int(np.ceil(s / TABLE_TEXEL))) for s in size)
    x = ((np.arange(nx) + 0.5) / nx - 0.5) * size[0]
    y = ((np.arange(ny) + 0.5) / ny - 0.5) * size[1]
    xy = np.stack(np.meshgrid(x, y), axis=-1).reshape(-1, 2) * 1000.0
    f = finish_factor(finish, xy).reshape(ny, nx)
    lo, hi = float(f.min()), float(f.max())
    weight = (f - lo) / (hi - lo) if hi > lo else np.zeros_like(f)
    return weight.astype(np.float32), lo, hi


def _table_uv(part: Part, size) -> np.ndarray:
    """(n, 2) texture coordinates of a table's vertices: world x, y over the top."""
    return part.vertices[:, :2] / np.asarray(size) + 0.5


def _reflectance(part: Part, albedo: np.ndarray, spectral: bool, gain: float) -> dict:
    if len(albedo) > 1:
        return {"type": "mesh_attribute", "name": "vertex_color", "scale": gain}
    if not spectral:
        return {"type": "rawconstant", "value": (gain * albedo[0]).tolist()}  # may pass 1
    if part.reflectance is not None:
        return step_spectrum(gain * part.reflectance)
    return step_spectrum(gain * albedo[0] @ mallett_basis())


def _bsdf(part: Part, albedo: np.ndarray, spectral: bool, size=None) -> dict:
    """The Mitsuba BSDF of a part whose albedo is ``albedo`` (1 or n, 3)
    (:func:`_coloured_mesh`): diffuse (under a finish, a blend of two
    diffuse BSDFs; ``size`` is then the table's), blended with a rough white
    mirror when ``part.specular > 0``."""
    gain = 1.0 / (1.0 - part.specular)  # the blend's diffuse weight is 1 - specular
    if part.finish is not None and len(albedo) == 1:
        weight, lo, hi = _finish_map(part.finish, size)
        diffuse = {
            "type": "blendbsdf",
            "weight": {
                "type": "bitmap",
                "bitmap": mi.Bitmap(weight[..., None]),
                "raw": True,
                "filter_type": "bilinear",
                "wrap_mode": "clamp",
            },
            "bsdf_0": {
                "type": "diffuse",
                "reflectance": _reflectance(part, albedo, spectral, gain * lo),
            },
            "bsdf_1": {
                "type": "diffuse",
                "reflectance": _reflectance(part, albedo, spectral, gain * hi),
            },
        }
    else:
        diffuse = {"type": "diffuse", "reflectance": _reflectance(part, albedo, spectral, gain)}
    if part.specular == 0:
        return diffuse
    return {
        "type": "blendbsdf",
        "weight": float(part.specular),
        "bsdf_0": diffuse,
        "bsdf_1": {
            "type": "roughconductor",
            "material": "none",
            "distribution": "beckmann",
            "alpha": float(np.sqrt(2.0 / (part.shininess + 2.0))),
        },
    }


def _mesh(name: str, vertices, faces, bsdf_dict: dict | None = None, colours=None, uv=None):
    """A Mitsuba mesh (face normals) with an optional BSDF, vertex colours
    and texture coordinates."""
    props = mi.Properties()
    if bsdf_dict is not None:
        props["bsdf"] = mi.load_dict(bsdf_dict)
    mesh = mi.Mesh(
        name, len(vertices), len(faces), props=props, has_vertex_texcoords=uv is not None
    )
    params = mi.traverse(mesh)
    params["vertex_positions"] = np.ravel(vertices).astype(np.float32)
    params["faces"] = np.ravel(faces).astype(np.uint32)
    if uv is not None:
        params["vertex_texcoords"] = np.ravel(uv).astype(np.float32)
    params.update()
    if colours is not None:  # the spectral variants store their upsampling
        mesh.add_attribute("vertex_color", 3, np.ravel(colours).astype(np.float32).tolist())
    return mesh


def part_shapes(parts: list[Part], size, spectral: bool) -> tuple[dict, dict]:
    """The parts as Mitsuba meshes, keyed ``part0000`` on: with their BSDFs
    and colours (for the colour pass), and bare (for the AOV pass).

    Parameters
    ----------
    parts : list of Part
    size : (float, float)
        The table top's size (m), for a finish's map.
    spectral : bool
        The variant's colour model is spectral.

    Returns
    -------
    shapes, bare : dict of str to mitsuba.Mesh
    """
    shapes, bare = {}, {}
    for k, part in enumerate(parts):
        vertices, faces, albedo = _coloured_mesh(part)
        colours = albedo if len(albedo) > 1 else None
        finished = part.finish is not None and colours is None
        shapes[f"part{k:04d}"] = _mesh(
            f"part{k:04d}",
            vertices,
            faces,
            _bsdf(part, albedo, spectral, size),
            colours,
            _table_uv(part, size) if finished else None,
        )
        bare[f"part{k:04d}"] = _mesh(f"part{k:04d}", part.vertices, part.faces)
    return shapes, bare

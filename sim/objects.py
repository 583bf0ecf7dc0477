"""The object library (paper §IV-A, Fig. 8): object-set TOML files, meshes and colours.

Each object is a procedural solid of :mod:`sim.shapes` or a mesh file, with a
colour (sRGB hex) and optional per-part colours, an optional printed texture
and an optional symmetry (used by ADD-S). Meshes are in millimetres in the
object frame, centred on their bounding-box centre. The loader is as strict
as the cell's: one :class:`~texrel.errors.ConfigError` per problem naming
the file, the key path and the bad value.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import ConvexHull
from scipy.spatial.distance import pdist

from sim.defaults import (
    IR_REFLECTANCE,
    MAX_DIMENSION_MM,
    MIN_DIMENSION_MM,
    SYMMETRY_ANGLES,
    SYMMETRY_SAMPLES,
    SYMMETRY_TOL_MM,
    TEXTURE_EDGE_MM,
)
from sim.object_file import ObjectFile, SetFile, Shaped, locate
from sim.schema import read_toml, validate
from sim.shapes import ShapeError, build_shape
from sim.spectra import reflectance, reflectance_rgb
from sim.textures import TextureSpec, hex_to_rgb, texture_rgb, triplanar_uv
from texrel.bop import model_info, model_path, models_info_path, write_json, write_model_ply
from texrel.camera import transform_points
from texrel.colour import linear_to_srgb
from texrel.errors import ConfigError, TexrelError

__all__ = [
    "PARTS",
    "ObjectSet",
    "ObjectSpec",
    "Symmetry",
    "build_mesh",
    "diameter",
    "export_models",
    "load_objects",
    "object_info",
    "part_labels",
    "surface_colour",
]

PARTS = ("top", "bottom", "side", "inner")


@dataclass(frozen=True)
class Symmetry:
    """Symmetries of an object, as BOP records them.

    ``discrete``: 4×4 transforms (row-major tuples, t in mm) mapping the
    object onto itself; ``axis``: the axis (object frame, through the origin)
    of a continuous rotational symmetry, or None.
    """

    discrete: tuple[tuple[float, ...], ...] = ()
    axis: tuple[float, float, float] | None = None

    @property
    def kind(self) -> str:
        """``none``, ``discrete`` or ``continuous``."""
        return "continuous" if self.axis else ("discrete" if self.discrete else "none")

    def bop(self) -> dict:
        """The ``symmetries_*`` entries of BOP's models_info.json."""
        out = {}
        if self.discrete:
            out["symmetries_discrete"] = [list(t) for t in self.discrete]
        if self.axis:
            out["symmetries_continuous"] = [{"axis": list(self.axis), "offset": [0.0, 0.0, 0.0]}]
        return out


@dataclass(frozen=True)
class ObjectSpec:
    """One object of a set.

    Attributes
    ----------
    id : int
        BOP ``obj_id`` (1-based).
    name : str
    family : str
        A procedural family of :mod:`sim.shapes`, or ``mesh``.
    dims : tuple of (name, value)
        Family parameters (mm, counts); empty for meshes.
    mesh_path : Path or None
        Resolved mesh file; ``mesh_ref`` is the path as written.
    scale : float
        Mesh file units to millimetres.
    watertight : bool
        Whether the mesh must be a closed surface (always so for families).
    colour : str
        sRGB hex of the surface; ``part_colours`` overrides it per part.
    spectrum : str or None
        The surface's reflectance (a name of :func:`sim.spectra.reflectance`)
        for a plain object; ``colour`` is then its sRGB under D65.
    texture : TextureSpec or None
    symmetry : Symmetry
    ir : float
        Near-infrared reflectance at the Kinect projector's 830 nm, from the
        object's ``material`` or ``ir_reflectance`` (:data:`~sim.defaults.IR_REFLECTANCE`).
    """

    id: int
    name: str
    family: str
    dims: tuple[tuple[str, float], ...] = ()
    mesh_path: Path | None = None
    mesh_ref: str | None = None
    scale: float = 1.0
    watertight: bool = True
    colour: str = "#808080"
    part_colours: tuple[tuple[str, str], ...] = ()
    spectrum: str | None = None
    texture: TextureSpec | None = None
    symmetry: Symmetry = Symmetry()
    ir: float = IR_REFLECTANCE["plastic"]

    @property
    def source(self) -> str:
        """The family name or the mesh path as written."""
        return self.mesh_ref if self.family == "mesh" else self.family


@dataclass(frozen=True)
class ObjectSet:
    """The objects of one set file, in file order."""

    name: str
    file: str
    objects: tuple[ObjectSpec, ...]

    def get(self, obj_id: int) -> ObjectSpec:
        """The object with BOP id ``obj_id``."""
        for obj in self.objects:
            if obj.id == obj_id:
                return obj
        raise TexrelError(f"{self.file}: no object with id {obj_id}")


@lru_cache(maxsize=512)
def build_mesh(spec: ObjectSpec) -> trimesh.Trimesh:
    """The object's mesh in mm, centred on its bounding box (cached: do not modify).

    Raises
    ------
    ShapeError
        When the family's dimensions make no solid, or a mesh file is
        degenerate or not watertight though it must be.
    """
    if spec.family != "mesh":
        return build_shape(spec.family, dict(spec.dims))
    loaded = trimesh.load(spec.mesh_path, force="mesh")
    mesh = trimesh.Trimesh(np.asarray(loaded.vertices) * spec.scale, loaded.faces, process=True)
    mesh.merge_vertices(merge_tex=True, merge_norm=True)
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.remove_unreferenced_vertices()
    if len(mesh.faces) < 4 or not np.all(np.isfinite(mesh.vertices)):
        raise ShapeError(f"mesh {spec.mesh_ref!r} is degenerate ({len(mesh.faces)} faces)")
    if spec.watertight and not mesh.is_watertight:
        raise ShapeError(f"mesh {spec.mesh_ref!r} is not watertight")
    mesh.apply_translation(-mesh.bounds.mean(axis=0))
    return mesh


def diameter(mesh: trimesh.Trimesh) -> float:
    """Largest vertex-to-vertex distance (mm), over the convex hull's vertices."""
    v = mesh.vertices
    return float(pdist(v[ConvexHull(v).vertices]).max())


def part_labels(pts: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Which part of an object each surface point belongs to.

    ``top`` / ``bottom`` where the normal points within 45° of ±z, else
    ``inner`` where it faces the object's vertical axis (cavities, bores),
    else ``side``.

    Parameters
    ----------
    pts, normals : (n, 3) float, object frame.

    Returns
    -------
    (n,) int, indices into :data:`PARTS`.
    """
    nz = normals[:, 2]
    inward = np.einsum("ij,ij->i", normals[:, :2], pts[:, :2]) < 0
    return np.select([nz > 0.7071, nz < -0.7071, inward], [0, 1, 3], default=2)


def surface_colour(spec: ObjectSpec, pts: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Surface colour (sRGB in [0, 1]) at points of the object.

    Parameters
    ----------
    spec : ObjectSpec
    pts : (n, 3) float, object frame (mm).
    normals : (n, 3) float, object frame.

    Returns
    -------
    (n, 3) float64
    """
    palette = dict(spec.part_colours)
    table = np.array([hex_to_rgb(palette.get(part, spec.colour)) for part in PARTS])
    rgb = table[part_labels(pts, normals)]
    if spec.texture is not None:
        rgb = texture_rgb(spec.texture, rgb, triplanar_uv(pts, normals))
    return rgb


def object_info(spec: ObjectSpec) -> dict:
    """The listing of ``texrel objects list``: one JSON-ready dict per object."""
    mesh = build_mesh(spec)
    return {
        "id": spec.id,
        "name": spec.name,
        "source": spec.source,
        "size_mm": [round(float(v), 2) for v in mesh.extents],
        "diameter_mm": round(diameter(mesh), 2),
        "colour": spec.colour,
        "textured": spec.texture is not None,
        "symmetry": spec.symmetry.kind,
    }


def export_models(objects: ObjectSet, root) -> None:
    """Write the set as a dataset's BOP models: ``<root>/models/obj_<id:06d>.ply``
    and ``<root>/models/models_info.json``.

    Each face has its own three vertices carrying the face normal, so part
    colours follow the faces; vertex colours sample :func:`surface_colour` at
    the vertices. A textured object's faces are first split to edges of at
    most ``TEXTURE_EDGE_MM``, so its print shows in the vertex colours.
    """
    import trimesh

    infos = {}
    for spec in objects.objects:
        mesh = build_mesh(spec)
        vertices, faces = mesh.vertices, mesh.faces
        if spec.texture is not None:
            vertices, faces = trimesh.remesh.subdivide_to_size(vertices, faces, TEXTURE_EDGE_MM)
        split = trimesh.Trimesh(vertices, faces, process=False)
        pts = split.vertices[split.faces].reshape(-1, 3)
        normals = np.repeat(split.face_normals, 3, axis=0)
        faces = np.arange(len(pts)).reshape(-1, 3)
        rgb = np.round(surface_colour(spec, pts, normals) * 255).astype(np.uint8)
        write_model_ply(model_path(root, spec.id), pts, faces, normals, rgb)
        infos[str(spec.id)] = model_info(
            mesh.vertices, diameter(mesh), spec.symmetry.bop(), spec.ir
        )
    write_json(models_info_path(root), infos)


# ---------------------------------------------------------------- loading


def _check_symmetry(path, key: str, mesh: trimesh.Trimesh, sym: Symmetry) -> None:
    """A declared symmetry must map the surface onto itself."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(mesh.vertices.astype(np.float32)),
        o3d.core.Tensor(mesh.faces.astype(np.uint32)),
    )
    step = max(1, len(mesh.vertices) // SYMMETRY_SAMPLES)
    pts = mesh.vertices[::step]
    checks = [("transforms", np.array(t).reshape(4, 4)) for t in sym.discrete]
    if sym.axis:
        checks += [
            ("axis", trimesh.transformations.rotation_matrix(a, sym.axis)) for a in SYMMETRY_ANGLES
        ]
    for name, T in checks:
        moved = transform_points(T, pts).astype(np.float32)
        err = float(scene.compute_distance(o3d.core.Tensor(moved)).numpy().max())
        if err > SYMMETRY_TOL_MM:
            raise ConfigError(
                path,
                f"{key}.symmetry.{name}",
                f"does not map the object onto itself ({err:.2f} mm off)",
            )


def _hex(rho: np.ndarray) -> str:
    """The sRGB hex of a reflectance under D65."""
    rgb = np.rint(linear_to_srgb(reflectance_rgb(rho)) * 255).astype(int)
    return "#" + "".join(f"{v:02x}" for v in rgb)


def _spec(m: ObjectFile, file) -> ObjectSpec:
    """The spec of a validated ``[[objects]]`` entry."""
    sym = m.symmetry
    fields: dict = {
        "id": m.id,
        "name": m.name,
        "colour": m.colour if m.spectrum is None else _hex(reflectance(m.spectrum)),
        "spectrum": m.spectrum,
        "symmetry": Symmetry(
            tuple(getattr(sym, "transforms", ())),
            tuple(float(v) for v in np.divide(sym.axis, np.linalg.norm(sym.axis)))
            if sym.kind == "continuous"
            else None,
        ),
        "ir": m.ir,
    }
    if isinstance(m, Shaped):
        dims = m.shape.model_dump(exclude={"family"})
        fields.update(family=m.shape.family, dims=tuple(dims.items()))
    else:
        path = locate(m.mesh, file)
        fields.update(
            family="mesh", mesh_path=path, mesh_ref=m.mesh, scale=m.scale, watertight=m.watertight
        )
    if m.colours is not None:
        given = m.colours.model_dump(exclude_none=True)
        fields["part_colours"] = tuple((p, given[p]) for p in PARTS if p in given)
    t = m.texture
    if t is not None:
        fields["texture"] = (
            TextureSpec("image", None, t.size, image=locate(t.image, file))
            if t.pattern == "image"
            else TextureSpec(t.pattern, t.colour, t.period, t.seed)
        )
    return ObjectSpec(**fields)


def _check_mesh(path, key: str, spec: ObjectSpec) -> None:
    """The object's mesh builds, has a size within the library's range and
    its declared symmetries map it onto itself."""
    try:
        mesh = build_mesh(spec)
    except ShapeError as exc:
        raise ConfigError(path, key, str(exc)) from None
    except (ValueError, OSError) as exc:
        raise ConfigError(path, key, f"cannot read the mesh: {exc}") from None
    lo, hi = float(mesh.extents.min()), float(mesh.extents.max())
    if lo < MIN_DIMENSION_MM or hi > MAX_DIMENSION_MM:
        raise ConfigError(
            path,
            key,
            f"object size {np.round(mesh.extents, 1).tolist()} mm must lie within "
            f"{MIN_DIMENSION_MM}-{MAX_DIMENSION_MM} mm",
        )
    _check_symmetry(path, key.rsplit(".", 1)[0], mesh, spec.symmetry)


def load_objects(path) -> ObjectSet:
    """The :class:`ObjectSet` of an object-set TOML file (``path``), validated:
    the first problem raises ConfigError naming the file, key path and bad value."""
    m: SetFile = validate(SetFile, read_toml(path), path)
    objects, seen = [], {}
    for i, entry in enumerate(m.objects):
        at = f"objects[{i}]"
        spec = _spec(entry, path)
        _check_mesh(path, f"{at}.{'shape' if isinstance(entry, Shaped) else 'mesh'}", spec)
        if spec.id in seen:
            raise ConfigError(
                path, f"{at}.id", f"duplicate id {spec.id} (first at {seen[spec.id]})"
            )
        seen[spec.id] = at
        objects.append(spec)
    return ObjectSet(m.set.name, str(path), tuple(objects))

"""The surfaces of a render scene, in world metres, shared by every backend.

The table top (z = 0), the cell's fixtures (robot arms and the frame that
carries the sensor heads, Fig. 1a), the ColorChecker (a black board with 24
patches whose linear albedos are the chart's published values and whose
reflectance spectra are Ohta's measurements, §III-C) and the placed objects,
each as a triangle mesh with its material: a constant linear albedo (and,
where one is known, a reflectance spectrum) or, for objects, colours looked
up on the surface (parts, printed textures). The table's finish (pattern and
wear, :class:`sim.textures.Finish`) scales its constant reflectance point by
point (:func:`finish_at`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import trimesh

from sim import defaults as D
from sim.cell_spec import FixtureSpec
from sim.lighting import channel_maps, reflectance_response
from sim.objects import ObjectSpec, build_mesh, surface_colour
from sim.render import RenderScene
from sim.spectra import reflectance, reflectance_rgb
from sim.textures import Finish, finish_factor, hex_to_rgb
from texrel.camera import invert_pose, transform_points
from texrel.colour import checker_reference, srgb_to_linear

__all__ = [
    "Part",
    "albedo_at",
    "finish_at",
    "fixture_mesh",
    "part_responses",
    "scene_parts",
    "silhouettes",
]


@dataclass(frozen=True, eq=False)
class Part:
    """One surface of the scene.

    Attributes
    ----------
    name : str
    vertices : (n, 3) float64, world (m).
    faces : (m, 3) int64, counter-clockwise seen from outside.
    ir : float
        Near-infrared reflectance at the Kinect projector's 830 nm (the IR
        return's albedo; not the visible colour).
    instance : int
        Object instance index, 0 for the table and the checker.
    albedo : (3,) float64 linear RGB, or None when ``spec`` colours the surface.
    reflectance : (L,) float64 or None
        The spectrum of a constant surface; None: its albedo's upsampled one.
    spec : ObjectSpec or None
    world_from_object : (4, 4) float64 or None
    specular, shininess : float
        Blinn-Phong specular weight and exponent.
    finish : Finish or None
        A pattern over world (x, y) that scales a constant albedo and
        reflectance (the table's); None: none.
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    ir: float
    instance: int = 0
    albedo: np.ndarray | None = None
    reflectance: np.ndarray | None = None
    spec: ObjectSpec | None = None
    world_from_object: np.ndarray | None = None
    specular: float = 0.0
    shininess: float = 1.0
    finish: Finish | None = None

    @property
    def mean_albedo(self) -> np.ndarray:
        """(3,) linear RGB: the constant albedo, or the object's own colour."""
        if self.albedo is not None:
            return self.albedo
        return srgb_to_linear(hex_to_rgb(self.spec.colour))


def albedo_at(part: Part, pts: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Linear RGB albedo of a part at world points.

    Parameters
    ----------
    part : Part
    pts, normals : (n, 3) float, world frame.

    Returns
    -------
    (n, 3) float64
    """
    if part.albedo is not None and part.finish is not None:
        return part.albedo * finish_at(part, pts)[:, None]
    if part.albedo is not None:
        return np.broadcast_to(part.albedo, (len(pts), 3))
    object_from_world = invert_pose(part.world_from_object)
    local = transform_points(object_from_world, pts) * 1000.0
    local_n = normals @ object_from_world[:3, :3].T
    return srgb_to_linear(surface_colour(part.spec, local, local_n))


def finish_at(part: Part, pts: np.ndarray) -> np.ndarray:
    """(n,) float64 factor by which a part's finish scales its albedo and
    reflectance at world points ``pts`` (n, 3); 1 without a finish."""
    if part.finish is None:
        return np.ones(len(pts))
    return finish_factor(part.finish, np.asarray(pts)[:, :2] * 1000.0)


def part_responses(parts, cell, names, camera: str) -> tuple[np.ndarray, np.ndarray]:
    """What camera ``camera`` records from each part under a unit light of each spectrum.

    Parameters
    ----------
    parts : sequence of Part
    cell : CellSpec
    names : tuple of S spectrum names
    camera : str

    Returns
    -------
    responses : (P, S, 3) float64
        Per part with a constant albedo, its channels; in the spectral model
        from its reflectance spectrum where it has one. (Parts coloured on
        the surface get ``albedo_at(...) @ maps`` per point.)
    maps : (S, 3, 3) float64, :func:`sim.lighting.channel_maps`.
    """
    maps = channel_maps(cell, names, camera)
    albedo = np.array([p.mean_albedo for p in parts])
    out = np.einsum("pj,sjc->psc", albedo, maps)
    if cell.colour.model == "spectral":
        for k, part in enumerate(parts):
            if part.reflectance is not None:
                out[k] = reflectance_response(cell, names, camera, part.reflectance)
    return out, maps


def _box(size, centre_z=0.0) -> trimesh.Trimesh:
    mesh = trimesh.creation.box(size)
    mesh.apply_translation([0.0, 0.0, centre_z])
    return mesh


def fixture_mesh(fixture: FixtureSpec) -> trimesh.Trimesh:
    """A fixture's surface, world metres."""
    if fixture.kind == "cylinder":
        segment = np.array([fixture.a, fixture.b])
        return trimesh.creation.cylinder(
            fixture.radius, segment=segment, sections=D.FIXTURE_SECTIONS
        )
    yaw = np.radians(fixture.yaw_deg)
    T = trimesh.transformations.rotation_matrix(yaw, [0.0, 0.0, 1.0])
    T[:3, 3] = fixture.a
    return trimesh.creation.box(fixture.b, transform=T)


@lru_cache(maxsize=8)
def _fixture_parts(fixtures: tuple[FixtureSpec, ...]) -> tuple[Part, ...]:
    meshes = [fixture_mesh(f) for f in fixtures]
    return tuple(
        Part(
            f"fixture {f.name}",
            np.asarray(m.vertices),
            np.asarray(m.faces),
            f.ir,
            albedo=srgb_to_linear(hex_to_rgb(f.colour)),
            specular=D.FIXTURE_SPECULAR,
            shininess=D.FIXTURE_SHININESS,
        )
        for f, m in zip(fixtures, meshes, strict=True)
    )


@lru_cache(maxsize=8)
def _checker_parts(
    world_from_checker: tuple, scale: float, thickness: float, chart: bytes | None
) -> tuple[Part, ...]:
    from texrel.capture import CheckerGeometry

    T = np.array(world_from_checker).reshape(4, 4)
    geom = CheckerGeometry(T, scale)
    sx, sy = geom.board_size
    board = _box([sx, sy, thickness], -thickness / 2)
    parts = [
        Part(
            "checker_board",
            transform_points(T, board.vertices),
            board.faces,
            D.IR_REFLECTANCE["carbon_black"],
            albedo=np.full(3, D.BOARD_ALBEDO),
        )
    ]
    names, rgb = checker_reference()
    spectra = [reflectance(f"{D.CHECKER_SPECTRA}/{name}") for name in names]
    if chart is not None:
        spectra = np.frombuffer(chart).reshape(24, -1)
        names = [f"test sample {k}" for k in range(24)]
        rgb = np.clip(reflectance_rgb(spectra), 0.0, 1.0)
    h = geom.patch_size / 2
    quad = np.array(
        [[-h, -h, D.PATCH_LIFT], [h, -h, D.PATCH_LIFT], [h, h, D.PATCH_LIFT], [-h, h, D.PATCH_LIFT]]
    )
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    for k, centre in enumerate(geom.patch_centres_local()):
        verts = transform_points(T, quad + centre)
        parts.append(
            Part(
                f"patch_{k:02d} {names[k]}",
                verts,
                faces,
                float(spectra[k][-1]),  # its reflectance at 700 nm stands for 830 nm
                albedo=rgb[k].copy(),
                reflectance=spectra[k],
            )
        )
    return tuple(parts)


@lru_cache(maxsize=32)
def _board_parts(board, k: int) -> tuple[Part, ...]:
    """The calibration board in pose ``k``: a white paper face on a rigid board
    and its black squares (laser toner: carbon black, dark in the near
    infrared too), the face at the board frame's z = 0."""
    T = board.world_from_board(k)
    sx, sy = board.size
    body = _box([sx, sy, board.thickness], -board.thickness / 2)
    paper, ink = D.IR_REFLECTANCE["paper"], D.IR_REFLECTANCE["carbon_black"]
    parts = [
        Part(
            "calibration_board",
            transform_points(T, body.vertices),
            body.faces,
            paper,
            albedo=np.full(3, D.CALIBRATION_PAPER),
        )
    ]
    cols, rows = board.squares
    s = board.square
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    for b in range(rows):
        for a in range(cols):
            if (a + b) % 2:
                continue
            x0, y0 = (a - cols / 2) * s, (b - rows / 2) * s
            z = D.PATCH_LIFT
            quad = np.array([[x0, y0, z], [x0 + s, y0, z], [x0 + s, y0 + s, z], [x0, y0 + s, z]])
            parts.append(
                Part(
                    f"board_square_{a}_{b}",
                    transform_points(T, quad),
                    faces,
                    ink,
                    albedo=np.full(3, D.CALIBRATION_INK),
                )
            )
    return tuple(parts)


def scene_parts(scene: RenderScene) -> list[Part]:
    """The table, the fixtures, the checker's board and patches, and the objects of a scene."""
    cell = scene.cell
    table = _box(
        [cell.table_size[0], cell.table_size[1], D.TABLE_THICKNESS], -D.TABLE_THICKNESS / 2
    )
    parts = [
        Part(
            "table",
            table.vertices,
            table.faces,
            cell.table_ir,
            albedo=srgb_to_linear(hex_to_rgb(cell.table_colour)),
            reflectance=reflectance(cell.table_spectrum) if cell.table_spectrum else None,
            specular=D.TABLE_SPECULAR,
            shininess=D.TABLE_SHININESS,
            finish=cell.table_finish,
        )
    ]
    parts += _fixture_parts(cell.fixtures)
    if cell.checker is not None:
        geom = cell.checker.geometry()
        chart = None if scene.chart is None else np.asarray(scene.chart, np.float64).tobytes()
        parts += _checker_parts(
            tuple(geom.world_from_checker.ravel()), geom.scale, cell.checker.thickness, chart
        )
    if scene.board is not None:
        parts += _board_parts(scene.board, scene.board_pose)
    for k, obj in enumerate(scene.objects, start=1):
        mesh = build_mesh(obj.spec)
        verts = transform_points(obj.world_from_object, mesh.vertices * 1e-3)
        rho = reflectance(obj.spec.spectrum) if obj.spec.spectrum else None
        parts.append(
            Part(
                f"object_{k} {obj.spec.name}",
                verts,
                np.asarray(mesh.faces),
                obj.spec.ir,
                instance=k,
                albedo=None if rho is None else np.clip(reflectance_rgb(rho), 0.0, 1.0),
                reflectance=rho,
                spec=obj.spec,
                world_from_object=obj.world_from_object,
                specular=D.OBJECT_SPECULAR,
                shininess=D.OBJECT_SHININESS,
            )
        )
    return parts


def silhouettes(scene: RenderScene, camera) -> np.ndarray:
    """Each object's silhouette as if it were alone in the scene.

    Rays are cast only inside the image box that the object's vertices
    project to.

    Returns
    -------
    (n_objects, H, W) bool
    """
    import open3d as o3d

    h, w = camera.height, camera.width
    out = np.zeros((len(scene.objects), h, w), bool)
    for k, part in enumerate(p for p in scene_parts(scene) if p.instance > 0):
        uv, z = camera.project(part.vertices)
        ok = np.isfinite(uv).all(axis=1) & (z > 0)
        if not ok.any():
            continue
        u0, v0 = np.clip(np.floor(uv[ok].min(axis=0)).astype(int) - 1, 0, [w - 1, h - 1])
        u1, v1 = np.clip(np.ceil(uv[ok].max(axis=0)).astype(int) + 1, 0, [w - 1, h - 1])
        if u0 > u1 or v0 > v1:
            continue
        dirs = camera.rays()[v0 : v1 + 1, u0 : u1 + 1].reshape(-1, 3)
        rays = np.hstack([np.broadcast_to(camera.centre, dirs.shape), dirs]).astype(np.float32)
        alone = o3d.t.geometry.RaycastingScene()
        alone.add_triangles(
            o3d.core.Tensor(part.vertices.astype(np.float32)),
            o3d.core.Tensor(part.faces.astype(np.uint32)),
        )
        hit = np.isfinite(alone.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy())
        out[k, v0 : v1 + 1, u0 : u1 + 1] = hit.reshape(v1 - v0 + 1, u1 - u0 + 1)
    return out

"""Procedural object families built with trimesh, in millimetres (paper §IV-A, Fig. 8).

Industrial and household parts: boxes, trays with a cavity (Fig. 6c),
cylinders, tubes, cones, spheres, capsules, tori, prisms, L/T/U profiles,
gears, stars and wedges. Every builder returns a watertight mesh centred on
its bounding-box centre. :data:`FAMILIES` maps a family name to its builder
and the parameters it takes: ``"mm"`` for a length, ``"count"`` for an
integer count.
"""

from __future__ import annotations

import numpy as np
import trimesh
from shapely.geometry import Polygon

from sim.defaults import GEAR_TOOTH_FRACTION, ROUND_SECTIONS, SPHERE_SUBDIVISIONS
from texrel.errors import TexrelError

__all__ = ["FAMILIES", "ShapeError", "build_shape"]


class ShapeError(TexrelError):
    """Dimensions that do not make a valid solid of the family."""


def _require(ok: bool, message: str) -> None:
    if not ok:
        raise ShapeError(message)


def _extrude(points, length: float) -> trimesh.Trimesh:
    return trimesh.creation.extrude_polygon(Polygon(points), length)


def _box(x, y, z):
    return trimesh.creation.box([x, y, z])


def _open_box(x, y, z, wall):
    _require(2 * wall < min(x, y), f"wall {wall} must be below half of the sides {x}, {y}")
    _require(wall < z, f"wall {wall} must be below the height {z}")
    cavity = trimesh.creation.box([x - 2 * wall, y - 2 * wall, z])
    cavity.apply_translation([0.0, 0.0, wall])
    return trimesh.boolean.difference([_box(x, y, z), cavity], engine="manifold")


def _cylinder(radius, height):
    return trimesh.creation.cylinder(radius, height, sections=ROUND_SECTIONS)


def _tube(outer_radius, inner_radius, height):
    _require(
        inner_radius < outer_radius, f"inner_radius {inner_radius} must be below {outer_radius}"
    )
    bore = trimesh.creation.cylinder(inner_radius, height * 1.5, sections=ROUND_SECTIONS)
    return trimesh.boolean.difference([_cylinder(outer_radius, height), bore], engine="manifold")


def _cone(radius, height):
    return trimesh.creation.cone(radius, height, sections=ROUND_SECTIONS)


def _sphere(radius):
    return trimesh.creation.icosphere(SPHERE_SUBDIVISIONS, radius)


def _capsule(radius, length):
    return trimesh.creation.capsule(
        height=length, radius=radius, count=[ROUND_SECTIONS // 2, ROUND_SECTIONS]
    )


def _torus(major_radius, minor_radius):
    _require(
        minor_radius < major_radius, f"minor_radius {minor_radius} must be below {major_radius}"
    )
    return trimesh.creation.torus(
        major_radius,
        minor_radius,
        major_sections=ROUND_SECTIONS,
        minor_sections=ROUND_SECTIONS // 2,
    )


def _prism(sides, radius, height):
    _require(sides >= 3, f"sides must be >= 3, got {sides}")
    a = np.linspace(0.0, 2 * np.pi, sides, endpoint=False)
    return _extrude(np.column_stack([radius * np.cos(a), radius * np.sin(a)]), height)


def _l_profile(width, height, thickness, length):
    _require(
        thickness < min(width, height), f"thickness {thickness} must be below {width}, {height}"
    )
    w, h, t = width, height, thickness
    return _extrude([(0, 0), (w, 0), (w, t), (t, t), (t, h), (0, h)], length)


def _t_profile(width, height, thickness, length):
    _require(
        thickness < min(width, height), f"thickness {thickness} must be below {width}, {height}"
    )
    w, h, t = width / 2, height, thickness
    pts = [
        (-t / 2, 0),
        (t / 2, 0),
        (t / 2, h - t),
        (w, h - t),
        (w, h),
        (-w, h),
        (-w, h - t),
        (-t / 2, h - t),
    ]
    return _extrude(pts, length)


def _u_profile(width, height, thickness, length):
    _require(2 * thickness < width, f"thickness {thickness} must be below half the width {width}")
    _require(thickness < height, f"thickness {thickness} must be below the height {height}")
    w, h, t = width, height, thickness
    return _extrude(
        [(0, 0), (w, 0), (w, h), (w - t, h), (w - t, t), (t, t), (t, h), (0, h)], length
    )


def _star_polygon(n, r_out, r_in, tip_fraction):
    """Alternating outer and inner arcs: ``tip_fraction`` of each period on the tip."""
    period = 2 * np.pi / n
    pts = []
    for k in range(n):
        a = k * period
        if tip_fraction == 0:
            pts += [(r_out, a), (r_in, a + period / 2)]
        else:
            h = tip_fraction * period / 2
            pts += [
                (r_out, a - h),
                (r_out, a + h),
                (r_in, a + period / 2 - h),
                (r_in, a + period / 2 + h),
            ]
    r, a = np.array(pts).T
    return np.column_stack([r * np.cos(a), r * np.sin(a)])


def _gear(teeth, outer_radius, root_radius, thickness):
    _require(teeth >= 6, f"teeth must be >= 6, got {teeth}")
    _require(root_radius < outer_radius, f"root_radius {root_radius} must be below {outer_radius}")
    return _extrude(_star_polygon(teeth, outer_radius, root_radius, GEAR_TOOTH_FRACTION), thickness)


def _star(points, outer_radius, inner_radius, thickness):
    _require(points >= 3, f"points must be >= 3, got {points}")
    _require(
        inner_radius < outer_radius, f"inner_radius {inner_radius} must be below {outer_radius}"
    )
    return _extrude(_star_polygon(points, outer_radius, inner_radius, 0.0), thickness)


def _wedge(x, y, z):
    """A right-angled wedge: triangle (0, 0), (x, 0), (0, z) in the x-z plane, y deep."""
    mesh = _extrude([(0, 0), (x, 0), (0, z)], y)
    mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    return mesh


FAMILIES: dict[str, tuple] = {
    "box": (_box, {"x": "mm", "y": "mm", "z": "mm"}),
    "open_box": (_open_box, {"x": "mm", "y": "mm", "z": "mm", "wall": "mm"}),
    "cylinder": (_cylinder, {"radius": "mm", "height": "mm"}),
    "tube": (_tube, {"outer_radius": "mm", "inner_radius": "mm", "height": "mm"}),
    "cone": (_cone, {"radius": "mm", "height": "mm"}),
    "sphere": (_sphere, {"radius": "mm"}),
    "capsule": (_capsule, {"radius": "mm", "length": "mm"}),
    "torus": (_torus, {"major_radius": "mm", "minor_radius": "mm"}),
    "prism": (_prism, {"sides": "count", "radius": "mm", "height": "mm"}),
    "l_profile": (_l_profile, {"width": "mm", "height": "mm", "thickness": "mm", "length": "mm"}),
    "t_profile": (_t_profile, {"width": "mm", "height": "mm", "thickness": "mm", "length": "mm"}),
    "u_profile": (_u_profile, {"width": "mm", "height": "mm", "thickness": "mm", "length": "mm"}),
    "gear": (
        _gear,
        {"teeth": "count", "outer_radius": "mm", "root_radius": "mm", "thickness": "mm"},
    ),
    "star": (
        _star,
        {"points": "count", "outer_radius": "mm", "inner_radius": "mm", "thickness": "mm"},
    ),
    "wedge": (_wedge, {"x": "mm", "y": "mm", "z": "mm"}),
}


def build_shape(family: str, dims: dict) -> trimesh.Trimesh:
    """Build one procedural solid.

    Parameters
    ----------
    family : str
        A key of :data:`FAMILIES`.
    dims : dict
        The family's parameters (mm, counts), all positive.

    Returns
    -------
    trimesh.Trimesh
        Watertight, in millimetres, centred on its bounding-box centre.

    Raises
    ------
    ShapeError
        When the dimensions do not make a valid, watertight solid.
    """
    builder, params = FAMILIES[family]
    mesh = builder(**{k: dims[k] for k in params})
    mesh.apply_translation(-mesh.bounds.mean(axis=0))
    _require(mesh.is_watertight and mesh.volume > 0, f"{family} {dims} is not a watertight solid")
    return mesh

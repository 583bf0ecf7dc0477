"""Scenario files: fixed tables for tests (``scenes/tables/*.toml``).

A scenario names the objects on a table, where some of them lie (the others
are placed by the seeded placement, as ``texrel generate-tables`` does), the
layout, the lighting preset, the seed and which Kinects are on or vibrating.
It is read with the cell file's strict reader: an unknown key, a bad value,
an object the set lacks or a preset or Kinect the cell lacks is one error
naming the file and the key::

    [scenario]
    lighting = "dark"         # a preset of the cell
    seed = 3                  # placement and sensor noise
    layout = "separated"      # one of sim.placement.layouts.LAYOUTS
    backend = "raycast"       # optional

    [sensors]                 # optional
    off = ["kinect3"]         # Kinects whose projector is off: no depth
    vibrating = ["kinect1"]   # exactly these vibrate (default: the cell's)

    [[objects]]
    id = 70
    position = [0.05, -0.02]  # optional: where its centre goes on the table (m)
    yaw_deg = 30.0            # optional, with a position

    [[objects]]
    id = 1                    # placed by the seeded placement
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from sim.cell_spec import CellSpec
from sim.objects import ObjectSet
from sim.placement.layouts import LAYOUTS
from sim.render import BACKENDS
from sim.schema import Section, read_toml
from texrel.errors import TexrelError

__all__ = ["Scenario", "check_layout", "load_scenario"]


@dataclass(frozen=True)
class Scenario:
    """A fixed table.

    Attributes
    ----------
    name : str
        The file's stem.
    file : str
    obj_ids : tuple of int
    at : tuple of (x, y, yaw) or None
        Per object, its given spot (m, rad) or None (seeded placement).
    lighting : str
    seed : int
    layout : str
    backend : str
    off : tuple of str
        Kinects switched off.
    vibrating : tuple of str or None
        The Kinects that vibrate; None: as the cell says.
    """

    name: str
    file: str
    obj_ids: tuple[int, ...]
    at: tuple[tuple[float, float, float] | None, ...]
    lighting: str
    seed: int
    layout: str
    backend: str
    off: tuple[str, ...]
    vibrating: tuple[str, ...] | None


def _names(sec: Section, key: str, known: list[str]) -> tuple[str, ...]:
    value = sec.get(key)
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise sec.error(key, f"must be a list of Kinect names, got {value!r}")
    unknown = sorted(set(value) - set(known))
    if unknown:
        raise sec.error(key, f"unknown Kinects {unknown}; the cell has {known}")
    return tuple(value)


def load_scenario(path, cell: CellSpec, objects: ObjectSet) -> Scenario:
    """Read and check a scenario file against the cell and the object set.

    Raises
    ------
    ConfigError
        Naming the file, the key and the bad value.
    """
    top = Section(read_toml(path), path)
    head = top.section("scenario")
    lighting = head.string("lighting", choices=list(cell.lighting))
    seed = head.integer("seed", 0, 2**32 - 1)
    layout = head.string("layout", choices=LAYOUTS, default=LAYOUTS[0])
    backend = head.string("backend", choices=list(BACKENDS), default="raycast")
    head.done()
    kinects = [h.kinect.name for h in cell.heads]
    off, vibrating = (), None
    if top.has("sensors"):
        sensors = top.section("sensors")
        off = _names(sensors, "off", kinects) if sensors.has("off") else ()
        vibrating = _names(sensors, "vibrating", kinects) if sensors.has("vibrating") else None
        sensors.done()
    known = {o.id for o in objects.objects}
    ids, at = [], []
    for sec in top.sections("objects"):
        obj_id = sec.integer("id", 1)
        if obj_id not in known:
            raise sec.error("id", f"object {obj_id} is not in {objects.file}")
        spot = None
        if sec.has("position"):
            if layout != "separated":
                raise sec.error("position", "objects are given spots only in a separated layout")
            x, y = sec.vector("position", 2)
            spot = (x, y, math.radians(sec.number("yaw_deg", -360.0, 360.0, default=0.0)))
        elif sec.has("yaw_deg"):
            raise sec.error("yaw_deg", "needs a position")
        sec.done()
        ids.append(obj_id)
        at.append(spot)
    top.done()
    return Scenario(
        Path(path).stem,
        str(path),
        tuple(ids),
        tuple(at),
        lighting,
        seed,
        layout,
        backend,
        off,
        vibrating,
    )


def check_layout(layout: str) -> str:
    """``layout`` if it is one of :data:`sim.placement.layouts.LAYOUTS`, else TexrelError."""
    if layout not in LAYOUTS:
        raise TexrelError(f"layout must be one of {list(LAYOUTS)}, got {layout!r}")
    return layout

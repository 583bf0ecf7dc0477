"""Scenario files: fixed tables for tests (``scenes/tables/*.toml``).

A scenario names the objects on a table, where some of them lie (the others
are placed by the seeded placement, as ``texrel generate-tables`` does), the
layout, the lighting preset, the seed and which Kinects are on or vibrating.
It is read into declared models (:mod:`sim.schema`): an unknown key, a bad value,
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
from typing import Annotated

from pydantic import AfterValidator, Field, ValidationInfo, model_validator

from sim.cell_spec import CellSpec
from sim.objects import ObjectSet
from sim.placement.layouts import LAYOUTS
from sim.render import BACKENDS
from sim.schema import (
    Choice,
    FileModel,
    Integer,
    Number,
    Text,
    Vector,
    invalid,
    read_toml,
    validate,
)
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


def _preset(name: str, info: ValidationInfo) -> str:
    if name not in info.context["lighting"]:
        raise invalid(f"must be one of {info.context['lighting']}, got {name!r}")
    return name


def _kinects(names: tuple, info: ValidationInfo) -> tuple:
    unknown = sorted(set(names) - set(info.context["kinects"]))
    if unknown:
        raise invalid(f"unknown Kinects {unknown}; the cell has {info.context['kinects']}")
    return names


def _in_set(obj_id: int, info: ValidationInfo) -> int:
    if obj_id not in info.context["ids"]:
        raise invalid(f"object {obj_id} is not in {info.context['objects']}")
    return obj_id


_Kinects = Annotated[tuple[Text, ...], AfterValidator(_kinects)]


class _Head(FileModel):
    lighting: Annotated[Text, AfterValidator(_preset)]
    seed: Integer(0, 2**32 - 1)
    layout: Choice(LAYOUTS) = LAYOUTS[0]
    backend: Choice(BACKENDS) = "raycast"


class _Sensors(FileModel):
    off: _Kinects = ()
    vibrating: _Kinects | None = None


class _Object(FileModel):
    id: Annotated[Integer(1), AfterValidator(_in_set)]
    position: Vector(2) | None = None
    yaw_deg: Number(-360.0, 360.0) | None = None

    @model_validator(mode="after")
    def _yaw_with_position(self):
        if self.yaw_deg is not None and self.position is None:
            raise invalid("needs a position", "yaw_deg")
        return self


class _ScenarioFile(FileModel):
    scenario: _Head
    sensors: _Sensors = _Sensors()
    objects: Annotated[list[_Object], Field(min_length=1)]

    @model_validator(mode="after")
    def _spots_when_separated(self):
        for i, obj in enumerate(self.objects):
            if obj.position is not None and self.scenario.layout != "separated":
                raise invalid(
                    "objects are given spots only in a separated layout", f"objects[{i}].position"
                )
        return self


def load_scenario(path, cell: CellSpec, objects: ObjectSet) -> Scenario:
    """Read and check a scenario file against the cell and the object set.

    Raises
    ------
    ConfigError
        Naming the file, the key and the bad value.
    """
    m: _ScenarioFile = validate(
        _ScenarioFile,
        read_toml(path),
        path,
        lighting=list(cell.lighting),
        kinects=[h.kinect.name for h in cell.heads],
        ids={o.id for o in objects.objects},
        objects=objects.file,
    )
    head = m.scenario
    return Scenario(
        Path(path).stem,
        str(path),
        tuple(o.id for o in m.objects),
        tuple(
            None if o.position is None else (*o.position, math.radians(o.yaw_deg or 0.0))
            for o in m.objects
        ),
        head.lighting,
        head.seed,
        head.layout,
        head.backend,
        m.sensors.off,
        m.sensors.vibrating,
    )


def check_layout(layout: str) -> str:
    """``layout`` if it is one of :data:`sim.placement.layouts.LAYOUTS`, else TexrelError."""
    if layout not in LAYOUTS:
        raise TexrelError(f"layout must be one of {list(LAYOUTS)}, got {layout!r}")
    return layout

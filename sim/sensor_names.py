"""The cell's sensors by name (paper §III-B, Fig. 1b): which of them a run keeps.

A sensor is a unit of a head: its Kinect (one RGBD camera, named by the
Kinect's ``name``) or its stereo pair (two cameras,
``<stereo.name>_left`` and ``<stereo.name>_right``, named by the pair's
``name``). A run may keep some of them (``texrel generate --sensors``,
:func:`sim.cell.capture`'s ``sensors``): only their cameras are rendered and
sensed, while the cell stays whole otherwise: its workspace, the placement,
every active Kinect's projector (a kept Kinect is disturbed by the others'
patterns whether or not their images are kept) and each camera's random
draws, which are tied to the camera's place in the whole cell.
"""

from __future__ import annotations

from sim.cell_spec import CellSpec
from texrel.errors import TexrelError

__all__ = ["check_sensors", "kept_cameras", "sensor_names"]


def sensor_names(cell: CellSpec) -> dict[str, tuple[str, ...]]:
    """Every sensor of the cell, head by head (Kinect, then stereo pair), with
    its cameras' names in cell order; a name given to a Kinect and a stereo
    pair alike (the cell file allows it: their cameras' names differ) is
    refused, as it would name two sensors."""
    out: dict[str, tuple[str, ...]] = {}
    for head in cell.heads:
        kinect, left, right = head.camera_names()
        for name, cameras in ((head.kinect.name, (kinect,)), (head.stereo.name, (left, right))):
            if name in out:
                raise TexrelError(f"{cell.file}: sensor name {name!r} names two sensors")
            out[name] = cameras
    return out


def check_sensors(cell: CellSpec, names) -> tuple[str, ...] | None:
    """``names`` in the cell's order, each a sensor of the cell, at least one
    and each once (else TexrelError naming the value and the cell's sensors);
    None for every sensor (``names`` None, or all of them)."""
    if names is None:
        return None
    if isinstance(names, str):
        names = (names,)
    names, known = tuple(names), list(sensor_names(cell))
    unknown = [n for n in names if n not in known]
    if not names or unknown or len(set(names)) < len(names):
        what = f"unknown sensors {unknown}" if unknown else f"bad sensor list {list(names)}"
        raise TexrelError(f"{what}; the cell {cell.name!r} has the sensors {known}")
    return None if len(names) == len(known) else tuple(n for n in known if n in names)


def kept_cameras(cell: CellSpec, sensors=None) -> tuple[str, ...]:
    """The names of the cameras of ``sensors`` (None: every camera of the
    cell), in cell order."""
    chosen = check_sensors(cell, sensors)
    return tuple(
        camera
        for name, cameras in sensor_names(cell).items()
        if chosen is None or name in chosen
        for camera in cameras
    )

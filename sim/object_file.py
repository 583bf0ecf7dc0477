"""The object-set file's tables as declared pydantic models (keys and units as written).

:func:`sim.objects.load_objects` validates a parsed set file into
:class:`SetFile` (:func:`sim.schema.validate`), then builds each object's
mesh and checks what only the mesh shows (its size, its symmetries). An
object is a procedural solid (``shape``, one model per family of
:data:`sim.shapes.FAMILIES`) or a mesh file (``mesh``), plain (``spectrum``)
or coloured (``colour``, ``colours``, ``texture``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal, Union

import numpy as np
from pydantic import (
    AfterValidator,
    BeforeValidator,
    Discriminator,
    Field,
    Tag,
    ValidationInfo,
    create_model,
    model_validator,
)

from sim import schema
from sim.defaults import MAX_DIMENSION_MM
from sim.shapes import FAMILIES
from sim.spectra import reflectance
from sim.textures import PATTERNS
from texrel.camera import as_pose
from texrel.errors import TexrelError

__all__ = ["ObjectFile", "SetFile", "locate"]

PYBULLET_PREFIX = "pybullet_data:"


def locate(ref: str, file) -> Path:
    """The file ``ref`` names: relative to the set file's folder, or to
    pybullet's data with the ``pybullet_data:`` prefix.

    Raises
    ------
    TexrelError
        When ``ref`` leaves its folder or names no file.
    """
    if ref.startswith(PYBULLET_PREFIX):
        import pybullet_data

        base, rel = Path(pybullet_data.getDataPath()).resolve(), ref[len(PYBULLET_PREFIX) :]
    else:
        base, rel = Path(file).parent.resolve(), ref
    path = (base / rel).resolve()
    if Path(rel).is_absolute() or not path.is_relative_to(base):
        raise TexrelError(f"path escapes its folder {str(base)!r}: {ref!r}")
    if not path.is_file():
        raise TexrelError(f"file not found: {ref!r} (looked at {str(path)!r})")
    return path


def _existing(ref: str, info: ValidationInfo) -> str:
    try:
        locate(ref, info.context["file"])
    except TexrelError as exc:
        raise schema.invalid(str(exc)) from None
    return ref


FileRef = Annotated[schema.Text, AfterValidator(_existing)]
"""A file next to the set file (see :func:`locate`)."""


def _family(name: str, dims: dict) -> type[schema.FileModel]:
    """The ``shape`` table of family ``name``: its parameters in mm or counts."""
    fields = {
        key: (
            schema.Integer(1, 1000)
            if kind == "count"
            else schema.Number(0, MAX_DIMENSION_MM, lo_open=True)
        )
        for key, kind in dims.items()
    }
    return create_model(f"Shape_{name}", __base__=schema.FileModel, family=Literal[name], **fields)


Shape = Annotated[
    Union[tuple(_family(n, dims) for n, (_, dims) in FAMILIES.items())],  # noqa: UP007
    Discriminator("family"),
]
"""A ``shape`` table: ``family`` and that family's parameters."""


class _Image(schema.FileModel):
    pattern: Literal["image"]
    image: FileRef
    size: schema.Number(0, lo_open=True)


class _Print(schema.FileModel):
    pattern: Literal[tuple(p for p in PATTERNS if p != "image")]
    colour: schema.Colour
    period: schema.Number(0, lo_open=True)
    seed: schema.Integer(0)


Texture = Annotated[_Image | _Print, Discriminator("pattern")]


def _rigid(values):
    try:
        as_pose(np.array(values).reshape(4, 4))
    except TexrelError as exc:
        raise schema.invalid(f"not a rigid transform ({exc})") from None
    return values


_Rigid = Annotated[schema.Vector(16), AfterValidator(_rigid)]


class _NoSymmetry(schema.FileModel):
    kind: Literal["none"]


class _Discrete(schema.FileModel):
    kind: Literal["discrete"]
    transforms: list[_Rigid]

    @model_validator(mode="after")
    def _some(self):
        if not self.transforms:
            raise schema.invalid("a discrete symmetry needs at least one transform", "transforms")
        return self


class _Continuous(schema.FileModel):
    kind: Literal["continuous"]
    axis: Annotated[schema.Vector(3), schema.rule(any, "must not be the zero vector")]
    transforms: tuple[_Rigid, ...] = ()


Symmetry = Annotated[
    _NoSymmetry | _Discrete | _Continuous,
    BeforeValidator(lambda v: {"kind": "none"} if v == "none" else v),
    Discriminator("kind"),
]
"""``symmetry = "none"`` or a table: ``kind`` and its transforms or axis."""


class _Parts(schema.FileModel):
    top: schema.Colour | None = None
    bottom: schema.Colour | None = None
    side: schema.Colour | None = None
    inner: schema.Colour | None = None


class ObjectFile(schema.Surface):
    """An ``[[objects]]`` entry: what both kinds share."""

    id: schema.Integer(1)
    name: schema.Text
    spectrum: schema.Spectrum(reflectance) | None = None
    colour: schema.Colour | None = None
    colours: _Parts | None = None
    texture: Texture | None = None
    symmetry: Symmetry = _NoSymmetry(kind="none")

    @model_validator(mode="after")
    def _plain_or_coloured(self):
        if self.spectrum is None:
            if self.colour is None:
                raise schema.invalid("missing key", "colour")
            return self
        for key in ("colour", "colours", "texture"):
            if getattr(self, key) is not None:
                raise schema.invalid(
                    "an object with a spectrum is plain: give no colour or texture", key
                )
        return self


class Shaped(ObjectFile):
    """A procedural solid."""

    shape: Shape


class Meshed(ObjectFile):
    """A mesh file, ``scale`` its units to mm."""

    mesh: FileRef
    scale: schema.Number(0, lo_open=True)
    watertight: schema.Flag = False


def _one_kind(data):
    if isinstance(data, dict) and ("shape" in data) == ("mesh" in data):
        raise schema.invalid("give exactly one of 'shape' or 'mesh'", "shape")
    return data


def _kind(data) -> str:
    return "solid" if isinstance(data, dict) and "shape" in data else "file"


_Entry = Annotated[
    Annotated[Shaped, Tag("solid")] | Annotated[Meshed, Tag("file")], Discriminator(_kind)
]


class _Set(schema.FileModel):
    name: schema.Name


class SetFile(schema.FileModel):
    """A whole object-set file (``scenes/objects100.toml`` shows every key)."""

    set: _Set
    objects: Annotated[list[Annotated[_Entry, BeforeValidator(_one_kind)]], Field(min_length=1)]

"""Declared reading of TOML scene files (pydantic v2).

Each file format declares its tables as pydantic models (:class:`FileModel`,
or a spec class made a pydantic dataclass with :data:`STRICT`) whose fields
carry their constraints in their types: :func:`Number`, :func:`Integer`,
:func:`Vector`, :func:`Choice`, :data:`Name`, :data:`Colour`,
:func:`Spectrum`. :func:`validate` reads a parsed table into one and turns
pydantic's first error into one :class:`~texrel.errors.ConfigError` naming
the file, the key path and the bad value, e.g.
``cell.toml: heads[0].kinect.fx: must be > 0, got -5.0``. Models forbid
unknown keys, and their field types convert nothing: a string is no
number, 1 is no boolean.
"""

from __future__ import annotations

import functools
import re
import tomllib
from pathlib import Path
from typing import Annotated, Any

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    Strict,
    TypeAdapter,
    ValidationError,
    ValidationInfo,
)
from pydantic_core import PydanticCustomError

from sim.defaults import IR_REFLECTANCE
from texrel.errors import ConfigError, TexrelError

__all__ = [
    "NAME",
    "STRICT",
    "Choice",
    "Colour",
    "FileModel",
    "Flag",
    "Integer",
    "Material",
    "Name",
    "Number",
    "Spectrum",
    "Surface",
    "Text",
    "Vector",
    "invalid",
    "read_toml",
    "rule",
    "validate",
]

NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_-]*$")
_HEX = re.compile(r"^#[0-9a-fA-F]{6}$")

STRICT = ConfigDict(extra="forbid", allow_inf_nan=False)
"""The configuration of every declared table: no unknown key (a spec class
read from a file is ``pydantic.dataclasses.dataclass(frozen=True,
config=STRICT)``). The field types below are strict: they convert nothing."""

Flag = Annotated[bool, Strict()]
"""true or false (1 is no boolean)."""

Text = Annotated[str, Strict()]
"""A string."""


class FileModel(BaseModel):
    """A table of a scene file as written (keys and units of the file)."""

    model_config = STRICT | ConfigDict(frozen=True)


def read_toml(path) -> dict:
    """Parse a TOML file; a missing or malformed file raises ConfigError."""
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(path, "", "file not found") from None
    except IsADirectoryError:
        raise ConfigError(path, "", "is a directory, not a TOML file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(path, "", f"not valid TOML ({exc})") from None


def invalid(message: str, key: str = "") -> PydanticCustomError:
    """The error a validator raises: ``message`` is shown as it is, at
    ``key`` (a key path below the validated table, e.g. ``heads[0].look_at``;
    ``""``: the table or field itself)."""
    return PydanticCustomError(
        "texrel", message.replace("{", "{{").replace("}", "}}"), {"key": key}
    )


def _num(v) -> str:
    return str(int(v)) if isinstance(v, float) and v.is_integer() else str(v)


_MESSAGES = {
    "missing": "missing key",
    "extra_forbidden": "unknown key (value {input})",
    "unexpected_keyword_argument": "unknown key (value {input})",
    "int_type": "must be an integer, got {input}",
    "float_type": "must be a number, got {input}",
    "bool_type": "must be true or false, got {input}",
    "string_type": "must be a string, got {input}",
    "finite_number": "must be finite, got {input}",
    "greater_than": "must be > {gt}, got {input}",
    "greater_than_equal": "must be >= {ge}, got {input}",
    "less_than_equal": "must be <= {le}, got {input}",
    "model_type": "must be a table, got {input}",
    "dataclass_type": "must be a table, got {input}",
    "dict_type": "must be a table, got {input}",
    "list_type": "must be an array, got {input}",
    "tuple_type": "must be an array, got {input}",
    "too_short": "needs at least {min_length} entries, got {actual_length}",
    "union_tag_not_found": "missing key",
}


def _key_path(data, loc: tuple, missing: bool) -> str:
    """The TOML key path of pydantic's ``loc``: the steps that name a key or
    an index of ``data`` (a union's tag is no key), and, for a ``missing``
    key, the last step."""
    out, node = "", data
    for i, step in enumerate(loc):
        if isinstance(step, int) and isinstance(node, list) and step < len(node):
            out, node = _join(out, f"[{step}]"), node[step]
        elif isinstance(node, dict) and step in node:
            out, node = _join(out, str(step)), node[step]
        elif missing and i == len(loc) - 1:
            out = _join(out, str(step))
    return out


def _message(error: dict) -> str:
    if error["type"] == "texrel":
        return error["msg"]
    if error["type"] == "union_tag_invalid":
        tags = error["ctx"]["expected_tags"]
        return f"must be one of [{tags}], got {error['ctx']['tag']!r}"
    ctx = {k: _num(v) for k, v in error.get("ctx", {}).items()}
    template = _MESSAGES.get(error["type"])
    if template is None:
        return f"{error['msg']}, got {error['input']!r}"
    return template.format(input=repr(error["input"]), **ctx)


def validate(model, data: dict, file, path: str = "", **context) -> Any:
    """Read ``data`` (a parsed table at key ``path`` of ``file``) into ``model``.

    Parameters
    ----------
    model : type
        A :class:`FileModel` or a pydantic dataclass.
    data : dict
    file : str or Path
        For error messages; also ``info.context["file"]`` of field validators.
    path : str
        Key path of ``data`` in the file (``""``: the file's top).
    **context
        More validation context (e.g. the cell's lighting preset names).

    Raises
    ------
    ConfigError
        At the outermost problem (the first of those nearest the top):
        the file, the key path and the message.
    """
    try:
        return _adapter(model).validate_python(data, context={"file": str(file), **context})
    except ValidationError as exc:
        # the outermost problem first (a missing table before a bad key in another)
        error = min(exc.errors(include_url=False), key=lambda e: len(e["loc"]))
        ctx = error.get("ctx", {})
        extra = ctx.get("key") or (
            ctx["discriminator"].strip("'") if "discriminator" in ctx else ""
        )
        key = _join(path, _key_path(data, error["loc"], error["type"] == "missing"), extra)
        raise ConfigError(file, key, _message(error)) from None


def _join(*parts: str) -> str:
    """Key paths joined: ``a``, ``b`` -> ``a.b``; ``a``, ``[0]`` -> ``a[0]``."""
    out = ""
    for part in filter(None, parts):
        out += part if part.startswith("[") or not out else f".{part}"
    return out


@functools.cache
def _adapter(model) -> TypeAdapter:
    return TypeAdapter(model)


def Number(lo=None, hi=None, *, lo_open: bool = False) -> Any:
    """A finite number within ``[lo, hi]`` (``(lo, hi]`` when ``lo_open``); an
    integer is taken as a float."""
    low = Field(gt=lo) if lo_open else Field(ge=lo)
    return Annotated[float, Strict(), low, Field(le=hi)]


def Integer(lo=None, hi=None) -> Any:
    """An integer within ``[lo, hi]``."""
    return Annotated[int, Strict(), Field(ge=lo, le=hi)]


def rule(test, message: str) -> AfterValidator:
    """An after-validator: the value passes ``test`` or fails with
    ``message`` (``{value}`` in it: the value, a tuple shown as a list)."""

    def check(value):
        if not test(value):
            raise invalid(message.format(value=list(value) if isinstance(value, tuple) else value))
        return value

    return AfterValidator(check)


Name = Annotated[
    Text,
    rule(NAME.match, "must be a letter then letters, digits, _ or -, got {value!r}"),
]
"""An identifier: a letter, then letters, digits, ``_`` or ``-``."""

Colour = Annotated[
    Text,
    rule(_HEX.match, "must be an sRGB hex colour like '#a0b1c2', got {value!r}"),
    AfterValidator(str.lower),
]
"""An sRGB hex colour ``#rrggbb`` (read in lower case)."""


def Choice(values) -> Any:
    """A string, one of ``values``."""
    values = list(values)
    return Annotated[Text, rule(values.__contains__, f"must be one of {values}, got {{value!r}}")]


def _list_of(n: int):
    def check(value):
        if not isinstance(value, list | tuple) or len(value) != n:
            raise invalid(f"must be a list of {n} numbers, got {value!r}")
        return tuple(value)

    return check


def Vector(n: int, lo=None, hi=None, *, of: type = float) -> Any:
    """A list of ``n`` finite numbers (of type ``of``) each within
    ``[lo, hi]``, read as a tuple."""
    item = Annotated[of, Strict(), Field(ge=lo, le=hi)]
    return Annotated[tuple[item, ...], BeforeValidator(_list_of(n))]


def Spectrum(resolve) -> Any:
    """A spectrum name that ``resolve`` accepts; a CSV file is taken relative
    to the TOML file (the working directory outside a file) and read as an
    absolute path."""

    def check(value: str, info: ValidationInfo) -> str:
        if value.lower().endswith(".csv"):
            base = Path(info.context["file"]).parent if info.context else Path.cwd()
            value = str((base / value).resolve())
        try:
            resolve(value)
        except TexrelError as exc:
            raise invalid(str(exc)) from None
        return value

    return Annotated[Text, AfterValidator(check)]


Material = Choice(IR_REFLECTANCE)
"""A surface material of :data:`~sim.defaults.IR_REFLECTANCE`."""


class Surface(FileModel):
    """A surface's near-infrared reflectance at the Kinect projector's 830 nm:
    ``ir_reflectance`` (0-1) where given, else that of its ``material``
    (:data:`~sim.defaults.IR_REFLECTANCE`; subclasses set the default)."""

    material: Material = "plastic"
    ir_reflectance: Number(0.0, 1.0) | None = None

    @property
    def ir(self) -> float:
        """The reflectance (0-1)."""
        return IR_REFLECTANCE[self.material] if self.ir_reflectance is None else self.ir_reflectance

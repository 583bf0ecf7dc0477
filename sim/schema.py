"""Strict reading of TOML scene files.

:class:`Section` reads one table and remembers the keys it read, so that an
unknown key, a missing key, a wrong type or an out-of-range value each raise
one :class:`~texrel.errors.ConfigError` naming the file, the key path and
the bad value. Every scene format (cell, object sets) reads through it.
"""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

from sim.defaults import IR_REFLECTANCE
from texrel.errors import ConfigError, TexrelError

__all__ = ["NAME", "Section", "ir_reflectance", "read_toml", "spectrum_name"]

_REQUIRED = object()
_HEX = re.compile(r"^#[0-9a-fA-F]{6}$")
NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_-]*$")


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


class Section:
    """Strict reader of one TOML table.

    Every getter records the key it reads; :meth:`done` rejects the keys that
    were never read, so a typo in a file is an error, not a silent default.

    Parameters
    ----------
    data : dict
        The parsed table.
    file : str
        File name for error messages.
    path : str
        Key path of this table inside the file (``""`` at the top).
    """

    def __init__(self, data: dict, file, path: str = ""):
        self.data, self.file, self.path = data, str(file), path
        self._read: set[str] = set()

    def key(self, key: str) -> str:
        """Full key path of ``key``."""
        return f"{self.path}.{key}" if self.path else key

    def error(self, key: str, message: str) -> ConfigError:
        """A ConfigError at ``key`` of this table."""
        return ConfigError(self.file, self.key(key) if key else self.path, message)

    def has(self, key: str) -> bool:
        """Whether ``key`` is present."""
        return key in self.data

    def get(self, key: str, default=_REQUIRED):
        """The raw value at ``key`` (or ``default`` when absent)."""
        self._read.add(key)
        if key not in self.data:
            if default is _REQUIRED:
                raise self.error(key, "missing key")
            return default
        return self.data[key]

    def number(self, key, lo=None, hi=None, default=_REQUIRED, *, lo_open=False, integer=False):
        """A number within ``[lo, hi]`` (``(lo, hi]`` when ``lo_open``)."""
        value = self.get(key, default)
        kinds = (int,) if integer else (int, float)
        if isinstance(value, bool) or not isinstance(value, kinds):
            want = "an integer" if integer else "a number"
            raise self.error(key, f"must be {want}, got {value!r}")
        if not math.isfinite(value):
            raise self.error(key, f"must be finite, got {value!r}")
        if lo is not None and (value <= lo if lo_open else value < lo):
            raise self.error(key, f"must be {'>' if lo_open else '>='} {lo}, got {value!r}")
        if hi is not None and value > hi:
            raise self.error(key, f"must be <= {hi}, got {value!r}")
        return value if integer else float(value)

    def integer(self, key, lo=None, hi=None, default=_REQUIRED) -> int:
        """An integer within ``[lo, hi]``."""
        return self.number(key, lo, hi, default, integer=True)

    def boolean(self, key, default=_REQUIRED) -> bool:
        """A boolean."""
        value = self.get(key, default)
        if not isinstance(value, bool):
            raise self.error(key, f"must be true or false, got {value!r}")
        return value

    def string(self, key, choices=None, default=_REQUIRED, pattern=None) -> str:
        """A string, optionally one of ``choices`` or matching ``pattern``."""
        value = self.get(key, default)
        if not isinstance(value, str):
            raise self.error(key, f"must be a string, got {value!r}")
        if choices is not None and value not in choices:
            raise self.error(key, f"must be one of {list(choices)}, got {value!r}")
        if pattern is not None and not pattern.match(value):
            raise self.error(key, f"bad value {value!r}")
        return value

    def name(self, key) -> str:
        """An identifier: a letter, then letters, digits, ``_`` or ``-``."""
        value = self.string(key)
        if not NAME.match(value):
            raise self.error(key, f"must be a letter then letters, digits, _ or -, got {value!r}")
        return value

    def colour(self, key, default=_REQUIRED) -> str:
        """An sRGB hex colour ``#rrggbb``."""
        value = self.string(key, default=default)
        if not _HEX.match(value):
            raise self.error(key, f"must be an sRGB hex colour like '#a0b1c2', got {value!r}")
        return value.lower()

    def vector(self, key, n: int, lo=None, hi=None, default=_REQUIRED) -> tuple[float, ...]:
        """A list of ``n`` numbers, each within ``[lo, hi]``."""
        value = self.get(key, default)
        if not isinstance(value, list) or len(value) != n:
            raise self.error(key, f"must be a list of {n} numbers, got {value!r}")
        out = []
        for i, v in enumerate(value):
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise self.error(f"{key}[{i}]", f"must be a finite number, got {v!r}")
            if (lo is not None and v < lo) or (hi is not None and v > hi):
                raise self.error(f"{key}[{i}]", f"must lie in [{lo}, {hi}], got {v!r}")
            out.append(float(v))
        return tuple(out)

    def vector_list(self, key, n: int) -> list[tuple[float, ...]]:
        """A list of lists of ``n`` numbers each."""
        value = self.get(key)
        if not isinstance(value, list):
            raise self.error(key, f"must be a list of {n}-number lists, got {value!r}")
        rows = Section({f"{key}[{i}]": v for i, v in enumerate(value)}, self.file, self.path)
        return [rows.vector(f"{key}[{i}]", n) for i in range(len(value))]

    def section(self, key, default=_REQUIRED) -> Section:
        """The sub-table at ``key``."""
        value = self.get(key, default)
        if not isinstance(value, dict):
            raise self.error(key, f"must be a table, got {value!r}")
        return Section(value, self.file, self.key(key))

    def sections(self, key, default=_REQUIRED, min_len=1) -> list[Section]:
        """The array of tables at ``key``, at least ``min_len`` long."""
        value = self.get(key, default)
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise self.error(key, f"must be an array of tables, got {value!r}")
        if len(value) < min_len:
            raise self.error(key, f"needs at least {min_len} entries, got {len(value)}")
        return [Section(v, self.file, f"{self.key(key)}[{i}]") for i, v in enumerate(value)]

    def done(self) -> None:
        """Reject keys that were never read."""
        unknown = sorted(set(self.data) - self._read)
        if unknown:
            raise self.error(unknown[0], f"unknown key (value {self.data[unknown[0]]!r})")


def spectrum_name(sec: Section, key: str, resolve, default=_REQUIRED) -> str:
    """A spectrum name at ``key`` that ``resolve`` accepts; a CSV file is
    taken relative to the TOML file and returned as an absolute path."""
    value = sec.string(key, default=default)
    if value.lower().endswith(".csv"):
        value = str((Path(sec.file).parent / value).resolve())
    try:
        resolve(value)
    except TexrelError as exc:
        raise sec.error(key, str(exc)) from None
    return value


def ir_reflectance(sec: Section, material: str) -> float:
    """A surface's near-infrared reflectance at the Kinect projector's 830 nm:
    ``ir_reflectance`` (0-1) where given, else that of its ``material``
    (:data:`~sim.defaults.IR_REFLECTANCE`; ``material`` is the default)."""
    name = sec.string("material", tuple(IR_REFLECTANCE), default=material)
    return sec.number("ir_reflectance", 0.0, 1.0, default=IR_REFLECTANCE[name])

"""Argument types the command lines share: each turns one argument's text
into its value or refuses it with a message naming what was wrong, which
argparse prints on one line (``texrel VERB: error: argument --NAME: ...``)
before exiting with status 2, so a bad argument writes nothing.

Choices come from the library's registries (``choice_of``), looked up when
the argument is parsed, so that ``texrel --help`` imports none of them.

Each flag has one meaning (``--cell`` a cell file, ``--object-set`` an
object-set file, ``--object-ids`` an id set, ``--scene-id`` a BOP scene);
:func:`add_renamed` keeps a flag's former spelling working with a warning.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from importlib import import_module

__all__ = [
    "add_renamed",
    "choice_of",
    "choices_of",
    "count_range",
    "fraction",
    "id_ranges",
    "non_negative_int",
    "positive_int",
]


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None


def positive_int(text: str) -> int:
    """``'3'`` -> 3; refuses 0, negatives and non-integers."""
    value = _int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {value}")
    return value


def non_negative_int(text: str) -> int:
    """``'0'`` -> 0; refuses negatives (a seed, a count that may be zero)."""
    value = _int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {value}")
    return value


def fraction(text: str) -> float:
    """``'0.2'`` -> 0.2; refuses values outside (0, 1) and non-numbers."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0.0 < value < 1.0:
        raise argparse.ArgumentTypeError(f"must be between 0 and 1, got {text}")
    return value


def id_ranges(text: str) -> tuple[int, ...]:
    """``'1-20,25'`` -> (1, ..., 20, 25); ids from 1, each range ascending."""
    out = []
    for part in text.split(","):
        lo, _, hi = part.strip().partition("-")
        try:
            a, b = int(lo), int(hi or lo)
        except ValueError:
            raise argparse.ArgumentTypeError(f"bad id range {part!r} (use e.g. 1-20,25)") from None
        if a < 1 or b < a:
            raise argparse.ArgumentTypeError(f"bad id range {part!r}")
        out += range(a, b + 1)
    return tuple(out)


def count_range(text: str) -> tuple[int, int]:
    """``'3-6'`` -> (3, 6), ``'4'`` -> (4, 4): one range of counts from 1."""
    lo, dash, hi = text.strip().partition("-")
    try:
        a, b = int(lo), int(hi) if dash else int(lo)
    except ValueError:
        raise argparse.ArgumentTypeError(f"bad range {text!r} (use LO-HI, e.g. 3-6)") from None
    if not 1 <= a <= b:
        raise argparse.ArgumentTypeError(f"bad range {text!r}: need 1 <= LO <= HI")
    return a, b


def _registry(module: str, name: str):
    return getattr(import_module(module), name)


def choice_of(module: str, name: str) -> Callable[[str], str]:
    """A type accepting one name of the registry ``module.name`` (a tuple of
    names or a dict keyed by them)."""

    def parse(text: str) -> str:
        known = list(_registry(module, name))
        if text not in known:
            raise argparse.ArgumentTypeError(f"unknown {text!r}; choose from {known}")
        return text

    return parse


def choices_of(module: str, name: str) -> Callable[[str], tuple[str, ...]]:
    """A type accepting comma-separated names of the registry ``module.name``,
    at least one, each once."""

    def parse(text: str) -> tuple[str, ...]:
        names = tuple(p.strip() for p in text.split(",") if p.strip())
        known = list(_registry(module, name))
        unknown = [n for n in names if n not in known]
        if not names or unknown or len(set(names)) < len(names):
            what = f"unknown {unknown}" if unknown else f"bad list {text!r}"
            raise argparse.ArgumentTypeError(f"{what}; choose one or more of {known}")
        return names

    return parse


class _Renamed(argparse.Action):
    """Stores the value; says on stderr when the former spelling was used."""

    def __call__(self, parser, namespace, values, option_string=None):
        new, old = self.option_strings
        if option_string == old:
            print(f"{parser.prog}: warning: {old} is now {new}", file=sys.stderr)
        setattr(namespace, self.dest, values)


def add_renamed(parser: argparse.ArgumentParser, new: str, old: str, **kwargs) -> None:
    """Add the option ``new`` (argparse keywords ``kwargs``), still read under
    its former spelling ``old`` with a warning; ``--help`` names both."""
    help_ = kwargs.pop("help", "")
    kwargs["help"] = f"{help_} ({old}: former spelling)" if help_ else f"({old}: former spelling)"
    parser.add_argument(new, old, action=_Renamed, **kwargs)

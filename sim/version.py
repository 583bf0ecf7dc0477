"""The code version: a hash of the ``texrel`` and ``sim`` sources, which keys
every cache the simulator keeps on disk (captures, models, calibrations)."""

from __future__ import annotations

import hashlib
from functools import lru_cache
from importlib import import_module
from pathlib import Path

__all__ = ["code_version"]


@lru_cache(maxsize=1)
def code_version() -> str:
    """A hash of every source file of the ``texrel`` and ``sim`` packages."""
    digest = hashlib.sha256()
    for package in ("texrel", "sim"):
        root = Path(import_module(package).__file__).resolve().parent
        for path in sorted(root.rglob("*.py")):
            digest.update(str(path.relative_to(root.parent)).encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]

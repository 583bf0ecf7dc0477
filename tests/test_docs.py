"""The documents name what exists: every ``texrel.…`` or ``sim.…`` name they
quote in backticks and every name their Python examples import from texrel
or sim exist, every relative link between them resolves, and the README
stays a README (at most 320 lines)."""

import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
DOTTED = re.compile(r"`((?:texrel|sim)(?:\.[A-Za-z_][A-Za-z0-9_]*)+)(?:\(\))?`")
LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")
IMPORT = re.compile(r"^from ((?:texrel|sim)[\w.]*) import ([\w, ]+)$", re.M)
NOT_MODULES = {"texrel.verbs"}  # the entry point group other packages add verbs through


def _resolves(name: str) -> bool:
    """Whether ``name`` is a module, or an attribute path inside one."""
    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:k]))
        except ImportError:
            continue
        for attr in parts[k:]:
            if not hasattr(obj, attr):
                return False
            obj = getattr(obj, attr)
        return True
    return False


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_every_quoted_name_and_link_exists(doc):
    text = doc.read_text()
    quoted = {n for n in DOTTED.findall(text) if n not in NOT_MODULES}
    imported = {f"{m}.{n.strip()}" for m, names in IMPORT.findall(text) for n in names.split(",")}
    missing = sorted(n for n in quoted | imported if not _resolves(n))
    assert not missing, f"{doc.name} names what does not exist: {missing}"
    links = [m for m in LINK.findall(text) if not re.match(r"[a-z]+:", m)]
    broken = sorted({m for m in links if not (doc.parent / m).exists()})
    assert not broken, f"{doc.name} links to missing files: {broken}"


def test_the_readme_is_short():
    lines = len((ROOT / "README.md").read_text().splitlines())
    assert lines <= 320, f"README.md has {lines} lines"

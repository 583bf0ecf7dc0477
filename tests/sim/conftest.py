"""Fixtures shared by the simulator's tests: the default cell and object set."""

from pathlib import Path

import pytest

from sim.config import load_cell
from sim.objects import load_objects

ROOT = Path(__file__).parents[2]


@pytest.fixture(scope="module")
def cell():
    return load_cell(ROOT / "scenes" / "workcell.toml")


@pytest.fixture(scope="module")
def objects():
    return load_objects(ROOT / "scenes" / "objects100.toml")

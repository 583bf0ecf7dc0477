"""texrel installs and runs without the simulator.

A fresh virtual environment gets the ``texrel`` distribution alone, built
from this checkout with its declared dependencies from the package index;
none of pybullet, mitsuba, the simulator's other dependencies or its ``sim``
package is importable there, the command line offers texrel's verbs only,
and the plain-BOP test (``train``, ``evaluate``, ``recognize`` and ``pose``
on a dataset made without the simulator) passes in it.
"""

import shutil
import subprocess
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
SIMULATOR_ONLY = ("sim", "pybullet", "mitsuba", "shapely", "manifold3d", "mapbox_earcut")


def _run(cmd, cwd, timeout):
    done = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, f"{cmd}:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    return done.stdout


@pytest.fixture(scope="module")
def alone(tmp_path_factory):
    """The fresh environment's python, and a folder outside the checkout to run it in."""
    work = tmp_path_factory.mktemp("texrel-alone")
    # the distribution's files, copied: pip builds in the source folder
    source = work / "source"
    shutil.copytree(
        ROOT / "texrel", source / "texrel", ignore=shutil.ignore_patterns("__pycache__")
    )
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, source / name)
    venv.create(work / "env", with_pip=True)
    python = work / "env" / "bin" / "python"
    _run([python, "-m", "pip", "install", "-q", f"{source}[testing]"], work, 1200)
    return python, tmp_path_factory.mktemp("cwd")


def test_texrel_alone_has_no_simulator_and_passes_the_plain_bop_test(alone):
    python, cwd = alone
    # -I: neither the current folder nor user site-packages on the path
    find = "import importlib.util as u, sys; print(*[m for m in sys.argv[1:] if u.find_spec(m)])"
    assert _run([python, "-I", "-c", find, *SIMULATOR_ONLY, "texrel"], cwd, 60).split() == [
        "texrel"
    ]
    installed = _run([python, "-I", "-c", "import texrel; print(texrel.__file__)"], cwd, 60)
    assert not Path(installed.strip()).is_relative_to(ROOT)  # the installed copy, not this tree
    verbs = _run([python.parent / "texrel", "--help"], cwd, 120)
    assert "pose" in verbs and "generate" not in verbs and "check-cell" not in verbs
    test = ROOT / "tests" / "texrel" / "test_plain_bop.py"
    out = _run(
        [python, "-I", "-m", "pytest", test, "-p", "no:cacheprovider", "-o", "addopts=", "-q"],
        cwd,
        900,
    )
    assert " passed" in out and "skipped" not in out and "deselected" not in out, out

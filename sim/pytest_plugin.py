"""pytest plugin: the simulated work cell as fixtures (``docs/testing.md``).

Installed with texrel through the ``pytest11`` entry point: a test file needs
no conftest. Fixtures:

``workcell`` (session)
    A :class:`sim.workcell.Workcell` of the cell given by ``--texrel-scene``
    (or the ini option ``texrel_scene``; default the project's cell), the
    object set of ``--texrel-objects`` / ``texrel_objects`` and the scenario
    folder of ``--texrel-scenarios`` / ``texrel_scenarios``. Its captures and
    models are cached under pytest's cache directory (``--cache-clear``
    empties it).
``texrel_baseline``
    Records figures and renders as baselines through pytest-regressions
    (``--force-regen`` rewrites them) and compares later runs with
    tolerances; a render that differs by more than its tolerance fails with a
    diff image beside the obtained one.

Ini paths are relative to the ini file, command-line paths to the current
folder. The terminal summary says how many captures were rendered and how
many came from a cache.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

__all__ = ["Baseline"]

_OPTIONS = {
    "scene": ("the cell TOML file", "workcell.toml"),
    "objects": ("the object-set TOML file", "objects100.toml"),
    "scenarios": ("the folder of scenario TOML files", "tables"),
}
_CELLS = pytest.StashKey[list]()


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("texrel", "texrel simulated work cell")
    for name, (what, default) in _OPTIONS.items():
        group.addoption(
            f"--texrel-{name}", dest=f"texrel_{name}", help=f"{what} (default scenes/{default})"
        )
        parser.addini(f"texrel_{name}", f"texrel: {what}, relative to the ini file", default="")


def _path(config: pytest.Config, name: str) -> Path:
    given = config.getoption(f"texrel_{name}")
    if given:
        return Path(given).resolve()
    ini = config.getini(f"texrel_{name}")
    if ini:
        base = config.inipath.parent if config.inipath else config.rootpath
        return (base / ini).resolve()
    from sim.workcell import SCENES

    return SCENES / _OPTIONS[name][1]


def pytest_configure(config: pytest.Config) -> None:
    config.stash[_CELLS] = []


@pytest.fixture(scope="session")
def workcell(request: pytest.FixtureRequest):
    """The simulated cell (see :class:`sim.workcell.Workcell`)."""
    from sim.workcell import Workcell
    from texrel.errors import TexrelError

    config = request.config
    cache = getattr(config, "cache", None)  # absent under -p no:cacheprovider
    cache = cache.mkdir("texrel") if cache is not None else None
    try:
        cell = Workcell(*(_path(config, n) for n in _OPTIONS), cache=cache)
    except TexrelError as exc:
        problem = str(exc)
    else:
        problem = None
    if problem is not None:  # outside the except block: one line, no chained traceback
        pytest.fail(f"texrel workcell: {problem}", pytrace=False)
    config.stash[_CELLS].append(cell)
    yield cell
    cell.close()


def pytest_terminal_summary(terminalreporter, config: pytest.Config) -> None:
    cells = config.stash.get(_CELLS, [])
    if not cells:
        return
    count = {k: sum(getattr(c, k) for c in cells) for k in ("rendered", "from_disk", "trained")}
    memory = sum(c.from_memory for c in cells)
    terminalreporter.write_line(
        f"texrel: {count['rendered']} captures rendered, {count['from_disk']} read from the "
        f"disk cache, {memory} reused in memory; {count['trained']} models trained"
    )


class Baseline:
    """Baselines of one test, stored by pytest-regressions beside the test file
    (in a folder named after the module)."""

    def __init__(self, request: pytest.FixtureRequest):
        self._request = request

    def figures(
        self, values: dict, tolerances=None, default_tolerance=None, basename=None, floors=None
    ):
        """Compare figures (name -> number) with their baseline (``num_regression``).

        Parameters
        ----------
        values : dict of str -> float
        tolerances : dict of name -> {"atol": ..., "rtol": ...}, optional
        default_tolerance : dict, optional
            For the figures without their own (default rtol 1e-6).
        basename : str, optional
            File name of the baseline (default the test's name).
        floors : dict of name -> (">=" or "<=", limit), optional
            What the figures must reach against the ground truth whatever the
            baseline holds (the test's own limits): a figure beyond its floor
            fails the test, and is neither compared nor stored, so that
            ``--force-regen`` cannot record it.
        """
        __tracebackhide__ = True
        broken = []
        for name, (op, limit) in (floors or {}).items():
            if op not in (">=", "<="):
                raise ValueError(f"floor of {name!r}: use '>=' or '<=', got {op!r}")
            value = float(values[name])
            if not (value >= limit if op == ">=" else value <= limit):
                broken.append(f"{name} = {value:g}, needs {op} {limit:g}")
        if broken:
            raise AssertionError(
                "figures break their ground-truth floors (not stored): " + "; ".join(broken)
            )
        check = self._request.getfixturevalue("num_regression")
        data = {k: np.atleast_1d(np.asarray(v, np.float64)) for k, v in values.items()}
        check.check(
            data,
            basename=basename,
            tolerances=tolerances,
            default_tolerance=default_tolerance or {"rtol": 1e-6, "atol": 1e-12},
        )

    def render(self, image: np.ndarray, max_difference: float = 1.0, basename=None) -> None:
        """Compare an (H, W, 3) uint8 image with its baseline PNG.

        ``max_difference`` is the mean absolute difference allowed, in percent
        of full scale over every pixel and channel; beyond it the test fails
        and ``<name>.diff.png`` (the absolute difference, stretched to full
        scale) is written beside the obtained image.
        """
        __tracebackhide__ = True
        from PIL import Image
        from pytest_regressions.common import perform_regression_check

        from texrel.errors import TexrelError

        image = np.asarray(image)
        if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
            raise TexrelError(
                f"a render is an (H, W, 3) uint8 image, got {image.dtype} {image.shape}"
            )
        request = self._request
        perform_regression_check(
            datadir=request.getfixturevalue("lazy_datadir"),
            original_datadir=request.getfixturevalue("original_datadir"),
            request=request,
            check_fn=lambda obtained, expected: _compare(obtained, expected, max_difference),
            dump_fn=lambda path: Image.fromarray(image).save(path, "PNG"),
            extension=".png",
            basename=basename,
        )


def _compare(obtained: Path, expected: Path, max_difference: float) -> None:
    __tracebackhide__ = True
    from PIL import Image

    got = np.asarray(Image.open(obtained).convert("RGB"), np.int16)
    want = np.asarray(Image.open(expected).convert("RGB"), np.int16)
    if got.shape != want.shape:
        raise AssertionError(
            f"render is {got.shape[1]}x{got.shape[0]}, its baseline {want.shape[1]}x"
            f"{want.shape[0]}\nexpected: {expected}\nobtained: {obtained}"
        )
    diff = np.abs(got - want)
    score = 100.0 * diff.mean() / 255.0
    if score > max_difference:
        path = obtained.with_name(obtained.name.replace(".obtained.png", ".diff.png"))
        stretch = diff.max(axis=2) * (255.0 / max(int(diff.max()), 1))
        Image.fromarray(stretch.astype(np.uint8)).save(path, "PNG")
        raise AssertionError(
            f"render differs from its baseline by {score:.3f} % of full scale "
            f"(max {max_difference:g} %)\nexpected: {expected}\nobtained: {obtained}\n"
            f"diff: {path}"
        )


@pytest.fixture
def texrel_baseline(request: pytest.FixtureRequest) -> Baseline:
    """Figures and renders compared with their stored baselines (see :class:`Baseline`)."""
    return Baseline(request)

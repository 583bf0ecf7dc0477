"""The integrators' example (docs/examples/test_workcell.py) passes in a
fresh folder outside the repository, with no conftest, through the plugin
the installed package registers, and a second session renders nothing:
what docs/testing.md promises."""

import shutil
from pathlib import Path

ROOT = Path(__file__).parents[2]
EXAMPLES = ROOT / "docs" / "examples"


def _summary(result) -> str:
    (line,) = [ln for ln in result.outlines if ln.startswith("texrel: ")]
    return line


def test_the_example_passes_outside_the_repository_and_renders_once(pytester):
    shutil.copy(EXAMPLES / "test_workcell.py", pytester.path)
    shutil.copytree(EXAMPLES / "test_workcell", pytester.path / "test_workcell")
    assert not list(pytester.path.rglob("conftest.py"))
    assert ROOT not in pytester.path.parents
    first = pytester.runpytest_subprocess()
    first.assert_outcomes(passed=8)
    # four captures (two tables, the duck under two lights), each rendered
    # once: the tests that ask again get it from memory
    assert _summary(first) == (
        "texrel: 4 captures rendered, 0 read from the disk cache, 4 reused in memory; "
        "1 models trained"
    )
    # a second session reads every capture and the model from pytest's cache,
    # and they pass the same tests and baselines
    second = pytester.runpytest_subprocess()
    second.assert_outcomes(passed=8)
    assert _summary(second) == (
        "texrel: 0 captures rendered, 4 read from the disk cache, 4 reused in memory; "
        "0 models trained"
    )

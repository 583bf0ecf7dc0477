"""Test processes run texrel's default library threads, as its CLI does,
and one task at a time, as a pool's workers do (pytest-xdist's workers are
the parallelism); test order: the slowest modules first.

pytest-xdist hands whole modules (``--dist loadfile``) to its workers in
collection order (``--no-loadscope-reorder``: by default it orders them by
their number of tests, which put the one-test integrators' example last); a
slow module handed out late leaves one worker running it alone at the end.
Starting the slowest ones first (longest processing time first) keeps them
all busy to the end. The list holds the modules that took a
minute or more of one worker in a full run; the rest keep their order.
"""

import pytest

from texrel.defaults import THREADS
from texrel.workers import limit_tasks, limit_threads, task_threads

SLOWEST_FIRST = (
    "tests/test_texrel_alone.py",
    "tests/texrel/test_experiment.py",
    "tests/sim/test_plugin_example.py",
    "tests/sim/test_generate.py",
    "tests/test_cli.py",
    "tests/texrel/test_recognize.py",
    "tests/sim/test_tables.py",
)


def pytest_collection_modifyitems(items):
    rank = {path: k for k, path in enumerate(SLOWEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.nodeid.split("::")[0], len(rank)))


def pytest_configure(config):
    limit_threads(THREADS)
    limit_tasks(1)


@pytest.fixture
def tasks():
    """limit_tasks, the process's task limit restored afterwards."""
    before = task_threads()
    yield limit_tasks
    limit_tasks(before)

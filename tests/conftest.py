"""Fixtures shared by the tests (strategies and builders live in tests/helpers.py)."""

from __future__ import annotations

import os

import pytest
from hypothesis import settings

# CI runs on a clean clone: the same examples every run, so that a red build names a change
# (`HYPOTHESIS_PROFILE=explore` draws fresh examples locally).
settings.register_profile("ci", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

_WARMED: list[str] = []


def pytest_configure(config):
    """In several workers (`make test` runs `-n 2`), compile the numba kernels into their disk
    cache first, two processes at once (tests/warm_kernels.py), so that the workers do not each
    compile them. This file imports no toolkit module, so the controller compiles nothing."""
    workers = getattr(config.option, "numprocesses", None)
    if not isinstance(workers, int) or workers < 2 or hasattr(config, "workerinput"):
        return
    from .warm_kernels import warm

    seconds, failed = warm()
    note = f"; halves failed (their kernels compile in the tests): {failed}" if failed else ""
    _WARMED.append(
        f"numba kernels compiled into their disk cache before the session: {seconds:.1f} s "
        f"(not in the session's time below){note}"
    )


def pytest_terminal_summary(terminalreporter):
    for line in _WARMED:
        terminalreporter.write_line(line)


@pytest.fixture
def crossing_pair():
    """Two robots whose straight paths cross at right angles in the middle."""
    from .helpers import instance, robot

    return instance(robot("a", [[0, 5], [10, 5]]), robot("b", [[5, 0], [5, 10]]))

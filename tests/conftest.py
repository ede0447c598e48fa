"""Fixtures shared by the tests (strategies and builders live in tests/helpers.py)."""

from __future__ import annotations

import os

import pytest
from hypothesis import settings

from .helpers import instance, robot

# CI runs on a clean clone: the same examples every run, so that a red build names a change
# (`HYPOTHESIS_PROFILE=explore` draws fresh examples locally).
settings.register_profile("ci", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture
def crossing_pair():
    """Two robots whose straight paths cross at right angles in the middle."""
    return instance(robot("a", [[0, 5], [10, 5]]), robot("b", [[5, 0], [5, 10]]))

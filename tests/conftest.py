"""Fixtures shared by the tests (strategies and builders live in tests/helpers.py)."""

from __future__ import annotations

import pytest

from .helpers import instance, robot


@pytest.fixture
def crossing_pair():
    """Two robots whose straight paths cross at right angles in the middle."""
    return instance(robot("a", [[0, 5], [10, 5]]), robot("b", [[5, 0], [5, 10]]))

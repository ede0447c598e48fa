"""Input and output at scale: paths load in one conversion with the same errors as before, an
import is checked without a JSON round trip, long loops show progress only on a terminal."""

from __future__ import annotations

import io
import sys

import numpy as np
import pytest

from stsf.planners.instance import InputError, Instance
from stsf.planners.progress_bar import progress_bar


def _document(path) -> dict:
    return {
        "format": "stsf-instance/1",
        "name": "t",
        "robots": [{"id": "a", "radius": 0.3, "vmax": 1, "amax": 1, "path": path}],
    }


def test_paths_of_plain_numbers_load_as_arrays():
    inst = Instance.from_dict(_document([[0, 0], [1.5, 2], [3, 2]]))
    assert np.array_equal(inst.robots[0].path, [[0, 0], [1.5, 2], [3, 2]])
    assert inst.robots[0].path.dtype == float


@pytest.mark.parametrize(
    ("path", "fragment"),
    [
        ([[0, 0], [True, 1]], "path[1] must be a point of numbers"),
        ([[0, 0], ["1", 1]], "path[1] must be a point of numbers"),
        ([[0, 0], [1, 1, 1]], "path[1] has 3 coordinates but path[0] has 2"),
        ([[0, 0], [1e400, 1]], "path[1] must be finite"),
        ([[0, 0], [1]], "path[1] must be a point of numbers"),
    ],
)
def test_bad_points_are_named_as_before(path, fragment):
    with pytest.raises(InputError, match=fragment.replace("[", r"\[").replace("]", r"\]")):
        Instance.from_dict(_document(path))


def test_an_instance_is_checked_as_loading_checks_it():
    doc = _document([[0, 0], [1, 0]])
    doc["robots"].append(
        {"id": "b", "radius": 0.3, "vmax": 1, "amax": 1, "path": [[0.1, 0], [0, 5]]}
    )
    with pytest.raises(InputError, match="overlap at their starts"):
        Instance.from_dict(doc)
    built = Instance.from_dict(_document([[0, 0], [1, 0]]))
    clash = Instance(
        "t",
        (
            built.robots[0],
            built.robots[0].__class__("b", 0.3, 1, 1, np.array([[0.1, 0.0], [0, 5]])),
        ),
    )
    with pytest.raises(InputError, match="<mine>: .*overlap at their starts"):
        clash.check("<mine>")


def test_progress_shows_only_on_a_terminal(monkeypatch):
    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    assert list(progress_bar(range(1000), "counting")) == list(range(1000))
    assert err.getvalue() == ""
    err.isatty = lambda: True  # a terminal: the bar is drawn
    assert list(progress_bar(range(1000), "counting")) == list(range(1000))
    assert "counting" in err.getvalue()

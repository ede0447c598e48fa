"""Instance I/O and validation: one clear line naming the file and the robot."""

from __future__ import annotations

import json

import numpy as np
import pytest

from stsf.planners.instance import InputError, Instance

GOOD_ROBOT = {"id": "r0", "radius": 0.3, "vmax": 0.15, "amax": 0.15, "path": [[0, 0], [5, 0]]}


def doc(*robots, **extra):
    data = {"format": "stsf-instance/1", "name": "t", "robots": list(robots)}
    data.update(extra)
    return data


def other(**changes):
    r = {"id": "r1", "radius": 0.3, "vmax": 0.15, "amax": 0.15, "path": [[0, 5], [5, 5]]}
    r.update(changes)
    return r


def load_text(tmp_path, text: str) -> Instance:
    f = tmp_path / "inst.json"
    f.write_text(text)
    return Instance.load(f)


def test_round_trip(tmp_path):
    inst = Instance.from_dict(doc(GOOD_ROBOT, other(), meta={"family": "x"}))
    inst.save(tmp_path / "a.json")
    again = Instance.load(tmp_path / "a.json")
    assert again.to_dict() == inst.to_dict()
    assert again.robots[1].length == pytest.approx(5.0)


@pytest.mark.parametrize(
    "data, fragment",
    [
        (doc(), "empty"),
        ({"format": "stsf-instance/2", "robots": [GOOD_ROBOT]}, "'format'"),
        ([1, 2], "object"),
        (doc(GOOD_ROBOT, other(radius=0)), "robots[1] (id 'r1'): field 'radius' must be > 0"),
        (doc(GOOD_ROBOT, other(vmax=-1)), "'vmax' must be > 0"),
        (doc(GOOD_ROBOT, other(amax="fast")), "'amax' must be a number"),
        (doc(GOOD_ROBOT, other(amax=True)), "'amax' must be a number"),
        (
            doc(GOOD_ROBOT, {k: v for k, v in other().items() if k != "vmax"}),
            "missing field 'vmax'",
        ),
        (doc(GOOD_ROBOT, other(path=[[0, 0]])), "at least 2 points"),
        (doc(GOOD_ROBOT, other(path=[[1, 1], [1, 1]])), "zero length"),
        (doc(GOOD_ROBOT, other(path=[[1, 1], [1, "x"]])), "path[1]"),
        (doc(GOOD_ROBOT, other(path=[[1, 1], [2]])), "path[1]"),
        (doc(GOOD_ROBOT, other(id="r0")), "duplicate id 'r0'"),
        (doc(GOOD_ROBOT, other(path=[[0.5, 0], [5, 7]])), "overlap at their starts"),
        (doc(GOOD_ROBOT, other(path=[[3, 7], [5, 0.2]])), "overlap at their goals"),
        (doc(GOOD_ROBOT, other(id="")), "'id'"),
    ],
)
def test_bad_instances_name_file_and_field(data, fragment):
    with pytest.raises(InputError) as err:
        Instance.from_dict(data, "bad.json")
    message = str(err.value)
    assert message.startswith("bad.json: ")
    assert fragment in message
    assert "\n" not in message


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity"])
def test_non_finite_numbers_rejected(tmp_path, literal):
    text = json.dumps(doc(GOOD_ROBOT)).replace('"radius": 0.3', f'"radius": {literal}')
    with pytest.raises(InputError, match="non-finite|finite"):
        load_text(tmp_path, text)


def test_malformed_json_reports_position(tmp_path):
    with pytest.raises(InputError, match=r"inst.json: malformed JSON at line 1 column"):
        load_text(tmp_path, '{"format": ')


def test_touching_starts_are_allowed():
    # distance exactly r_i + r_j is contact, not overlap
    inst = Instance.from_dict(doc(GOOD_ROBOT, other(path=[[0.6, 0], [5, 9]])))
    assert inst.n == 2


def test_repeated_points_are_dropped():
    inst = Instance.from_dict(doc(other(path=[[0, 0], [0, 0], [3, 4], [3, 4]])))
    assert np.array_equal(inst.robots[0].path, [[0, 0], [3, 4]])
    assert inst.robots[0].length == pytest.approx(5.0)


def test_static_bound_short_and_long_paths():
    inst = Instance.from_dict(doc(GOOD_ROBOT, other(path=[[0, 5], [0.1, 5]])))
    long_robot, short_robot = inst.robots
    assert long_robot.min_travel_time() == pytest.approx(5 / 0.15 + 1.0)
    assert short_robot.min_travel_time() == pytest.approx(2 * np.sqrt(0.1 / 0.15))
    assert inst.static_bound() == pytest.approx(5 / 0.15 + 1.0)

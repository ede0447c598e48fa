"""Static obstacles in stsf-instance/1: parsing, the clearance check, the verifier."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from stsf.benchmarks.cli import main
from stsf.planners.instance import InputError, Instance
from stsf.planners.obstacles import clearance_violations
from stsf.planners.registry import make_planner
from stsf.planners.verify import verify

SQUARE = [[[2, 2], [4, 2], [4, 4], [2, 4], [2, 2]]]


def doc(*paths, obstacles=None, radius=0.3):
    robots = [
        {"id": f"r{k}", "radius": radius, "vmax": 1.0, "amax": 1.0, "path": path}
        for k, path in enumerate(paths)
    ]
    data = {"format": "stsf-instance/1", "name": "obs", "robots": robots}
    if obstacles is not None:
        data["obstacles"] = obstacles
    return data


def test_round_trip_keeps_polygons_with_holes(tmp_path):
    ring = [[0, 0], [10, 0], [10, 10], [0, 10]]  # open rings are closed on load
    hole = [[3, 3], [7, 3], [7, 7], [3, 7]]
    inst = Instance.from_dict(doc([[4, 4], [6, 4]], [[4, 6], [6, 6]], obstacles=[[ring, hole]]))
    assert len(inst.obstacles) == 1 and len(inst.obstacles[0].interiors) == 1
    inst.save(tmp_path / "i.json")
    again = Instance.load(tmp_path / "i.json")
    assert again.to_dict() == inst.to_dict()
    assert again.obstacles[0].area == pytest.approx(100 - 16)


def test_files_without_obstacles_load_as_before():
    inst = Instance.from_dict(doc([[0, 0], [5, 0]]))
    assert inst.obstacles == () and "obstacles" not in inst.to_dict()


@pytest.mark.parametrize(
    "obstacles, fragment",
    [
        ({"a": 1}, "field 'obstacles' must be a list"),
        ([[]], "obstacles[0]: must be a non-empty list of rings"),
        ([[[[0, 0], [1, 1]]]], "obstacles[0][0]: a ring needs at least 3 distinct points"),
        ([[[[0, 0], [1, "x"], [1, 0]]]], "obstacles[0][0][1]: must be a pair of numbers"),
        ([[[[0, 0], [1, 1], [1, 0], [0, 1]]]], "obstacles[0]: not a valid polygon"),
        ([[[[0, 0], [1, 0], [2, 0]]]], "obstacles[0]: not a valid polygon"),
    ],
)
def test_bad_obstacles_are_one_line_errors(obstacles, fragment):
    with pytest.raises(InputError) as err:
        Instance.from_dict(doc([[0, 0], [1, 0]], obstacles=obstacles), "f.json")
    message = str(err.value)
    assert message.startswith("f.json: ") and fragment in message and "\n" not in message


def test_a_path_too_close_to_an_obstacle_names_robot_and_point():
    # r1 runs along y = 1.8, 0.2 m below the square: closer than its radius 0.3
    data = doc([[0, 0], [1, 0]], [[0, 1.8], [6, 1.8]], obstacles=[SQUARE])
    with pytest.raises(InputError) as err:
        Instance.from_dict(data, "f.json")
    message = str(err.value)
    assert "robots[1] (id 'r1')" in message and "obstacles[0]" in message
    assert "0.2 m" in message and "1.8" in message


def test_exactly_the_radius_away_is_clear():
    data = doc([[0, 1.7], [6, 1.7]], obstacles=[SQUARE])  # 0.3 m below
    assert Instance.from_dict(data).obstacles


@settings(max_examples=150, deadline=None)
@given(
    st.lists(st.tuples(st.floats(0, 8), st.floats(0, 8)), min_size=2, max_size=4),
    st.floats(0.05, 1.0),
)
def test_clearance_check_agrees_with_dense_sampling(points, radius):
    path = np.asarray(points, dtype=float)
    if np.any(np.hypot(*np.diff(path, axis=0).T) < 1e-3):
        return
    obstacle = shapely.Polygon(SQUARE[0])
    line = shapely.LineString(path)
    found = clearance_violations([path], [radius], (obstacle,))
    samples = shapely.line_interpolate_point(line, np.linspace(0, 1, 400), normalized=True)
    sampled = float(np.min(shapely.distance(samples, obstacle)))
    exact = float(line.distance(obstacle))
    assert sampled >= exact - 1e-9
    assert bool(found) == (exact < radius - 1e-9)
    if found:
        v = found[0]
        assert shapely.Point(v.point).distance(obstacle) == pytest.approx(v.distance, abs=1e-9)


def test_verify_reports_an_obstacle_violation_of_a_constructed_instance():
    inst = Instance.from_dict(doc([[0, 1.8], [6, 1.8]]))
    plan = make_planner("sequential").plan(inst)
    assert verify(inst, plan.trajectories).valid
    blocked = Instance(inst.name, inst.robots, {}, (shapely.Polygon(SQUARE[0]),))
    report = verify(blocked, plan.trajectories)
    assert not report.valid and "obstacles[0]" in report.errors[0]


def test_cli_rejects_an_instance_through_an_obstacle(tmp_path, capsys):
    import json

    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc([[0, 3], [6, 3]], obstacles=[SQUARE])))
    out = tmp_path / "sol.json"
    assert main(["solve", str(bad), "--planner", "sequential", "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "robots[0] (id 'r0')" in err[0] and not out.exists()

"""The free-space field `grid` (planners/workspace.py), solutions with re-routed paths, and what
the verifier checks of those paths."""

from __future__ import annotations

import json

import numpy as np
import pytest

from stsf.benchmarks.cli import main
from stsf.benchmarks.instances.mapimport import blocked_polygons, import_movingai
from stsf.benchmarks.instances.movingai import vendored_map
from stsf.planners.base import Solution
from stsf.planners.instance import InputError, Instance
from stsf.planners.registry import make_planner
from stsf.planners.trajectory import Trajectory
from stsf.planners.verify import verify
from stsf.planners.workspace import GridSpace

# 5 x 4 cells; a wall of two blocked cells in column 2 (rows 0-1) makes row 2-3 the way around.
ROWS = ["..@..", "..@..", ".....", "....."]


def grid_instance(paths: list[list[list[float]]], radius: float = 0.3) -> Instance:
    free = np.array([[c == "." for c in row] for row in ROWS])
    robots = [
        {"id": f"r{k}", "radius": radius, "vmax": 1.0, "amax": 1.0, "path": path}
        for k, path in enumerate(paths)
    ]
    obstacles = Instance("x", (), obstacles=blocked_polygons(free)).to_dict()["obstacles"]
    data = {
        "format": "stsf-instance/1",
        "name": "grid",
        "robots": robots,
        "obstacles": obstacles,
        "grid": {"cell": 1.0, "rows": ROWS},
    }
    return Instance.from_dict(data)


def rerouted(instance: Instance, paths: dict[int, np.ndarray]) -> list[Trajectory]:
    """Trajectories along new paths (planned by `sequential` on the re-routed instance), each
    carrying its path."""
    moved = instance.with_paths(paths)
    plan = make_planner("sequential").plan(moved)
    return [
        Trajectory(t.id, t.knots, moved.robots[k].path if k in paths else None)
        for k, t in enumerate(plan.trajectories)
    ]


def test_imported_map_round_trips_whole():
    imported = import_movingai(vendored_map("room-32-32-4"), agents=20, seed=3).instance
    data = imported.to_dict()
    assert data["grid"]["cell"] == 1.0 and len(data["grid"]["rows"]) == 32
    again = Instance.from_dict(json.loads(json.dumps(data)))
    assert again.to_dict() == data
    assert np.array_equal(again.grid.free, imported.grid.free)
    assert again.grid.free.sum() == sum(row.count(".") for row in data["grid"]["rows"])


def test_grid_geometry():
    grid = GridSpace(0.5, np.ones((3, 4), dtype=bool))
    assert grid.extent == (0.0, 0.0, 2.0, 1.5)
    assert grid.cell_of(np.array([[0.26, 1.49], [9.0, -1.0]])).tolist() == [[0, 2], [3, 0]]
    assert grid.centre(np.array([[1, 2]])).tolist() == [[0.75, 1.25]]


@pytest.mark.parametrize(
    ("grid", "message"),
    [
        ([1, 2], "field 'grid' must be an object"),
        ({"cell": 0, "rows": ROWS}, "'cell' must be > 0"),
        ({"cell": "1", "rows": ROWS}, "'cell' must be a finite number"),
        ({"cell": 1, "rows": []}, "'rows' must be a non-empty list"),
        ({"cell": 1, "rows": ["...", ".."]}, "rows[1] has 2 cells, rows[0] has 3"),
        ({"cell": 1, "rows": ["..T.."]}, "rows[0] column 2: unknown cell 'T'"),
        ({"cell": 1.0, "rows": [".....", ".....", ".....", "....."]}, "cell (2, 0) is free"),
    ],
)
def test_bad_grid_fields_name_the_field(grid, message):
    data = grid_instance([[[0.5, 3.5], [4.5, 3.5]]]).to_dict()
    data["grid"] = grid
    with pytest.raises(InputError) as err:
        Instance.from_dict(data, "f.json")
    assert str(err.value).startswith("f.json: ") and message in str(err.value)


def test_a_blocked_cell_outside_every_obstacle_is_an_input_error():
    data = grid_instance([[[0.5, 3.5], [4.5, 3.5]]]).to_dict()
    data["grid"]["rows"] = ["..@..", "..@..", ".....", "@...."]
    with pytest.raises(InputError, match=r"cell \(0, 3\) is blocked but its centre is in no"):
        Instance.from_dict(data)


def test_a_path_leaving_the_grid_is_an_input_error(tmp_path, capsys):
    data = grid_instance([[[0.5, 3.5], [4.5, 3.5]]]).to_dict()
    data["robots"][0]["path"] = [[0.5, 3.5], [0.5, 4.5], [4.5, 4.5], [4.5, 3.5]]
    with pytest.raises(InputError, match=r"r0.*outside the grid"):
        Instance.from_dict(data)
    data["robots"][0]["path"] = [[0.5, 3.5], [4.5, 3.8]]  # inside, but 0.2 m from the edge
    with pytest.raises(InputError, match=r"0\.2 m from the edge of the grid, less than its radius"):
        Instance.from_dict(data)
    (tmp_path / "i.json").write_text(json.dumps(data))
    assert main(["solve", str(tmp_path / "i.json"), "--planner", "sequential", "-o", "-"]) == 2
    assert "edge of the grid" in capsys.readouterr().err


def test_rerouted_solution_round_trips_and_verifies():
    # r0 goes along row 2 from the left to the right; it may instead go along row 3.
    inst = grid_instance([[[0.5, 2.5], [4.5, 2.5]], [[0.5, 0.5], [1.5, 1.5], [1.5, 3.5]]])
    around = np.array([[0.5, 2.5], [1.5, 3.5], [3.5, 3.5], [4.5, 2.5]])
    trajectories = rerouted(inst, {0: around})
    solution = Solution(
        "grid",
        "hand",
        make_planner("sequential").plan(inst).status,
        0.0,
        max(t.arrival for t in trajectories),
        None,
        trajectories,
    )
    again = Solution.from_dict(json.loads(json.dumps(solution.to_dict())))
    assert np.array_equal(again.trajectories[0].path, around)
    assert again.trajectories[1].path is None
    assert "path" not in solution.to_dict()["trajectories"][1]
    report = verify(inst, again)
    assert report.valid, report.errors
    # the trajectory is measured along its own path: on the instance's path it ends short
    on_instance = [Trajectory(t.id, t.knots) for t in trajectories]
    assert not verify(inst, on_instance).valid


def test_verifier_refuses_paths_of_fixed_path_instances():
    inst = grid_instance([[[0.5, 2.5], [4.5, 2.5]]])
    fixed = Instance(inst.name, inst.robots, inst.meta, inst.obstacles)  # no grid
    trajectories = rerouted(inst, {0: np.array([[0.5, 2.5], [1.5, 3.5], [4.5, 3.5], [4.5, 2.5]])})
    assert verify(inst, trajectories).valid
    report = verify(fixed, trajectories)
    assert not report.valid and "the instance's paths are fixed" in report.errors[0]
    # the instance's own path written out is no re-route
    same = [Trajectory(t.id, t.knots, inst.robots[0].path) for t in rerouted(inst, {})]
    assert verify(fixed, same).valid


def test_verifier_checks_the_ends_and_the_clearance_of_a_rerouted_path():
    inst = grid_instance([[[0.5, 0.5], [1.5, 3.5]]])
    wrong_end = rerouted(inst, {0: np.array([[0.5, 0.5], [0.5, 3.5]])})
    report = verify(inst, wrong_end)
    assert not report.valid and "ends at [0.5, 3.5], not at its goal [1.5, 3.5]" in report.errors[0]
    through_wall = grid_instance([[[0.5, 0.5], [1.5, 0.5], [1.5, 3.5]]])
    cut = rerouted(through_wall, {0: np.array([[0.5, 0.5], [3.5, 0.5], [3.5, 3.5], [1.5, 3.5]])})
    report = verify(through_wall, cut)
    assert not report.valid and any("from obstacles[" in e for e in report.errors)


def test_verifier_checks_collisions_along_rerouted_paths():
    # Two robots on parallel rows, then r0 re-routed onto r1's row, head-on: a collision the
    # instance's own paths would never have.
    inst = grid_instance([[[0.5, 2.5], [4.5, 2.5]], [[4.5, 3.5], [0.5, 3.5]]])
    base = make_planner("sequential").plan(inst)
    assert verify(inst, base.trajectories).valid
    detour = np.array([[0.5, 2.5], [0.5, 3.5], [4.5, 3.5], [4.5, 2.5]])
    # r0 leaves at once along the detour while r1 keeps its plan for the old paths
    clash = [Trajectory("r0", _no_wait(detour), detour), base.trajectories[1]]
    report = verify(inst, clash)
    assert not report.valid and report.collisions


def _no_wait(path: np.ndarray) -> np.ndarray:
    """Knots of leaving at t = 0 along `path` at vmax = amax = 1 (tau = 1), never stopping."""
    length = float(np.sum(np.hypot(*np.diff(path, axis=0).T)))
    return np.array(
        [[0.0, 0.0, 0.0], [1.0, 0.5, 1.0], [length, length - 0.5, 1.0], [length + 1.0, length, 0.0]]
    )


def test_cells_of_a_grid_path_are_its_cells_and_other_polylines_have_none():
    """`GridSpace.cells_of` reads back the cells of any 8-connected path a grid planner writes
    (collinear points merged), and refuses points off the centres, other angles, points off
    the grid; `clears` holds for paths of free cells that cut no corner."""
    import numpy as np

    from stsf.paths.grid import GridPlanner

    rng = np.random.default_rng(5)
    free = rng.random((12, 15)) > 0.2
    grid = GridSpace(1.0, free)
    planner = GridPlanner(free)
    cells = np.flatnonzero(free.ravel())
    for _ in range(40):
        start, goal = rng.choice(cells, 2, replace=False)
        path = planner.search(start, goal)[0]
        if len(path) < 2:
            continue
        assert np.array_equal(grid.cells_of(planner.points(path)), path)
        assert grid.clears(path)
    assert grid.cells_of(np.array([[0.5, 0.5], [2.5, 1.5]])) is None  # not a unit-move angle
    assert grid.cells_of(np.array([[0.5, 0.5], [0.7, 0.5]])) is None  # off the centres
    assert grid.cells_of(np.array([[0.5, 0.5], [-0.5, 0.5]])) is None  # off the grid
    blocked = int(np.flatnonzero(~free.ravel())[0])
    assert not grid.clears(np.array([blocked]))

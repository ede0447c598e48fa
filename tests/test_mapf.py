"""Discrete MAPF (paths/mapf.py: LaCAM with PIBT) and `stsf-lns`'s fall-back to it when fixed
paths cannot work (a precedence cycle that routing anew does not remove)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.ndimage import label

from stsf.benchmarks.instances.mapimport import import_movingai
from stsf.benchmarks.instances.movingai import read_map, read_scenario, vendored_map
from stsf.paths.mapf import (
    check_plan_moves,
    lacam,
    plan_cost,
    refine,
    shared_cells,
    sum_of_costs,
)
from stsf.planners.registry import make_planner
from stsf.planners.verify import verify


@st.composite
def grids_with_agents(draw):
    """A random grid, and distinct starts and distinct goals in its largest free region."""
    height, width = draw(st.integers(3, 9)), draw(st.integers(3, 9))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    free = rng.random((height, width)) > draw(st.floats(0.0, 0.35))
    labels, count = label(free)  # 4-connected regions
    if count == 0:
        free[:] = True
        labels, count = label(free)
    sizes = np.bincount(labels.ravel())[1:]
    region = np.flatnonzero(labels.ravel() == 1 + int(np.argmax(sizes)))
    n = draw(st.integers(1, max(1, min(8, len(region) - 2))))
    starts = rng.choice(region, n, replace=False)
    goals = rng.choice(region, n, replace=False)
    return free, starts, goals


@settings(max_examples=60, deadline=None)
@given(grids_with_agents())
def test_lacam_plans_are_valid_moves_from_the_starts_to_the_goals(case):
    free, starts, goals = case
    plan = lacam(free, starts, goals, max_nodes=20_000)
    if plan is None:  # a region can be too tight for every goal (no plan may exist)
        return
    assert check_plan_moves(free, plan.cells) == ""
    assert plan.cells[0].tolist() == list(starts)
    assert plan.cells[-1].tolist() == list(goals)


@settings(max_examples=30, deadline=None)
@given(grids_with_agents())
def test_refined_plans_stay_valid_and_never_cost_more(case):
    free, starts, goals = case
    plan = lacam(free, starts, goals, max_nodes=20_000)
    if plan is None:
        return
    better = refine(free, plan, time_limit=600.0, group=3, rounds=10)
    assert check_plan_moves(free, better.cells) == ""
    assert better.cells[0].tolist() == list(starts)
    assert better.cells[-1].tolist() == list(goals)
    assert plan_cost(better.cells) <= plan_cost(plan.cells)


def test_plan_cost_is_the_makespan_then_the_sum_of_costs():
    free = np.ones((1, 4), dtype=bool)
    following = np.array([[1, 0], [2, 1], [3, 2]])  # agent 1 one cell behind agent 0
    late = np.array([[1, 0], [2, 0], [3, 0], [3, 1]])  # agent 1 waits two steps first
    assert check_plan_moves(free, following) == check_plan_moves(free, late) == ""
    assert plan_cost(following) == (2, sum_of_costs(following)) == (2, 4)
    assert plan_cost(late) == (3, 5)


def test_shared_cells_counts_pairs_of_agents_per_cell():
    # cell 1 is visited by agents 0 and 1, cell 2 by all three: 1 + 3 pairs
    cells = np.array([[1, 0, 3], [2, 1, 2], [2, 2, 3]])
    assert shared_cells(cells) == 4


def test_refinement_lowers_the_makespan_of_a_dense_room():
    grid = read_map(vendored_map("room-32-32-4"))
    scen = read_scenario(vendored_map("room-32-32-4").with_name("room-32-32-4-random-3.scen"))
    width = grid.width
    starts = [a.start[1] * width + a.start[0] for a in scen.agents[:100]]
    goals = [a.goal[1] * width + a.goal[0] for a in scen.agents[:100]]
    plan = lacam(grid.free, starts, goals)
    better = refine(grid.free, plan, time_limit=600.0, rounds=60)
    assert check_plan_moves(grid.free, better.cells) == ""
    assert better.makespan < 0.95 * plan.makespan


def test_lacam_solves_a_dense_room_where_the_imports_keep_cycles():
    """room-32-32-4 at 200 agents: every import keeps precedence cycles (goals in doorways);
    the discrete plan needs none of that."""
    grid = read_map(vendored_map("room-32-32-4"))
    scen = read_scenario(vendored_map("room-32-32-4").with_name("room-32-32-4-random-2.scen"))
    width = grid.width
    agents = scen.agents[:200]
    starts = [a.start[1] * width + a.start[0] for a in agents]
    goals = [a.goal[1] * width + a.goal[0] for a in agents]
    plan = lacam(grid.free, starts, goals, time_limit=60)
    assert plan is not None
    assert check_plan_moves(grid.free, plan.cells) == ""
    assert plan.cells[0].tolist() == starts and plan.cells[-1].tolist() == goals


def test_lacam_solves_a_swap_in_a_corridor_with_one_pocket():
    free = np.array([[0, 0, 0, 1, 0, 0, 0], [1, 1, 1, 1, 1, 1, 1]], dtype=bool)
    row = 7  # flat index of (x, y) is y * 7 + x
    plan = lacam(free, [row + 0, row + 6], [row + 6, row + 0])
    assert plan is not None
    assert check_plan_moves(free, plan.cells) == ""
    assert 3 in plan.cells[:, 0].tolist() + plan.cells[:, 1].tolist()  # someone steps aside
    assert lacam(free[1:], [0, 6], [6, 0], max_nodes=5_000) is None  # no pocket: no plan


def test_pibt_swap_lets_agents_pass_in_a_corridor_with_one_pocket():
    """Two agents from each end of a one-lane corridor with one pocket in the middle must pass
    each other: PIBT pushes them to and fro without the swap (no plan in 20,000 LaCAM nodes);
    with it, pairs back up to the pocket together and LaCAM needs a few hundred nodes."""
    length = 15
    free = np.zeros((2, length), dtype=bool)
    free[1, :] = True
    free[0, 7] = True
    row = length
    starts = [row + 0, row + 1, row + length - 1, row + length - 2]
    goals = [row + length - 1, row + length - 2, row + 0, row + 1]
    assert lacam(free, starts, goals, swap=False, max_nodes=20_000) is None
    plan = lacam(free, starts, goals, max_nodes=1_000)
    assert plan is not None
    assert check_plan_moves(free, plan.cells) == ""
    assert plan.cells[-1].tolist() == goals


def test_the_plan_check_finds_what_breaks():
    free = np.ones((1, 3), dtype=bool)
    assert check_plan_moves(free, np.array([[0, 1], [1, 0]])) == "step 1: agents 0 and 1 swap"
    assert check_plan_moves(free, np.array([[0, 2], [1, 1]])) == "step 1: two agents in one cell"
    assert "longer than one cell" in check_plan_moves(free, np.array([[0], [2]]))
    assert check_plan_moves(np.array([[True, False]]), np.array([[0], [1]])) == "a cell is blocked"


def test_lacam_refuses_repeated_starts():
    with pytest.raises(ValueError, match="distinct"):
        lacam(np.ones((2, 2), dtype=bool), [0, 0], [1, 2])


def test_stsf_lns_steps_aside_where_fixed_paths_close_a_cycle(tmp_path):
    """Two robots swap ends of a corridor with one pocket: every pair of corridor paths is a
    precedence cycle (each goal lies on the other's way), so stsf-n has no plan; stsf-lns
    plans on the paths of a discrete plan, the robots follow them, and the verifier agrees."""
    (tmp_path / "pocket.map").write_text(
        "type octile\nheight 3\nwidth 7\nmap\n@@@.@@@\n.......\n@@@@@@@\n"
    )
    (tmp_path / "pocket.scen").write_text(
        "version 1\n0\tpocket.map\t7\t3\t0\t1\t6\t1\t6\n0\tpocket.map\t7\t3\t6\t1\t0\t1\t6\n"
    )
    imported = import_movingai(tmp_path / "pocket.map", tmp_path / "pocket.scen", agents=2)
    inst = imported.instance
    assert imported.cycle_robots
    assert not make_planner("stsf-n").plan(inst).status.has_plan
    result = make_planner("stsf-lns").plan(inst)
    assert result.status.has_plan, result.message
    assert result.stats["routed_anew"] == "discrete MAPF plan"
    report = verify(inst, result.to_solution(inst, "stsf-lns"))
    assert report.valid, report.errors
    followed = [t.path for t in result.trajectories]
    assert all(p is not None for p in followed)
    assert any(np.min(np.abs(p[:, 1] - 0.5)) < 1e-9 for p in followed)  # into the pocket row


def test_stsf_lns_tries_a_discrete_plan_on_a_crowded_map_and_keeps_the_better():
    """empty-16-16 at 100 agents: the congestion paths leave robots waiting most of the time
    (R_A above 1.5 x the static bound), so stsf-lns also executes a refined discrete plan and
    goes on from it when it arrives earlier; either way the plan verifies."""
    empty = vendored_map("empty-16-16")
    inst = import_movingai(empty, empty.with_name("empty-16-16-random-5.scen"), agents=100).instance
    result = make_planner("stsf-lns").plan(inst)
    report = verify(inst, result.to_solution(inst, "stsf-lns"))
    assert report.valid, report.errors
    if result.stats.get("routed_anew") == "discrete MAPF plan":
        assert result.actuation_time < result.stats["phase_0"]["R_A"]
    else:
        assert result.stats["discrete"]["R_A"] >= result.actuation_time - 1e-9

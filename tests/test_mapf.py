"""Discrete MAPF (paths/mapf.py: LaCAM with PIBT) and `stsf-lns`'s fall-back to it when fixed
paths cannot work (a precedence cycle that routing anew does not remove)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections import deque
from itertools import product

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.ndimage import label

from stsf.benchmarks.instances.mapimport import import_movingai
from stsf.benchmarks.instances.movingai import read_map, read_scenario, vendored_map
from stsf.paths import mapf
from stsf.paths.mapf import (
    DistanceTable,
    FreeGraph,
    _next_chunk_pays,
    check_plan_moves,
    distance_table_bytes,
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


def joint_plan_exists(free: np.ndarray, starts, goals) -> bool:
    """Breadth-first search over joint configurations (every agent moves or waits at once, no
    two in a cell, no two swapping): whether any plan exists. Exponential; for tiny cases."""
    graph = FreeGraph.of(free)
    moves = [
        [v, *graph.indices[graph.indptr[v] : graph.indptr[v + 1]].tolist()]
        for v in range(graph.size)
    ]
    start, goal = tuple(graph.vertices(starts).tolist()), tuple(graph.vertices(goals).tolist())
    seen, queue = {start}, deque([start])
    while queue:
        config = queue.popleft()
        if config == goal:
            return True
        for nxt in product(*(moves[v] for v in config)):
            if nxt in seen or len(set(nxt)) < len(nxt):
                continue
            if any(
                nxt[a] == config[b] and nxt[b] == config[a]
                for a in range(len(nxt))
                for b in range(a)
            ):
                continue
            seen.add(nxt)
            queue.append(nxt)
    return False


@st.composite
def tiny_cases(draw):
    """Up to 3 agents on a grid of at most 12 cells: small enough to search exhaustively."""
    height, width = draw(st.integers(1, 3)), draw(st.integers(2, 4))
    free = np.array(
        draw(st.lists(st.booleans(), min_size=height * width, max_size=height * width))
    ).reshape(height, width)
    free[0, :2] = True  # room for at least one agent to move
    cells = np.flatnonzero(free)
    n = draw(st.integers(1, min(3, len(cells) - 1)))
    starts = draw(st.permutations(cells.tolist()))[:n]
    goals = draw(st.permutations(cells.tolist()))[:n]
    return free, starts, goals


@settings(max_examples=80, deadline=None)
@given(tiny_cases(), st.booleans())
def test_lacam_finds_a_plan_exactly_when_one_exists(case, swap):
    """Completeness: with or without the swap, LaCAM's search finds a plan whenever the joint
    configuration space holds one (and exhausts it, returning None, when it holds none)."""
    free, starts, goals = case
    plan = lacam(free, starts, goals, swap=swap, max_nodes=10**6)
    assert (plan is not None) == joint_plan_exists(free, starts, goals)
    if plan is not None:
        assert check_plan_moves(free, plan.cells) == ""
        assert plan.cells[0].tolist() == starts and plan.cells[-1].tolist() == goals


def test_lacam_solves_the_pocket_swap_by_search_alone():
    """Without the swap, PIBT alone never lets the two agents pass; LaCAM's constraints do."""
    free = np.array([[0, 0, 0, 1, 0, 0, 0], [1, 1, 1, 1, 1, 1, 1]], dtype=bool)
    plan = lacam(free, [7, 13], [13, 7], swap=False)
    assert plan is not None and plan.nodes > plan.makespan  # it had to search
    assert check_plan_moves(free, plan.cells) == ""


def test_search_arrays_grow_and_stop_at_the_memory_limit(monkeypatch):
    """The search starts with room for 16 nodes and doubles its arrays as it goes; with a
    memory limit that leaves no room for a first doubling it stops without a plan."""
    monkeypatch.setattr(mapf, "FIRST_NODES", 16)
    free = np.ones((4, 4), dtype=bool)
    starts, goals = list(range(12)), list(range(15, 3, -1))
    plan = lacam(free, starts, goals, swap=False)
    assert plan is not None and plan.nodes > 16
    assert check_plan_moves(free, plan.cells) == ""
    table = distance_table_bytes(12, 16)
    assert lacam(free, starts, goals, swap=False, memory_limit=table + 4096) is None


def test_a_distance_table_over_the_memory_limit_is_refused():
    free = np.ones((20, 20), dtype=bool)
    graph = FreeGraph.of(free)
    assert distance_table_bytes(3, graph.size) == 3 * 400 * 2  # uint16 per agent and cell
    with pytest.raises(MemoryError, match="goal-distance table of 3 agents x 400 free cells"):
        lacam(free, [0, 1, 2], [397, 398, 399], memory_limit=2000)
    table = DistanceTable.of(graph, graph.vertices([0, 399]))
    assert table.rows.dtype == np.uint16
    assert table.rows[0, 399] == table.rows[1, 0] == 38  # corner to corner
    blocked = free.copy()
    blocked[:, 10] = False
    split = DistanceTable.of(FreeGraph.of(blocked), FreeGraph.of(blocked).vertices([0]))
    assert split.rows[0].max() == split.far  # the far half is unreachable


def test_the_kernels_plan_the_same_without_numba():
    """NUMBA_DISABLE_JIT=1 runs the kernels as plain Python (integer arithmetic throughout,
    so the same plan comes out): LaCAM, then a refinement of a few groups."""
    free = np.ones((5, 6), dtype=bool)
    free[2, 1:5] = False
    starts, goals = [0, 1, 2, 29, 28], [29, 28, 27, 0, 1]
    script = (
        "import json, numpy as np\n"
        "from stsf.paths.mapf import lacam, refine\n"
        f"free = np.array({free.tolist()})\n"
        f"plan = lacam(free, {starts}, {goals}, seed=3)\n"
        "better = refine(free, plan, 600.0, seed=3, group=3, rounds=6)\n"
        "print(json.dumps([plan.cells.tolist(), better.cells.tolist()]))\n"
    )
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    out = subprocess.run(
        [sys.executable, "-c", script], env=env, capture_output=True, text=True, check=True
    )
    plain, plain_refined = json.loads(out.stdout)
    plan = lacam(free, starts, goals, seed=3)
    better = refine(free, plan, 600.0, seed=3, group=3, rounds=6)
    assert plan.cells.tolist() == plain
    assert better.cells.tolist() == plain_refined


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


def _room_plan():
    """room-32-32-4, scenario random-3, 100 agents: its grid and LaCAM's plan."""
    grid = read_map(vendored_map("room-32-32-4"))
    scen = read_scenario(vendored_map("room-32-32-4").with_name("room-32-32-4-random-3.scen"))
    width = grid.width
    starts = [a.start[1] * width + a.start[0] for a in scen.agents[:100]]
    goals = [a.goal[1] * width + a.goal[0] for a in scen.agents[:100]]
    return grid, lacam(grid.free, starts, goals)


def test_refinement_lowers_the_makespan_of_a_dense_room():
    grid, plan = _room_plan()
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


def test_refinement_goes_on_in_chunks_only_while_they_pay():
    """With `pays`, `refine` goes past its `work` in further chunks of it while they are
    expected to cut the makespan by `pays` timesteps each (the last two chunks' cut of the sum
    of costs at the rate the makespan fell with it so far); without it, one chunk."""
    grid, plan = _room_plan()
    one = refine(grid.free, plan, 600.0, work=20_000)
    free_chunks = refine(grid.free, plan, 600.0, work=20_000, pays=0.0)  # while they cut
    dear = refine(grid.free, plan, 600.0, work=20_000, pays=1e9)  # none pays
    assert free_chunks.groups > one.groups == dear.groups
    assert plan_cost(free_chunks.cells) <= plan_cost(one.cells)
    assert check_plan_moves(grid.free, free_chunks.cells) == ""
    assert _next_chunk_pays([(25, 11_607), (1, 5_593)], 3.0)  # den520d's first two chunks
    assert _next_chunk_pays([(25, 11_607), (0, 9_000), (0, 9_000)], 3.0)  # a flat spell
    assert not _next_chunk_pays([(1, 100), (0, 0)], 3.0)  # the sum of costs stopped falling
    assert not _next_chunk_pays([(0, 20_000)], 3.0)  # the makespan never fell

"""Re-routing robots of a plan (heuristics/reroute.py) and `stsf-lns` on instances whose paths
may change: exact schedules on the new paths, verified with the paths the robots follow; on
fixed-path instances nothing changes."""

from __future__ import annotations

import numpy as np
import pytest

from stsf.benchmarks.instances.mapimport import import_movingai
from stsf.benchmarks.instances.movingai import vendored_map
from stsf.heuristics import lns
from stsf.heuristics.reroute import Router, carried_schedule, reroute
from stsf.planners.base import Clock
from stsf.planners.instance import Instance
from stsf.planners.problem import Problem
from stsf.planners.registry import make_planner
from stsf.planners.timing import violated_boxes
from stsf.planners.trajectory import Trajectory
from stsf.planners.verify import verify

WAREHOUSE = ("warehouse-10-20-10-2-1", "warehouse-10-20-10-2-1-random-1.scen")


def warehouse(n: int, paths: str = "avoid-endpoints") -> Instance:
    return import_movingai(*map(vendored_map, WAREHOUSE), agents=n, paths=paths).instance


def test_carried_schedules_keep_every_box_of_the_unchanged_robots():
    inst = warehouse(40)
    problem = Problem.build(inst)
    plan = make_planner("stsf-1").solve(problem, Clock())
    # re-route robot 0 along its shortest path; the others keep their motion
    router = Router(problem)
    cells = inst.grid.cells_of(inst.robots[0].path)
    short = router.planner.search(cells[0], cells[-1])[0]
    new = Problem.build(inst.with_paths({0: router.planner.points(short)}))
    carried = [
        carried_schedule(problem.timing, q, plan.schedule[q], new.timing) for q in range(inst.n)
    ]
    for q in range(1, inst.n):
        assert np.all(np.diff(new.timing.arrivals(q, carried[q])) >= -1e-9)
        # same first arrival at every checkpoint both models share
        shared = np.intersect1d(problem.timing.checkpoints[q], new.timing.checkpoints[q])
        old_arr = problem.timing.arrivals(q, plan.schedule[q])[
            np.searchsorted(problem.timing.checkpoints[q], shared)
        ]
        new_arr = new.timing.arrivals(q, carried[q])[
            np.searchsorted(new.timing.checkpoints[q], shared)
        ]
        np.testing.assert_allclose(old_arr, new_arr, atol=1e-9)
    # every box between two unchanged robots holds (robot 0, not planned, leaves at once)
    carried[0] = new.timing.no_wait(0, 0.0)
    broken = violated_boxes(new.conflicts, new.timing, carried)
    assert not np.any(np.all(new.conflicts.robot[broken] != 0, axis=1))


def test_reroute_gives_an_exact_plan_on_new_paths_that_verifies():
    inst = warehouse(60)
    problem = Problem.build(inst)
    plan = make_planner("stsf-1").solve(problem, Clock())
    arrival = np.array([problem.timing.arrival(r, d) for r, d in enumerate(plan.schedule)])
    robots = np.argsort(-arrival)[:6].tolist()
    moved = reroute(problem, plan.schedule, robots, Router(problem))
    assert moved is not None and moved.robots and set(moved.robots) <= set(robots)
    assert len(violated_boxes(moved.problem.conflicts, moved.problem.timing, moved.schedule)) == 0
    for r in range(inst.n):
        same = np.array_equal(moved.problem.instance.robots[r].path, inst.robots[r].path)
        assert same == (r not in moved.robots)
    trajectories = [
        Trajectory(
            t.id, t.knots, moved.problem.instance.robots[k].path if k in moved.robots else None
        )
        for k, t in enumerate(moved.problem.realize(moved.schedule))
    ]
    report = verify(inst, trajectories)
    assert report.valid, report.errors


def test_stsf_lns_reroutes_on_a_map_and_its_plan_verifies():
    # without the discrete-plan candidate of phase 0b, which wins here (and keeps its paths);
    # on the work clock, so that the rt rule decides the same however busy the machine is
    no_discrete = lns.LNSPolicy(discrete_trigger=float("inf"))
    inst = warehouse(150)
    planner = make_planner("stsf-lns", seed=1, routes=False, policy=no_discrete, clock="work")
    result = planner.plan(inst)
    solution = result.to_solution(inst, "stsf-lns")
    report = verify(inst, solution)
    assert report.valid, report.errors
    assert result.stats["operators"]["reroute"]["moves"] >= 1
    moved = set(result.stats.get("rerouted", []))
    for t in solution.trajectories:
        assert (t.path is not None) == (t.id in moved)
    # paths may change: the bound holds for any paths, so R_A may not beat the straight lines
    assert result.lower_bound == pytest.approx(min(inst.straight_line_bound(), result.lower_bound))
    assert result.actuation_time >= inst.straight_line_bound() - 1e-9
    fixed = make_planner("stsf-lns", seed=1, reroute=False, routes=False, clock="work").plan(inst)
    assert "rerouted" not in fixed.stats and "reroute" not in fixed.stats["operators"]


def test_fixed_path_instances_never_reroute():
    inst = warehouse(40)
    fixed = Instance(inst.name, inst.robots, inst.meta, inst.obstacles)  # no grid: fixed paths
    result = make_planner("stsf-lns", stop="limit", max_moves=4).plan(fixed)
    assert "reroute_halt" not in result.stats and "rerouted" not in result.stats
    assert all(t.path is None for t in result.trajectories)


def test_a_discrete_plan_comes_before_phase_0_on_a_dense_room():
    """room-32-32-4 at 50 agents: stsf-1's plan is far above the bound, so the discrete plan is
    made first; phase 0 runs beside it and loses, compacted too; the plan verifies."""
    inst = import_movingai(
        vendored_map("room-32-32-4"), vendored_map("room-32-32-4-random-1.scen"), agents=50
    ).instance
    result = make_planner("stsf-lns", routes=False).plan(inst)
    assert result.stats["start"] == lns.DISCRETE_START
    phase_0 = result.stats["phase_0"]
    assert phase_0["orderings"] >= 1
    assert result.actuation_time < phase_0["R_A_compacted"] <= phase_0["R_A"] + 1e-9
    report = verify(inst, result.to_solution(inst, "stsf-lns"))
    assert report.valid, report.errors
    # executed in lockstep: the plan's makespan plus tau
    assert result.stats["execution"] == "lockstep"
    assert result.actuation_time == pytest.approx(round(result.actuation_time), abs=1e-9)


@pytest.mark.parametrize(
    ("share", "outcome"), [(0.5, "result"), (0.95, "fallback"), (1.2, "ignored")]
)
def test_a_candidate_plan_is_judged_against_phase_0s_plan(share, outcome):
    """A discrete (or route) plan far below phase 0's plan is the result; a little below, it is
    the fallback the search must beat (and its R_A counts as the best so far); above, it is
    dropped."""
    from stsf.heuristics.lns.phases import JudgeCandidate
    from stsf.planners.base import PlanResult, Status, Termination
    from stsf.planners.stopping import Progress

    from .helpers import search_state

    inst = warehouse(10)
    fixed = Instance(inst.name, inst.robots, inst.meta, inst.obstacles)  # nothing to compact
    problem = Problem.build(fixed)
    start = make_planner("stsf-1").solve(problem, Clock())
    ours = problem.actuation_time(start.schedule)
    knots = np.array([[0.0, 0.0, 0.0], [share * ours, 1.0, 0.0]])
    candidate = PlanResult(Status.FEASIBLE, Termination.CONVERGED, [Trajectory("a0", knots)])
    planner = make_planner("stsf-lns")
    state = search_state(
        planner,
        problem=problem,
        clock=Clock(),
        evolution=type("E", (), {"best": [ours]})(),
        progress=Progress(lower_bound=0.0),
        schedule=start.schedule,
        candidate=candidate,
    )
    state.progress.record(0.0, ours)
    JudgeCandidate().run(planner, state)
    assert (state.result is candidate) == (outcome == "result")
    # not the result: the fallback either way (the earlier of it and the search's plan is
    # returned), its R_A the best so far only where it beats phase 0's plan
    assert (state.fallback is candidate) == (outcome != "result")
    if outcome != "result":
        best = share * ours if outcome == "fallback" else ours
        assert state.progress.best == pytest.approx(best)
    if outcome == "fallback":
        assert state.stats["discrete"]["phase_0_compacted"] == pytest.approx(ours)


def test_the_search_result_is_never_later_than_its_fallback():
    """Whatever the search on phase 0's paths finds, the run returns the earlier of it and the
    discrete plan it had to beat (empty-16-16 at 50 agents, scenario 3)."""
    inst = import_movingai(
        vendored_map("empty-16-16"), vendored_map("empty-16-16-random-3.scen"), agents=50
    ).instance
    result = make_planner("stsf-lns", routes=False).plan(inst)
    searched = result.stats.get("search_on_phase_0_paths")  # set where the fallback won
    if searched is not None:
        assert result.stats["start"] == lns.DISCRETE_START
        assert result.actuation_time <= searched + 1e-9
    else:  # the search's plan, which the discrete plan (robots on 20 % of the cells) did not beat
        assert result.actuation_time <= result.stats["discrete"]["R_A"] + 1e-9
    assert verify(inst, result.to_solution(inst, "stsf-lns")).valid


def test_plans_whose_box_model_would_not_fit_still_run_in_lockstep():
    """The box model of a discrete plan's paths is built within the memory limit; the lockstep
    execution needs none of it."""
    from stsf.heuristics.execute import execute, orders_kept
    from stsf.heuristics.reroute import discrete_routes

    inst = import_movingai(
        vendored_map("room-32-32-4"), vendored_map("room-32-32-4-random-1.scen"), agents=50
    ).instance
    routes = discrete_routes(inst, 30.0)
    assert routes is not None
    refused = orders_kept(routes.instance, routes.arcs, 0.25, memory_limit=1000)
    assert not refused.ok and "memory limit" in refused.reason
    run = execute(routes.instance, routes.arcs, "auto", 0.25, memory_limit=1000)
    assert run.how == "lockstep" and verify(routes.instance, run.trajectories).valid
    result = make_planner("stsf-lns", routes=False, memory_limit=10**9).plan(inst)
    assert verify(inst, result.to_solution(inst, "stsf-lns")).valid


def test_where_the_box_model_would_not_fit_a_discrete_plan_is_executed_without_it():
    """The large-fleet path: with a memory limit no box model of these paths fits, stsf-lns
    plans through LaCAM's discrete plan, executed, and never builds the model."""
    inst = warehouse(30)
    planner = lns.LNSPlanner(routes=False, memory_limit=1e3, clock="work")
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(Problem, "build", lambda *a, **k: pytest.fail("built the box model"))
        result = planner.plan(inst)
    assert result.status.has_plan
    assert result.stats["start"].startswith("discrete MAPF plan")
    assert result.phases[-1].name == "discrete plan (no box model)"
    assert verify(inst, result.to_solution(inst, "stsf-lns")).valid


def test_where_neither_the_box_model_fits_nor_a_discrete_plan_is_found_it_says_so_at_once():
    inst = warehouse(30)
    planner = lns.LNSPlanner(routes=False, memory_limit=1e3, clock="work")
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(lns.planner, "discrete_routes", lambda *a, **k: None)
        patch.setattr(Problem, "build", lambda *a, **k: pytest.fail("built the box model"))
        with pytest.raises(MemoryError, match="would not fit .* no discrete MAPF plan"):
            planner.plan(inst)

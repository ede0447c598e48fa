"""The exact planners `milp` (Pyomo + HiGHS) and `cpsat` (OR-Tools CP-SAT) on known optima.

Robots of `tests.helpers.robot` have radius 0.3 (combined R = 0.6), vmax V = 0.15 and amax 0.15,
so tau = V / A = 1 s and a robot alone on a path of length D arrives at D / V + tau. The box cover
widens internal slice boundaries by eps = 1e-6 m, which can cost eps / V = 6.7e-6 s; expected
values are compared with an absolute tolerance of 1e-4 s.
"""

from __future__ import annotations

import math
import subprocess
import sys

import pytest

from stsf.benchmarks.instances.generate import generate
from stsf.planners.base import Status, Termination
from stsf.planners.registry import make_planner
from stsf.planners.verify import verify

from .helpers import instance, robot

BACKENDS = ("milp", "cpsat")
V, TAU = 0.15, 1.0


def solve(backend: str, inst, **options):
    options.setdefault("heuristic", "sequential")
    return make_planner(backend, **options).plan(inst)


def assert_valid_plan(inst, result, backend: str) -> None:
    assert result.status.has_plan, result.message
    report = verify(inst, result.to_solution(inst, backend))
    assert report.valid, report.errors
    assert result.lower_bound is not None and result.lower_bound <= result.actuation_time + 1e-9


def assert_proven(result, expected: float) -> None:
    assert result.status is Status.OPTIMAL and result.termination is Termination.PROVEN
    assert result.actuation_time == pytest.approx(expected, abs=1e-4)
    slack = result.stats.get("rounding_slack", 0.0)  # CP-SAT's honest bound loses the ticks
    assert result.lower_bound >= expected * (1 - 1e-4) - slack - 1e-4


@pytest.mark.parametrize("tie", [True, False])
@pytest.mark.parametrize("backend", BACKENDS)
def test_two_robots_crossing(backend, tie):
    """a: (0,5) -> (10,5), b: (5,0) -> (5,10), crossing at (5,5).

    They collide while (d_a - 5)^2 + (d_b - 5)^2 < 0.6^2, so both sides of the conflict are
    (4.4, 5.6), cut into two slices along d_a. One robot passes first without waiting; the other
    may enter its side (at 4.4, reached at 4.4/V without waiting) only tau after the first has
    left (5.6/V): it waits 1.2/V + tau = 9 s. R_A = 10/V + tau + 9 = 76.667 s either way.
    """
    inst = instance(robot("a", [[0, 5], [10, 5]]), robot("b", [[5, 0], [5, 10]]))
    result = solve(backend, inst, tie_boxes=tie)
    assert_valid_plan(inst, result, backend)
    assert_proven(result, 10 / V + TAU + 1.2 / V + TAU)
    assert result.stats["binaries"] >= 1  # the order is the solver's decision


@pytest.mark.parametrize(("tie", "heuristic"), [(True, "sequential"), (False, None)])
@pytest.mark.parametrize("backend", BACKENDS)
def test_one_robot_following_another_along_a_lane(backend, tie, heuristic):
    """a: (0,0) -> (10,0); b: (-1,0) -> (9,0), one metre behind on the same line.

    b's centre is at d_b - 1, so they collide while d_b - d_a lies in (0.4, 1.6). a's start lies on
    b's path and b's goal on a's: a must go first, and b can never overtake. The band is cut into
    16 slices of 0.6 m along d_a; slice [x0, x1] has b-side (x0 + 0.4, x1 + 1.6), and b enters it
    only tau after a has left (x1 + eps):
        x1/V + tau <= s + (x0 + 0.4)/V   =>   s >= (0.6 - 0.4)/V + tau + eps/V,
    the same delay s = 2.333 s for every slice with both robots at full speed; any wait of a
    would only add to it. R_A = b's arrival = 10/V + tau + s = 70.0 s (+ eps/V).

    Without the tie cut and without a heuristic horizon the middle slices are free decisions,
    so the solver itself has to rule out b going first.
    """
    inst = instance(robot("a", [[0, 0], [10, 0]]), robot("b", [[-1, 0], [9, 0]]))
    result = solve(backend, inst, tie_boxes=tie, heuristic=heuristic)
    assert_valid_plan(inst, result, backend)
    assert_proven(result, 10 / V + TAU + 0.2 / V + TAU)
    if not tie:
        assert result.stats["binaries"] > 0


@pytest.mark.parametrize("tie", [True, False])
@pytest.mark.parametrize("backend", BACKENDS)
def test_robot_passing_another_robots_goal(backend, tie):
    """a: (0,5) -> (6,5) passes b's goal; b: (5,3.7) -> (5,4.7), slower: V_b = A_b = 0.05.

    b parks 0.3 m from a's path, so a must pass before b enters its side of the conflict. At
    d_b (y = 3.7 + d_b) the conflict spans d_a in 5 -+ sqrt(0.36 - (1.3 - d_b)^2): b's side is
    (0.7, 1.0] (goal), a's side (5 - sqrt(0.27), 5 + sqrt(0.27)), cut into two slices. a never
    waits and leaves at (5 + sqrt(0.27))/V; b may leave d_b = 0.7 tau later, needs 0.3/0.05 s
    more and parks tau after that:
        R_A = (5 + sqrt(0.27))/0.15 + 1 + 6 + 1 = 44.797 s   (a alone: 6/V + tau = 41 s).
    """
    b = robot("b", [[5, 3.7], [5, 4.7]], vmax=0.05, amax=0.05)
    inst = instance(robot("a", [[0, 5], [6, 5]]), b)
    result = solve(backend, inst, tie_boxes=tie)
    assert_valid_plan(inst, result, backend)
    assert_proven(result, (5 + math.sqrt(0.27)) / V + TAU + 0.3 / 0.05 + TAU)


@pytest.mark.parametrize(
    ("tie", "slice_factor", "proven_by"),
    [(True, 1.0, "flags"), (False, 1.0, "solver"), (False, None, "flags")],
)
@pytest.mark.parametrize("backend", BACKENDS)
def test_head_on_swap_is_infeasible(backend, tie, slice_factor, proven_by):
    """a: (0,0) -> (10,0) and b: (10,0.1) -> (0,0.1): each start lies on the other's path.

    The box at a's start forces a first, the box at b's start forces b first, and in between
    they would have to pass through each other. With one box per conflict (slice_factor None)
    that single box is forced both ways; with slices, the tie groups see the contradiction; with
    neither, the solver must prove it (sequential finds no plan, so the safe horizon is used).
    """
    inst = instance(robot("a", [[0, 0], [10, 0]]), robot("b", [[10, 0.1], [0, 0.1]]))
    result = solve(backend, inst, tie_boxes=tie, slice_factor=slice_factor)
    assert result.status is Status.INFEASIBLE
    assert result.termination is Termination.PROVEN
    assert result.trajectories == [] and result.actuation_time is None
    assert result.lower_bound is None
    if proven_by == "flags":
        assert result.stats["infeasible_by"] == "flags"
        assert "flags" in result.message and "'a'" in result.message
    else:
        assert "solver_status" in result.stats and "proved" in result.message
    solution = result.to_solution(inst, backend)
    assert solution.trajectories == [] and solution.status is Status.INFEASIBLE


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_precedence_cycle_without_any_heuristic_plan_is_solved_on_the_safe_horizon(backend):
    """a: (0,0) -> (5,4) -> (10,0); b: (10,0.4) -> (5,-4) -> (0,0.4).

    Each start lies 0.4 m from the other's goal: a must leave its start area before b parks
    there and vice versa, a 2-cycle of the precedence graph, so `sequential` finds no plan and
    the model runs on the safe horizon. The paths part in between, and each robot leaves its
    start area (within 0.92 m, 6 s) long before the other arrives (after 80 s): nobody waits.
    R_A = the longer robot alone = 2 sqrt(5^2 + 4.4^2) / V + tau = 89.80 s.
    """
    a = robot("a", [[0, 0], [5, 4], [10, 0]])
    inst = instance(a, robot("b", [[10, 0.4], [5, -4], [0, 0.4]]))
    result = solve(backend, inst)
    assert result.stats["heuristic_used"] is None and result.stats["horizon_source"] == "safe"
    assert "cycle" in result.stats["heuristic_failures"][0]
    assert_valid_plan(inst, result, backend)
    assert_proven(result, 2 * math.hypot(5, 4.4) / V + TAU)


@pytest.mark.parametrize("backend", BACKENDS)
def test_time_limit_is_respected_and_the_incumbent_verifies(backend):
    inst = generate("crossing", 20, 1)
    limit = 3.0
    result = solve(backend, inst, time_limit=limit)
    # the solver stops at the limit of its own wall clock; the model's build and the plan's
    # extraction come on top and stretch with the machine's load (0.9 s at a load of 5), so
    # only a limit that is ignored fails here
    assert result.computation_time <= 4 * limit
    assert result.status is Status.FEASIBLE
    assert result.termination is Termination.TIME_LIMIT
    assert_valid_plan(inst, result, backend)
    assert result.stats["gap"] > 0
    # the anytime trace: improving incumbents in time order, ending at the returned plan
    times = [t for t, _ in result.trace]
    values = [v for _, v in result.trace]
    assert times == sorted(times) and values == sorted(values, reverse=True)
    assert values[0] == pytest.approx(result.stats["heuristic_R_A"])
    assert values[-1] == pytest.approx(result.actuation_time)
    assert times[-1] <= result.computation_time


FAMILY_CASES = [(f, n, s) for f in ("paper", "formation", "crossing", "corridor") for n, s in ((5, 1), (8, 2))]  # fmt: skip


@pytest.mark.parametrize(("family", "n", "seed"), FAMILY_CASES)
def test_both_back_ends_prove_the_same_optimum(family, n, seed):
    inst = generate(family, n, seed)
    sequential = make_planner("sequential").plan(inst)
    results = {b: solve(b, inst, time_limit=60) for b in BACKENDS}
    for backend, result in results.items():
        assert result.status is Status.OPTIMAL, (backend, result.stats)
        assert_valid_plan(inst, result, backend)
        assert result.actuation_time >= inst.static_bound() - 1e-9
        assert result.actuation_time <= sequential.actuation_time + 1e-9
    milp, cpsat = results["milp"], results["cpsat"]
    tolerance = 1e-3 * milp.actuation_time + cpsat.stats["rounding_slack"]
    assert abs(milp.actuation_time - cpsat.actuation_time) <= tolerance
    # each proven bound holds for the other back end's plan too
    assert milp.lower_bound <= cpsat.actuation_time + 1e-6
    assert cpsat.lower_bound <= milp.actuation_time + 1e-6


@pytest.mark.parametrize("family", ["paper", "crossing", "corridor", "formation"])
def test_the_tie_cut_keeps_the_optimum(family):
    """Tying overlapping boxes must never cut off the optimum (it is a valid cut)."""
    inst = generate(family, 7, 3)
    tied = solve("cpsat", inst, tie_boxes=True, gap=0.0)
    untied = solve("cpsat", inst, tie_boxes=False, gap=0.0)
    assert tied.status is Status.OPTIMAL and untied.status is Status.OPTIMAL
    assert tied.stats["binaries"] <= untied.stats["binaries"]
    slack = max(tied.stats["rounding_slack"], untied.stats["rounding_slack"])
    assert tied.actuation_time == pytest.approx(untied.actuation_time, abs=slack + 1e-6)


def test_stsf_is_never_better_than_a_proven_optimum():
    """A model that is too strict would let STSF beat its "optimum"; one that is too loose would
    return plans that fail verification. The optimum is warm-started by `sequential`, so STSF's
    plan is not handed to it."""
    for family, n, seed in FAMILY_CASES:
        inst = generate(family, n, seed)
        optimum = solve("milp", inst, time_limit=60, heuristic="sequential")
        assert optimum.status is Status.OPTIMAL
        assert_valid_plan(inst, optimum, "milp")
        for name in ("stsf-1", "stsf-n"):
            heuristic = make_planner(name).plan(inst)
            assert heuristic.status.has_plan, (name, heuristic.message)
            assert heuristic.actuation_time >= optimum.actuation_time * (1 - 1e-6), name


@pytest.mark.parametrize("backend", BACKENDS)
def test_default_heuristic_stsf_1_warm_starts_the_solver(backend):
    inst = generate("crossing", 8, 2)
    result = make_planner(backend, time_limit=60).plan(inst)
    assert result.stats["heuristic_used"] == "stsf-1"
    assert result.status is Status.OPTIMAL
    assert_valid_plan(inst, result, backend)
    stsf = make_planner("stsf-1").plan(inst)
    assert result.actuation_time <= stsf.actuation_time + 1e-9
    assert result.stats["heuristic_R_A"] == pytest.approx(stsf.actuation_time)


def test_highs_runs_again_with_another_thread_count():
    """HiGHS fixes its thread pool per process; the planner restarts it when the count changes."""
    inst = instance(robot("a", [[0, 5], [10, 5]]), robot("b", [[5, 0], [5, 10]]))
    results = [solve("milp", inst, threads=t) for t in (2, 1)]
    assert all(r.status is Status.OPTIMAL for r in results)
    assert "highs_scheduler_reset" in results[1].stats


def test_default_heuristic_is_stsf_1_and_options_are_checked():
    """The registry builds the warm start from its name (the exact planners take a planner
    object, not a name: milp never imports the heuristics itself)."""
    from stsf.heuristics.stsf import STSFSingle
    from stsf.milp.cpsat import CPSATPlanner
    from stsf.planners.sequential import SequentialPlanner

    assert isinstance(make_planner("milp").heuristic, STSFSingle)
    assert make_planner("cpsat").heuristic.name == "stsf-1"
    assert isinstance(make_planner("cpsat", heuristic="sequential").heuristic, SequentialPlanner)
    assert CPSATPlanner().heuristic is None  # built directly: a cold start unless given one
    with pytest.raises(ValueError, match="unknown planner"):
        make_planner("milp", heuristic="no-such-planner")
    with pytest.raises(ValueError, match="must be a planner"):
        CPSATPlanner(heuristic="stsf-1")
    with pytest.raises(ValueError, match="tick"):
        make_planner("cpsat", tick=0.0)
    with pytest.raises(ValueError, match="gap"):
        make_planner("cpsat", gap=-1.0)


def test_cli_solves_with_an_exact_planner_and_benchmarks_them(tmp_path):
    inst = tmp_path / "inst.json"
    generate("crossing", 4, 1).save(inst)
    cmd = [sys.executable, "-m", "stsf.benchmarks.cli"]
    solved = subprocess.run(
        [*cmd, "solve", str(inst), "-p", "cpsat", "--time-limit", "10",
         "--option", "heuristic=sequential"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert solved.returncode == 0, solved.stderr
    assert "status optimal" in solved.stdout and "bound" in solved.stdout
    bench = subprocess.run(
        [*cmd, "bench-exact", "--robots", "4", "--families", "crossing", "--time-limit", "10",
         "--heuristic", "sequential"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert bench.returncode == 0, bench.stderr
    table = bench.stdout.splitlines()
    assert any(
        line.startswith("crossing") and "milp" in line and "optimal" in line for line in table
    )
    assert any(
        line.startswith("crossing") and "cpsat" in line and "optimal" in line for line in table
    )

"""`stsf-lns`, the order bound and the exact planners under stop="rt"."""

from __future__ import annotations

import numpy as np
import pytest

from stsf.benchmarks.instances.generate import generate
from stsf.benchmarks.instances.mapimport import import_movingai
from stsf.benchmarks.instances.movingai import vendored_map
from stsf.heuristics.lns import LNSPolicy
from stsf.heuristics.lns.operators import cpsat_move, plan_of
from stsf.heuristics.lns.phases import StsfN
from stsf.heuristics.lns.state import OperatorStats, OrderedSchedule
from stsf.milp.cpsat import NeighbourhoodModel
from stsf.milp.model import (
    DisjunctiveModel,
    horizon_from_actuation_time,
    order_bound,
)
from stsf.planners.base import Clock, Status, Termination
from stsf.planners.problem import Problem
from stsf.planners.registry import make_planner
from stsf.planners.verify import verify

from .helpers import search_state

FAMILIES = ("paper", "crossing", "corridor", "formation")


def valid(inst, result, name="stsf-lns") -> float:
    assert result.status.has_plan, result.message
    report = verify(inst, result.to_solution(inst, name))
    assert report.valid, report.errors
    assert result.lower_bound is None or result.lower_bound <= result.actuation_time + 1e-9
    return result.actuation_time


@pytest.mark.parametrize("family", FAMILIES)
def test_lns_plans_verify_and_never_lose_to_stsf_1(family):
    inst = generate(family, 12, 2)
    first = valid(inst, make_planner("stsf-1").plan(inst), "stsf-1")
    for options in ({}, {"whole_decisions": 0, "stop": "limit", "max_moves": 12}):
        ra = valid(inst, make_planner("stsf-lns", **options).plan(inst))
        assert ra <= first + 1e-9


@pytest.mark.parametrize("family", ("paper", "crossing"))
def test_lns_runs_stsf_n_first_and_a_zero_loss_cap_stops_there(family):
    """Phase 0 is stsf-n's own run: with no loss allowed after it, stsf-lns returns stsf-n's
    plan (same orderings, same Lemma-1 stop); with the default cap it is never worse."""
    inst = generate(family, 24, 3)
    paper = make_planner("stsf-n").plan(inst)
    capped = make_planner("stsf-lns", loss_cap=0.0).plan(inst)
    assert capped.stats["start"] != "synchronized"
    assert capped.stats["halt"] in ("rt: loss cap reached", "bound met")
    assert capped.stats["operators"]["evolve"]["moves"] + 1 == paper.stats["iterations"]
    assert valid(inst, capped) == pytest.approx(paper.actuation_time, rel=1e-12)
    assert valid(inst, make_planner("stsf-lns").plan(inst)) <= paper.actuation_time + 1e-9
    with pytest.raises(ValueError, match="loss_cap"):
        make_planner("stsf-lns", loss_cap=-0.1)


def test_lns_on_a_map_instance_with_obstacles():
    imported = import_movingai(
        vendored_map("room-32-32-4"),
        vendored_map("room-32-32-4").with_name("room-32-32-4-random-1.scen"),
        agents=20,
    )
    inst = imported.instance
    assert inst.obstacles
    for options in ({}, {"whole_decisions": 0, "stop": "limit", "max_moves": 8}):
        valid(inst, make_planner("stsf-lns", **options).plan(inst))


def test_lns_is_never_better_than_a_proven_optimum():
    for seed in (1, 2, 3):
        inst = generate("crossing", 8, seed)
        exact = make_planner("cpsat", heuristic="sequential", time_limit=60).plan(inst)
        assert exact.status is Status.OPTIMAL
        slack = exact.stats.get("rounding_slack", 0.0)
        for options in ({}, {"whole_decisions": 0, "stop": "limit", "max_moves": 10}):
            ra = valid(inst, make_planner("stsf-lns", **options).plan(inst))
            assert ra >= exact.actuation_time - slack - 1e-6


def test_small_instances_are_solved_whole_by_cpsat():
    inst = generate("crossing", 12, 1)
    result = make_planner("stsf-lns", stop="limit", time_limit=60).plan(inst)
    assert result.stats["lns"] == "whole instance (CP-SAT)"
    assert result.status is Status.OPTIMAL
    exact = make_planner("cpsat", time_limit=60).plan(inst)
    assert result.actuation_time == pytest.approx(exact.actuation_time, abs=1e-3)


def test_the_lns_path_reports_its_operators_and_stops_by_the_rule():
    inst = generate("crossing", 16, 3)
    result = make_planner("stsf-lns", whole_decisions=0).plan(inst)
    valid(inst, result)
    ops = result.stats["operators"]
    assert set(ops) == {"evolve", "cpsat"}
    assert result.stats["moves"] == sum(op["moves"] for op in ops.values())
    assert result.termination in (Termination.STOPPED, Termination.PROVEN)
    assert all(b < a for (_, a), (_, b) in zip(result.trace, result.trace[1:], strict=False))


def _model_and_plan(inst):
    problem = Problem.build(inst)
    start = make_planner("stsf-1").solve(problem, Clock())
    model = DisjunctiveModel.build(
        problem, horizon_from_actuation_time(problem.actuation_time(start.schedule))
    )
    return problem, model, plan_of(model, start.schedule, 1e-9)


@pytest.mark.parametrize("family", ("paper", "crossing", "corridor"))
def test_the_cpsat_neighbourhood_model_accepts_its_hint_and_never_gets_worse(family):
    """The sub-model fixes the other robots at the current plan in ticks and hints the free
    ones with it, so it is feasible; whatever it returns is retimed into a plan no worse."""
    from ortools.sat.python import cp_model

    inst = generate(family, 20, 1)
    problem, model, plan = _model_and_plan(inst)
    rng = np.random.default_rng(0)
    for _ in range(3):
        free = rng.choice(inst.n, 6, replace=False)
        sub = NeighbourhoodModel(model, plan.direction, free, 1e-3)
        solver = cp_model.CpSolver()
        solver.parameters.num_workers = 1
        solver.parameters.max_time_in_seconds = 10
        solver.parameters.fix_variables_to_their_hinted_value = True
        assert solver.solve(sub.cp) in (cp_model.OPTIMAL, cp_model.FEASIBLE)
        search = type("S", (), {"model": model, "plan": plan})()
        candidate, _ = cpsat_move(search, free, 5.0, 1e-3, 0, 1e-9, 0.25)
        assert isinstance(candidate, OrderedSchedule)
        assert candidate.actuation_time <= plan.actuation_time + 1e-6
        report = verify(inst, problem.realize(candidate.schedule))
        assert report.valid, report.errors


@pytest.mark.parametrize("family", FAMILIES)
def test_the_order_bound_is_a_bound(family):
    for seed in (1, 2, 3):
        inst = generate(family, 9, seed)
        _, model, plan = _model_and_plan(inst)
        exact = make_planner("cpsat", heuristic="sequential", time_limit=60).plan(inst)
        assert exact.status is Status.OPTIMAL
        optimum = exact.actuation_time
        for upper in (None, plan.actuation_time, optimum):
            bound = order_bound(model, upper=upper)
            assert inst.static_bound() - 1e-9 <= bound <= optimum + 1e-6
        assert order_bound(model) <= plan.actuation_time + 1e-6


def test_the_order_bound_proves_head_on_meetings():
    """Two robots meeting head-on in a street: one waits for the other to clear it, whichever
    goes first; the bound sees it pair by pair (the static bound cannot). Here the street runs
    from a's start to b's goal, so a has to go first."""
    from .helpers import instance, robot

    inst = instance(
        robot("a", [[0, 0], [10, 0], [10, 1]]),
        robot("b", [[10, -1], [10, 0], [0, 0]]),
    )
    _, model, plan = _model_and_plan(inst)
    bound = order_bound(model, upper=plan.actuation_time)
    assert bound > 1.3 * inst.static_bound()
    assert bound <= plan.actuation_time + 1e-6


def test_the_order_bound_proves_a_corridor_plan_optimal():
    """Corridor robots follow each other along lanes behind parked robots: the forced orders
    chain them and the bound meets stsf-1's plan, far above the static bound."""
    inst = generate("corridor", 60, 1)
    _, model, plan = _model_and_plan(inst)
    assert order_bound(model) == pytest.approx(plan.actuation_time, rel=1e-9)
    assert order_bound(model) > 1.005 * inst.static_bound()
    result = make_planner("stsf-lns").plan(inst)
    assert result.status is Status.OPTIMAL
    assert result.stats["halt"] == "bound met"


@pytest.mark.parametrize("backend", ("cpsat", "milp"))
def test_exact_planners_under_the_rt_rule(backend):
    inst = generate("crossing", 12, 1)
    result = make_planner(backend, stop="rt", time_limit=60).plan(inst)
    valid(inst, result, backend)
    assert result.stats["stop"] == "rt"
    if result.status is not Status.OPTIMAL:
        assert result.termination is Termination.STOPPED
        assert result.stats["halt"]
    with pytest.raises(ValueError, match="stop"):
        make_planner(backend, stop="lemma1")


def test_lns_takes_the_synchronized_plan_only_when_it_is_safe():
    from stsf.planners.verify import min_separation

    lift = generate("show", 60, 1, **{"from": "grid", "to": "sphere"})  # expands and lifts
    result = make_planner("stsf-lns").plan(lift)
    assert result.stats["start"] == "synchronized" and result.status is Status.OPTIMAL
    assert valid(lift, result) == pytest.approx(lift.static_bound(), rel=1e-12)
    assert min_separation(lift, result.trajectories) >= 1.0
    cross = generate("crossing", 12, 1)  # everyone meets in the middle: synchronized collides
    other = make_planner("stsf-lns").plan(cross)
    assert other.stats["start"] != "synchronized"
    assert valid(cross, other) > cross.static_bound()


class _FlatEvolution:
    """An ordering evolution whose orderings never improve on the first plan (stsf-n's
    Lemma-1 stop after `orderings` of them)."""

    def __init__(self, orderings: int) -> None:
        self.best, self.left, self.steps = [10.0], orderings, 0

    def stsf_n_running(self) -> bool:
        return True

    def predicts_gain_below(self, incumbent: float) -> bool:
        return self.steps < self.left

    def step(self) -> float:
        self.steps += 1
        return 10.0


class _TickingClock:
    """0.25 s pass at every look at the clock."""

    def __init__(self) -> None:
        self.now = 0.0

    def elapsed(self) -> float:
        self.now += 0.25
        return self.now

    def expired(self) -> bool:
        return False


@pytest.mark.parametrize("patience", [False, True])
def test_phase_0_waits_for_a_gain_only_where_paths_may_change(patience):
    # fixed paths: stsf-n's own stop (50 orderings); paths that may change: about
    # phase_0_patience s without a gain
    planner = make_planner("stsf-lns")
    schedule = [np.zeros(1)]
    state = search_state(
        planner,
        clock=_TickingClock(),
        rerouting=patience,
        evolution=_FlatEvolution(50),
        ops={"evolve": OperatorStats()},
        schedule=schedule,
    )
    StsfN().run(planner, state)
    assert state.schedule is schedule and state.halt is None
    if patience:
        assert state.evolution.steps <= planner.policy.phase_0_patience / 0.25 + 1
    else:
        assert state.evolution.steps == 50


def test_the_whole_instance_runs_only_where_its_model_build_fits_the_loss_cap():
    # crossing at 12 robots is solved whole under rt; a build that cannot fit the cap stops
    # the run there, with no CP-SAT neighbourhood move in its place
    inst = generate("crossing", 12, 1)
    whole = make_planner("stsf-lns").plan(inst)
    assert whole.stats["lns"] == "whole instance (CP-SAT)"
    slow_build = LNSPolicy(cpsat_seconds_per_element=1e9)
    capped = make_planner("stsf-lns", policy=slow_build).plan(inst)
    assert capped.stats["halt"] == "rt: loss cap reached"
    assert capped.stats.get("lns") != "whole instance (CP-SAT)"
    assert capped.stats["operators"]["cpsat"]["moves"] == 0
    valid(inst, capped)

"""Discrete MAPF plans in `stsf-lns` (DESIGN §13): where robots crowd, a plan in which they step
aside and come back, executed on its own paths.

`discrete_pays` decides whether to try one, `discrete_plan` makes and executes one (LaCAM with
PIBT, refined: heuristics/reroute.py), `executed` runs a discrete plan in lockstep where that
keeps every pair apart, else through the box model (its passing orders kept) or in lockstep at a
timestep of tau, whichever arrives first.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ...planners.base import Clock, Halt, PlanResult, Status
from ...planners.instance import Instance
from ...planners.problem import Problem
from ...planners.stopping import Progress
from ...planners.trajectory import Trajectory
from ..execute import MAPF_SLICE_FACTOR, execute
from ..reroute import DiscreteRoutes, discrete_routes
from ..routes import RoutePolicy, RouteTable, improve_latest, lockstep_plan, not_applicable
from .finish import bounded_by, followed
from .state import LNSSettings

DISCRETE_START = "discrete MAPF plan (LaCAM, refined)"


def dense(instance: Instance, share: float) -> bool:
    """Robots on at least `share` of the free cells of the instance's grid."""
    grid = instance.grid
    return grid is not None and instance.n >= share * np.count_nonzero(grid.free)


def discrete_pays(
    planner: LNSSettings, problem: Problem, progress: Progress, routed_anew: bool
) -> bool:
    """Whether to try a discrete MAPF plan's paths: the paths may change, and the best plan so
    far (stsf-1's where robots are dense, phase 0's elsewhere) is at least the policy's
    trigger x the static bound of its paths (robots wait most of the time: dense rooms and
    small open maps, where stepping aside beats waiting); not from a hint (on LaCAM3's
    room-32-32-4 plan at 200 agents it took 17 s and lost to the hint's 98.0 s)."""
    policy = planner.policy
    grid = problem.instance.grid
    if not planner.reroute or grid is None or routed_anew or problem.hint is not None:
        return False  # a hint is the plan to improve, on its paths
    crowded = dense(problem.instance, policy.dense_share)
    trigger = policy.discrete_trigger_dense if crowded else policy.discrete_trigger
    return progress.best >= trigger * problem.instance.static_bound()


def discrete_plan(
    planner: LNSSettings, problem: Problem, progress: Progress, clock: Clock, trace, stats
) -> PlanResult | None:
    """A discrete MAPF plan refined for the policy's share of the gap (at most its seconds),
    executed; None if none was found."""
    policy = planner.policy
    budget = min(policy.discrete_share * progress.gap, policy.discrete_seconds)
    began = clock.elapsed()
    routes = discrete_routes(problem.instance, budget, refine_seconds=budget)
    result = None if routes is None else executed(planner, problem.instance, routes, clock, trace)
    if result is None or result.actuation_time is None:
        return None
    stats["discrete"] = {
        "R_A": result.actuation_time,
        "execution": result.stats["execution"],
        "makespan": routes.plan.makespan,
        "refine_seconds": budget,
        "seconds": clock.elapsed() - began,
    }
    return result


def executed(
    planner: LNSSettings, instance: Instance, routes: DiscreteRoutes, clock: Clock, trace
) -> PlanResult | None:
    """A discrete plan's execution on the plan's paths (heuristics/execute.py, the executor of
    `stsf import mapf-plan`): in lockstep where that keeps every pair apart, else the earlier
    of lockstep at a timestep of tau and its orders kept at every box (on a cover at least
    MAPF_SLICE_FACTOR fine), compacted. None if neither executes it. No search on its paths:
    on room-32-32-4 (100 and 200 agents, six instances) and empty-16-16 (100, two) it never
    changed the compacted R_A of the box model's execution, for 0.1-3 s of R_C."""
    factor = min(planner.slice_factor or MAPF_SLICE_FACTOR, MAPF_SLICE_FACTOR)
    run = execute(routes.instance, routes.arcs, "auto", factor, planner.memory_limit)
    if not run.ok:
        return None
    stats: dict[str, Any] = {"stop": planner.stop, "start": DISCRETE_START, **run.stats}
    stats.update(routed_anew="discrete MAPF plan", halt=Halt.RT)
    trace = [*trace, (clock.elapsed(), run.actuation_time)]
    trajectories, schedule = run.trajectories, run.schedule
    if run.how == "lockstep":
        stats["step"] = run.step
        finish = _routes_finish(planner, routes, run.step, clock, trace)
        if finish is not None:
            trajectories, stats["routes_finish"], schedule = finish[0], finish[1], None
    bound = routes.instance.static_bound()
    result = PlanResult(
        Status.FEASIBLE,
        Halt.RT.termination,
        trajectories=trajectories,
        lower_bound=bound,
        stats=stats,
        trace=trace,
        schedule=schedule,
    )
    bounded_by(result, bound)
    return followed(result, instance, routes.instance, True)


def _routes_finish(
    planner: LNSSettings, routes: DiscreteRoutes, step: float, clock: Clock, trace: list
) -> tuple[list[Trajectory], dict[str, object]] | None:
    """The lockstep plan's last robots routed anew on the reservation table against the
    others' lockstep motion (any grid route, diagonal moves included; heuristics/routes.py),
    while R_A falls and the rt rule finds a move worth its cost: a discrete plan's makespan is
    set by a few robots on 4-connected paths (warehouse-20-40-10-2-2 at 3,000 robots: one
    robot at 460 s, the 99th percentile at 424 s). The realized motion and what the search
    did, or None where no move was kept (or route plans do not apply)."""
    if not planner.routes or not_applicable(routes.instance) is not None:
        return None
    table = RouteTable(routes.instance)
    plan = lockstep_plan(table, routes.arcs, step)
    if plan is None:
        return None
    # A move's gain is at most the gap between the two latest arrivals, which says little
    # about the next (3,000 robots on warehouse-20-40-10-2-2: 460 -> 457 -> 447 s): the rule
    # explores for its share of the first gap whatever the first moves find, as exact searches do.
    progress = Progress(
        lower_bound=routes.instance.straight_line_bound(), guaranteed_exploration=True
    )
    policy = RoutePolicy(planner.stop, 1, max_moves=planner.max_moves)
    plan, search = improve_latest(table, plan, clock, progress, policy)
    if search.accepted == 0:
        return None
    trace.extend(progress.history[1:])
    return table.trajectories(plan), {**search.as_dict(), "R_A": plan.actuation_time}

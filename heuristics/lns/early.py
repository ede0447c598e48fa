"""The plans `stsf-lns` tries before it builds any box model.

1. A synchronised plan (`synchronized_if_safe`): everyone departs at 0, no waits. Where it keeps
   every pair apart it needs no search (formations that expand or lift).
2. On a map, the route plan (`route_plan`): timed routes on the reservation table
   (heuristics/routes.py), improved by re-routing moves while they pay. It is final unless the
   box model's search may still gain more than it is expected to cost.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ...planners.base import Clock, Halt, PlanResult, Status, Termination, termination_of
from ...planners.conflicts import BYTES_PER_BOX
from ...planners.instance import Instance
from ...planners.stopping import Progress
from .. import routes
from .discrete import dense
from .finish import bounded_by
from .policy import LNSPolicy
from .state import LNSHalt

ROUTES_START = "timed routes on the reservation table"


def synchronized_if_safe(instance: Instance, stop: str, policy: LNSPolicy) -> PlanResult | None:
    """A synchronised plan (everyone departs at 0, all arrive together, no waits) that keeps
    every pair apart, else None. First the synchronized baseline's (each robot's own profile
    stretched to the static bound: optimal when safe), then the common-time plan (every robot
    at the same fraction of its path: CAPT's motion, safe on formations spaced sqrt(2) x the
    safety distance under the least-squares assignment), taken when it arrives at the static
    bound or, under the rt rule, within `policy.common_time_share` of it. Formations that expand
    or lift often pass (a ground grid to a sphere); crossings never do, and the exact
    separation check (the verifier's) costs a fraction of the conflict model's build."""
    from ..synchronized import common_time_plan, synchronized_plan

    if any(r.leg_vmax is not None for r in instance.robots):
        return None  # both profiles run along a whole path at one speed limit
    static = instance.static_bound()
    plan = synchronized_plan(instance)
    if keeps_apart(instance, plan):
        plan.status, plan.termination = Status.OPTIMAL, Termination.PROVEN
        plan.stats.update(start="synchronized", halt=Halt.BOUND_MET)
        return plan
    plan = common_time_plan(instance)
    arrival = float(plan.stats["arrival"])
    optimal = arrival <= static * (1.0 + 1e-12)
    close = stop == "rt" and arrival <= static * (1.0 + policy.common_time_share)
    if not (optimal or close) or not keeps_apart(instance, plan):
        return None
    halt = Halt.BOUND_MET if optimal else Halt.RT
    plan.status = Status.OPTIMAL if optimal else Status.FEASIBLE
    plan.termination = halt.termination
    plan.stats.update(start="common-time", halt=halt)
    return plan


def keeps_apart(instance: Instance, plan: PlanResult) -> bool:
    """Whether no two robots of the plan ever touch: a sampled check first (it finds most
    collisions at a fraction of the cost), then the verifier's exact one, asked only whether
    the minimum separation is below 1 (the windows of reach 1: at 20,000 drones 4.5 s instead
    of 7-10 s for the exact minimum, which the verification after the plan reports)."""
    from ...planners.verify import collides_at_samples, min_separation

    if collides_at_samples(instance, plan.trajectories):
        return False
    return min_separation(instance, plan.trajectories, below=1.0) >= 1.0


def route_plan(
    instance: Instance,
    clock: Clock,
    policy: LNSPolicy,
    search_policy: routes.RoutePolicy,
    seed: int,
    memory_limit: float,
) -> tuple[PlanResult | None, bool]:
    """The route plan of a map instance, and whether it is final (module docstring): it is,
    unless the gap to the static bound of the instance's paths (no schedule on them does
    better; where robots crowd the map, to the straight-line bound of any paths) is larger
    than the box model's expected cost, `policy.route_box_seconds` per pair
    of robots whose paths share a cell, and the model is expected to fit in `memory_limit`
    (bytes). (None, False) where route plans do not apply."""
    if routes.not_applicable(instance) is not None:
        return None, False
    table = routes.RouteTable(instance)
    plan = table.schedule(table.order())
    if plan is None:
        return None, False
    bound = instance.straight_line_bound()  # holds for any paths
    progress = Progress(lower_bound=bound)
    progress.record(clock.elapsed(), plan.actuation_time)
    plan, search = routes.improve(
        table, plan, clock, progress, search_policy, np.random.default_rng(seed)
    )
    pairs = table.shared_cell_pairs()
    cost = policy.route_box_seconds * pairs
    # where robots crowd, the search's discrete plan leaves these paths (phase 0b) and may
    # beat their static bound: the gap is then to the bound of any paths (room-32-32-4 at 50
    # agents, scenario 5: the route plan's 59.7 s was taken as final, 3.6 s above its paths'
    # bound, where the discrete plan gives 51.0 s)
    crowded = dense(instance, policy.dense_share)
    gap = plan.actuation_time - (bound if crowded else instance.static_bound())
    fits = policy.boxes_per_shared_cell * pairs * BYTES_PER_BOX <= memory_limit
    final = search.halt in (Halt.TIME_LIMIT, Halt.MOVE_LIMIT) or gap <= cost or not fits
    stats: dict[str, Any] = {
        "stop": search_policy.stop,
        "start": ROUTES_START,
        "routes": {
            **search.as_dict(),
            "R_A": plan.actuation_time,
            "box_model_seconds": cost,
            "box_model_fits": fits,
        },
        "halt": search.halt if final else LNSHalt.BOX_MODEL_NEXT,
        "rerouted": [instance.robots[r].id for r in sorted(plan.rerouted)],
    }
    result = PlanResult(
        Status.FEASIBLE,
        termination_of(search.halt),
        trajectories=table.trajectories(plan),
        lower_bound=bound,
        stats=stats,
        trace=list(progress.history),
    )
    bounded_by(result, bound)
    return result, final

"""Executing a discrete MAPF plan in the toolkit's timing model: the one executor that
`stsf import mapf-plan --solution` and `stsf-lns`'s discrete plans use.

A discrete plan (every robot's cell at every timestep) becomes a motion of the timing model
(DESIGN §6, §13) in one of two ways:

- in lockstep (heuristics/lockstep.py): every robot keeps the plan's timesteps, one per move at
  its vmax; R_A is the makespan in timesteps plus tau. It keeps the plan's synchronised
  following and rotations, which no box order expresses, so it is taken only where the
  verifier's exact check finds every pair apart;
- its orders kept (MAPF-POST): the plan's passing order at every box of the conflict model of
  its paths, every robot as early as those orders allow (straight from the orders where the
  plan clears every box one robot after the other, else through the disjunctive model, whose
  tie groups decide boxes both robots were inside at once), then handover-compacted.

`auto` takes lockstep where it keeps every pair apart at the plan's own timestep, else the
earlier of lockstep at a timestep of tau and the orders kept.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..milp.model import DisjunctiveModel, ProvenInfeasible, earliest_schedule
from ..milp.orders import REASONS, Orders, order_cycle, orders_from_windows, passage_times
from ..planners.conflicts import ModelTooLarge
from ..planners.instance import Instance
from ..planners.problem import Problem
from ..planners.trajectory import Trajectory, actuation_time
from .compaction import compact, earliest_of_orders, first_to_clear
from .lockstep import in_lockstep, plan_step

EXECUTIONS = ("auto", "lockstep", "orders")  # the ways `execute` runs a plan
# The box cover a discrete plan's motion needs: robots that follow each other one cell apart
# are inside one box together at slice factor 1 (issue 14's mapf-plan measurements: 0 of 70
# LaCAM3 plans realised at 1, 66 of 70 at 0.25).
MAPF_SLICE_FACTOR = 0.25


@dataclass
class Execution:
    """A discrete plan executed (`trajectories`, on the plan's paths), or why it was not."""

    how: str = ""  # "lockstep" or "orders kept"; "" when there is no motion
    trajectories: list[Trajectory] = field(default_factory=list)
    schedule: list[np.ndarray] | None = None  # the ideal schedule of the orders kept
    problem: Problem | None = None  # the box model, where the orders were tried
    orders: Orders | None = None
    step: float = 0.0  # lockstep: seconds per timestep
    stretched: bool = False  # lockstep at a timestep of tau, not the plan's own
    cycle: list[int] = field(default_factory=list)  # robots whose orders close a cycle
    reason: str = ""  # one line when there is no motion (or why the orders were refused)
    stats: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return bool(self.trajectories)

    @property
    def actuation_time(self) -> float | None:
        """R_A (`planners.trajectory.actuation_time`: None without motion)."""
        return actuation_time(self.trajectories)


def execute(
    instance: Instance,
    arcs: Sequence[np.ndarray],
    mode: str = "auto",
    slice_factor: float | None = None,
    memory_limit: float | None = None,
) -> Execution:
    """The plan executed as `mode` says (module docstring). `instance` has every robot on its
    plan path, `arcs[k]` robot k's distance along it at every timestep; the orders kept are
    read on a box cover of `slice_factor` (default MAPF_SLICE_FACTOR) within `memory_limit`
    bytes."""
    if mode not in EXECUTIONS:
        raise ValueError(f"mode must be one of {', '.join(EXECUTIONS)}, not {mode!r}")
    lockstep = None
    if mode != "orders":
        lockstep = in_lockstep(instance, arcs)
        if lockstep is not None and (mode == "lockstep" or not lockstep.stretched):
            return _lockstep_execution(lockstep)
    if mode == "lockstep":
        reason = "two robots touch in the lockstep motion of the plan, at any timestep tried"
        return Execution(reason=reason)
    factor = MAPF_SLICE_FACTOR if slice_factor is None else slice_factor
    kept = orders_kept(instance, arcs, factor, memory_limit)
    if lockstep is not None and (
        not kept.ok or _earlier(lockstep.actuation_time, kept.actuation_time)
    ):
        return _lockstep_execution(lockstep, refused=kept.reason)
    return kept


def _earlier(a: float | None, b: float | None) -> bool:
    """Whether R_A `a` comes before `b` (None, no motion, comes after any motion)."""
    return a is not None and (b is None or a < b)


def _lockstep_execution(lockstep, refused: str = "") -> Execution:
    stats = {
        "execution": "lockstep",
        "step_seconds": lockstep.step,
        "stretched": lockstep.stretched,
    }
    if refused:
        stats["orders_refused"] = refused
    return Execution(
        "lockstep",
        lockstep.trajectories,
        step=lockstep.step,
        stretched=lockstep.stretched,
        stats=stats,
    )


def orders_kept(
    instance: Instance,
    arcs: Sequence[np.ndarray],
    slice_factor: float | None,
    memory_limit: float | None = None,
) -> Execution:
    """The plan's order at every box, each robot as early as those orders and its vmax/amax
    allow, compacted and realized (module docstring); the reason names the robots where the
    box model cannot keep the orders, or cannot be built within `memory_limit`."""
    try:
        problem = Problem.build(instance, slice_factor=slice_factor, memory_limit=memory_limit)
    except ModelTooLarge as exc:
        return Execution(reason=str(exc))
    steps = max(len(a) for a in arcs)
    times = np.arange(steps) * plan_step(instance, arcs)  # only the orders matter
    windows = passage_times(problem.conflicts, [times] * instance.n, list(arcs))
    first = first_to_clear(*windows)
    schedule = None if first is None else earliest_of_orders(problem, first)
    model, orders = None, None
    if schedule is None:  # some box held both robots at once: its tie group decides it
        try:
            model = DisjunctiveModel.build(problem, horizon=None, tie_boxes=True)
        except ProvenInfeasible as exc:
            return Execution(problem=problem, reason=str(exc))
        orders = orders_from_windows(model, *windows)
        if not orders.realisable:
            return Execution(
                problem=problem, orders=orders, reason=_refused(problem, orders, times)
            )
        schedule = earliest_schedule(model, orders.direction)
        if schedule is None:
            return _cycle(problem, model, orders)
    schedule, compaction = compact(problem, schedule)
    stats: dict[str, Any] = {
        "execution": "orders kept",
        "ordered_boxes": problem.conflicts.n_boxes,  # every box in the plan's order
        "refused_pairs": 0,
        "slice_factor": problem.conflicts.slice_factor,
        "compaction": compaction,
        **({} if model is None else {"tie_groups": model.stats["tie_groups"]}),
        **problem.stats(),
    }
    trajectories = [  # on the plan's paths, as the lockstep motion's
        Trajectory(t.id, t.knots, robot.path)
        for t, robot in zip(problem.realize(schedule), instance.robots, strict=True)
    ]
    return Execution("orders kept", trajectories, schedule, problem, orders, stats=stats)


def _cycle(problem: Problem, model: DisjunctiveModel, orders: Orders) -> Execution:
    """No schedule keeps these orders: they close a cycle (the robots it passes)."""
    ids = [r.id for r in problem.instance.robots]
    boxes = order_cycle(model, orders.direction)
    pairs = [(int(i), int(j)) for i, j in np.unique(problem.conflicts.robot[boxes], axis=0)]
    cycle = sorted({r for pair in pairs for r in pair})
    names = ", ".join(f"{ids[i]}-{ids[j]}" for i, j in pairs[:5])
    more = f", ... ({len(pairs)} pairs)" if len(pairs) > 5 else ""
    reason = (
        f"the plan's orders close a cycle through {len(cycle)} robots: {names}{more}"
        if len(pairs)
        else "the earliest schedule of the plan's orders breaks a box (internal error)"
    )
    return Execution(problem=problem, orders=orders, cycle=cycle, reason=reason)


def _refused(problem: Problem, orders: Orders, times: np.ndarray, shown: int = 5) -> str:
    """Why the box model cannot keep the plan's orders, naming the first robot pairs."""
    ids = [r.id for r in problem.instance.robots]
    step = float(times[1] - times[0]) if len(times) > 1 else 1.0
    pairs = orders.refused_pairs(problem.conflicts)
    parts = []
    for i, j, b in pairs[:shown]:
        why = REASONS[int(orders.refused[b])]
        if why == "together":
            t0, t1 = (v / step for v in orders.overlap(b))
            parts.append(f"{ids[i]}-{ids[j]} (both inside one box at steps {t0:.2f}-{t1:.2f})")
        elif why == "split":
            parts.append(f"{ids[i]}-{ids[j]} (one conflict passed in both orders)")
        else:
            parts.append(f"{ids[i]}-{ids[j]} (an order the start/goal flags forbid)")
    more = f", ... ({len(pairs)} pairs)" if len(pairs) > shown else ""
    counts = orders.counts()
    return (
        f"the box model cannot keep the plan's order for {len(pairs)} robot pairs "
        f"({counts['boxes'] - counts['ordered']} of {counts['boxes']} boxes: synchronised "
        f"following or rotations): {', '.join(parts)}{more}"
    )

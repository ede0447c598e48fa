"""Lockstep execution of a discrete plan: every robot keeps the plan's timesteps.

A discrete MAPF plan (one cell or a wait per agent per timestep) is executed with one timestep
per `step` seconds: in the ideal motion of the shared timing model (DESIGN §6) each robot
leaves its cell at the start of the timestep at which the plan moves it and crosses to the next
cell at its vmax (then waits out the timestep if it is faster than the step asks); the shared
moving-average realizer turns that into the real motion. Every robot arrives tau after the
end of its last move, so at one timestep per cell at vmax R_A is the plan's makespan in
timesteps plus tau: at 1 m cells, 1 m/s and 1 m/s², the plan's makespan in seconds plus the one
second of acceleration any robot pays.

Why it can keep apart what the box model refuses. A valid plan puts no two agents in one cell and
swaps none, so the ideal robots, moving in lockstep, stay at least 1/sqrt(2) cell apart (two
robots turning a corner one behind the other are the closest case). The realized robot is
somewhere the ideal one was during the last tau seconds; where tau equals the step (the
defaults) every robot's lag behind its ideal position is a function of its own last two
timesteps, and the realized robots keep the same 1/sqrt(2) cell apart on every plan measured
(shared maps, 50-300 agents). That is more than 2 r = 0.6 m, but it is not a theorem for every
radius, cell and amax, so the motion is taken only when the verifier's exact check of the whole
motion (`keeps_apart`) finds every pair apart; otherwise there is none, and the caller
executes the plan through the box model instead (MAPF-POST: its passing orders, padded by tau).
The box model pads every handover by tau and cannot keep synchronised following round a corner
or rotations at all, which is what this execution keeps.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..planners.instance import Instance
from ..planners.timing import realize
from ..planners.trajectory import Trajectory, actuation_time
from ..planners.verify import keeps_apart


def lockstep_departures(arc: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """(checkpoints, departures) of the ideal motion that keeps a plan's timesteps: `arc` is the
    robot's distance along its path at every timestep (non-decreasing: waits repeat a value);
    it departs each distinct position at the start of the timestep that moves it on."""
    arc = np.asarray(arc, dtype=float)
    moved = np.r_[True, arc[1:] != arc[:-1]]
    checkpoints = arc[moved]
    # the last timestep at each checkpoint: the one before the next checkpoint's first
    last = np.flatnonzero(moved)[1:] - 1
    return checkpoints, last * float(step)


def lockstep_motion(
    instance: Instance, arcs: Sequence[np.ndarray], step: float
) -> list[Trajectory] | None:
    """The realized lockstep motion of a discrete plan on `instance` (robots on the plan's
    paths, `arcs[k]` robot k's distance along its path at every timestep, `step` seconds per
    timestep, at least every move's length / vmax), or None when some two robots would touch
    (checked exactly, as the verifier does). Trajectories carry their robot's path."""
    trajectories = []
    for robot, arc in zip(instance.robots, arcs, strict=True):
        checkpoints, departures = lockstep_departures(arc, step)
        moves = np.diff(checkpoints) / robot.vmax
        if np.any(moves > step * (1 + 1e-9)):
            raise ValueError(f"{robot.id}: a move takes longer than a timestep of {step} s")
        knots = realize(checkpoints, departures, robot.vmax, robot.vmax / robot.amax)
        trajectories.append(Trajectory(robot.id, knots, robot.path))
    return trajectories if keeps_apart(instance, trajectories) else None


def stretched_step(instance: Instance, step: float) -> float | None:
    """A longer timestep for a plan whose lockstep motion at `step` touches, or None: the
    longest tau (vmax / amax), where that is longer than `step`. A robot that needs longer
    than a timestep to reach its speed lags its ideal motion by more than one timestep, and
    the lags of two robots differ the more (empty-16-16 at 100 agents, scenario 4: closest
    approach 0.71 cell at tau = 1 timestep, 0.62 at 2, 0.35 at 4; at a timestep of tau,
    0.71 again, the motion as much slower)."""
    tau = max(r.vmax / r.amax for r in instance.robots)
    return tau if tau > step * (1 + 1e-9) else None


@dataclass
class Lockstep:
    """A plan's lockstep motion and the timestep it keeps (`stretched`: tau, not the one
    asked for)."""

    trajectories: list[Trajectory]
    step: float
    stretched: bool

    @property
    def actuation_time(self) -> float | None:
        """R_A (`planners.trajectory.actuation_time`: None without robots)."""
        return actuation_time(self.trajectories)


def plan_step(instance: Instance, arcs: Sequence[np.ndarray]) -> float:
    """The shortest timestep every move of the plan fits in: its longest move at its robot's
    vmax (one cell at the slowest vmax on a 4-connected plan; a diagonal takes sqrt(2) x)."""
    return max(
        float(np.diff(arc).max(initial=0.0)) / robot.vmax
        for robot, arc in zip(instance.robots, arcs, strict=True)
    )


def in_lockstep(instance: Instance, arcs: Sequence[np.ndarray]) -> Lockstep | None:
    """The lockstep motion at the plan's own timestep (`plan_step`), else at `stretched_step`
    where that is longer; None if two robots touch at every timestep tried."""
    step = plan_step(instance, arcs)
    motion = lockstep_motion(instance, arcs, step)
    if motion is not None:
        return Lockstep(motion, step, stretched=False)
    longer = stretched_step(instance, step)
    motion = None if longer is None else lockstep_motion(instance, arcs, longer)
    return None if motion is None else Lockstep(motion, longer, stretched=True)

"""`synchronized`: every robot departs at t = 0 and arrives at the same time T, no waits.

This is how Skybrush-style synchronised transitions move (the peer method of issue 16, a
baseline): T is the slowest robot's minimum rest-to-rest time (`Instance.static_bound()`), and
robot i follows its own time-optimal rest-to-rest profile s_i* (accelerate at amax, cruise at
vmax if the path is long enough, brake at amax; duration tau_i = `Robot.min_travel_time()`)
stretched in time to T:

    s_i(t) = s_i*(t k_i),   k_i = tau_i / T <= 1,

so its speed is k_i v* <= vmax and its acceleration k_i^2 a* <= amax: the limits hold. The profile
runs along the whole polyline (like the realizer's, the speed does not drop at path vertices;
the verifier checks speed and acceleration along the path). Stretching a piecewise-constant-
acceleration profile linearly in time keeps it one, so the knots are the scaled knots of s_i*.

The plan is *not* collision-free in general (a head-on swap collides; a synchronised crossing of
formations with spacing D only keeps D / sqrt(2)): the planner does not look at other robots at
all. It still returns its plan, with status `feasible` and termination `converged`: `feasible` is
the only status of a plan that claims no optimality (`Status.has_plan`, so the harness and
`stsf solve` verify it; an unsafe plan becomes an invalid row there, and its
`min_separation` says how close the robots came). If the plan is valid it is optimal (R_A = T
= the static bound, which `lower_bound` reports, so its gap is 0), but proving that would need
the verifier inside R_C, which the method itself does not run either.

R_C: the planner needs neither the conflict model nor the timing model, so `plan` does not build
them (`Planner.plan` would, inside R_C, for nothing: seconds at thousands of robots); R_C is the
time to write the profiles, measured with the same `Clock`. `solve(problem, clock)` gives the
same plan from an already built `Problem`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..planners.base import Clock, Planner, PlanResult, Solution, Status, Termination, new_clock
from ..planners.instance import Instance, Robot
from ..planners.problem import Problem
from ..planners.trajectory import Trajectory

# A cruise phase shorter than this (s) is dropped: near-duplicate knot times turn rounding
# noise into huge apparent accelerations (DESIGN §6).
MIN_KNOT_GAP = 1e-9


def rest_to_rest_knots(robot: Robot, duration: float | None = None) -> np.ndarray:
    """Knots [t, d, v] of the robot's time-optimal rest-to-rest profile along its path,
    stretched in time to `duration` (>= `robot.min_travel_time()`; None: not stretched)."""
    length, vmax, amax = robot.length, robot.vmax, robot.amax
    tau = robot.min_travel_time()
    if duration is not None and duration < tau * (1.0 - 1e-12):
        raise ValueError(
            f"robot {robot.id!r}: duration {duration!r} is below its minimum time {tau!r}"
        )
    end = tau if duration is None else max(duration, tau)
    stretch = end / tau
    if length >= vmax * vmax / amax:  # trapezoid: same case split as rest_to_rest_time
        ramp = vmax / amax
        cruise = length / vmax - ramp
        brake_at = length - 0.5 * vmax * ramp
        knots = [[0.0, 0.0, 0.0], [ramp, 0.5 * vmax * ramp, vmax]]
        if cruise > MIN_KNOT_GAP:
            knots.append([ramp + cruise, brake_at, vmax])
        knots.append([tau, length, 0.0])
    else:  # triangle: the peak speed sqrt(L amax) < vmax is reached half-way
        knots = [
            [0.0, 0.0, 0.0],
            [0.5 * tau, 0.5 * length, np.sqrt(length * amax)],
            [tau, length, 0.0],
        ]
    out = np.array(knots)
    out[:, 0] *= stretch
    out[:, 2] /= stretch
    out[-1] = [end, length, 0.0]  # exactly at rest at the goal at T
    return out


def synchronized_plan(instance: Instance) -> PlanResult:
    """The synchronized plan of `instance` (see the module docstring); R_C is not set."""
    arrival = instance.static_bound()
    trajectories = [
        Trajectory(robot.id, rest_to_rest_knots(robot, arrival)) for robot in instance.robots
    ]
    return PlanResult(
        Status.FEASIBLE,
        Termination.CONVERGED,
        trajectories=trajectories,
        lower_bound=arrival,
        stats={"arrival": arrival},
    )


def common_time_plan(instance: Instance) -> PlanResult:
    """Every robot at the same fraction beta(t) of its path at every instant, so that all depart
    at 0 and arrive together at T_beta (CAPT's synchronised motion: Turpin, Michael and Kumar,
    "CAPT: Concurrent assignment and planning of trajectories for multiple robots", IJRR 2014).
    With straight paths and the assignment of least total squared distance, such a motion keeps
    every two robots at least min(start spacing, goal spacing) / sqrt(2) apart, so formations
    spaced sqrt(2) x the safety distance never touch; `synchronized_plan` stretches each robot's
    own profile instead (its fractions differ) and has no such guarantee. beta is the rest-to-rest
    profile of a unit path with speed min_i vmax_i / L_i and acceleration min_i amax_i / L_i, the
    fastest that every robot can follow; T_beta >= the static bound, equal when one robot sets
    both minima. R_C is not set."""
    lengths = np.array([robot.length for robot in instance.robots])
    unit = Robot(
        "beta",
        1.0,
        float(np.min([robot.vmax for robot in instance.robots] / lengths)),
        float(np.min([robot.amax for robot in instance.robots] / lengths)),
        np.array([[0.0, 0.0], [1.0, 0.0]]),
    )
    beta = rest_to_rest_knots(unit)
    trajectories = []
    for robot in instance.robots:
        knots = np.column_stack([beta[:, 0], beta[:, 1:] * robot.length])
        knots[-1, 1] = robot.length  # exactly at the goal (L x 1.0 may round)
        trajectories.append(Trajectory(robot.id, knots))
    arrival = float(beta[-1, 0])
    return PlanResult(
        Status.FEASIBLE,
        Termination.CONVERGED,
        trajectories=trajectories,
        lower_bound=instance.static_bound(),
        stats={"arrival": arrival},
    )


class SynchronizedPlanner(Planner):
    """Every robot departs at 0 and arrives at T = the static bound, its own rest-to-rest profile
    stretched to T, no waits (Skybrush-style synchronised transitions; not collision-free)."""

    name = "synchronized"
    requires = ()
    exact = False
    accepts_hint = False
    stop_rules = ()
    # Its plans may collide (the only such built-in planner): whatever records references of
    # valid plans (`stsf baseline --refresh` of every installed planner) has to leave it out.
    collision_free = False

    def plan(
        self, instance: Instance, hint: Solution | Sequence[Trajectory] | None = None
    ) -> PlanResult:
        """The plan of `instance`, without building the conflict and timing models it does not
        use (the module docstring says why); `hint` is ignored, like every planner that does not
        accept one."""
        clock = new_clock(self.clock, self.time_limit)
        result = synchronized_plan(instance)
        result.computation_time = clock.elapsed()
        return result

    def solve(self, problem: Problem, clock: Clock) -> PlanResult:
        return synchronized_plan(problem.instance)

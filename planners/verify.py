"""The verifier (DESIGN §11): independent of the conflict model and of every planner.

It checks that every path keeps its robot's radius from every obstacle (robots stay on their
paths, so this static check is exact), the kinematics of every trajectory and that no two
robots ever come closer than r_i + r_j - tol in *continuous* time.

Which robots can come close, and when: the space-time broad phase (`proximity.box_pairs`).
Each robot's motion is cut into pieces (a rest, or a stretch of at most `PIECE_REACHES` of the
largest reach along its path, ending at its events), each with its time interval and the box
of where the robot is then; a robot parked at its goal is a piece until the last arrival. Two
pieces of different robots whose boxes, grown by FIRST_REACH radii plus half the tolerance,
overlap in space during overlapping time give a window (the pair and the common time); no two
robots are ever within FIRST_REACH (r_i + r_j) + tol of each other outside a window.

Inside a window both robots move, between two events of either (a knot, the first time it
passes a path vertex), with constant acceleration along one segment each, so the squared
distance is a quartic in time, minimised on each piece in closed form (the critical points of
its derivative, then bisection on the monotone pieces): a collision is a piece whose minimum
is below r_i + r_j - tol (reported at that minimum, the first such piece of each pair). The
minimum separation (`VerificationReport.min_separation`) is the smallest distance two robots
reach, as a fraction of their safety distance r_i + r_j, minimised over pairs and time; it is
exact, and when it is above FIRST_REACH (or no window exists), windows of growing reach are
measured until no pair outside them can be closer, so it is the true minimum over all pairs
whenever some two paths come within their safety distance (otherwise nobody goes below 1 and
it is not computed). `pairs_checked` counts those pairs (exact polyline distance,
`proximity.polyline_pairs_within`), all of which the windows cover.

Work and memory grow with the pieces and the windows (pairs close in space *and* time), not
with the pairs whose paths cross; both phases run in chunks of bounded size. Positions,
velocities and accelerations are vectors of the instance's dimension (2-D discs or 3-D
spheres); everything is measured along the last axis.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from .base import Solution
from .geometry import lazy_njit, norm
from .instance import Instance
from .obstacles import clearance_violations
from .proximity import box_pairs, polyline_pairs_within
from .trajectory import Trajectory, actuation_time

DEFAULT_TOL = 1e-6
MAX_ERRORS = 20


@dataclass
class Collision:
    robot_i: str
    robot_j: str
    time: float
    penetration: float  # (r_i + r_j) - distance, > tol


@dataclass
class VerificationReport:
    valid: bool
    errors: list[str] = field(default_factory=list)
    collisions: list[Collision] = field(default_factory=list)
    actuation_time: float | None = None
    # smallest exact |p_i - p_j| - (r_i + r_j) over the windows of the collision check
    min_clearance: float | None = None
    pairs_checked: int = 0  # pairs whose paths come within r_i + r_j + tol
    samples: int = 0  # pieces of motion whose distance was minimised
    # min over robot pairs and time of distance / (r_i + r_j), exact (module docstring). None
    # when no pair's paths come within its safety distance (then no pair ever goes below 1:
    # the value is not computed) or when the trajectories cannot be evaluated.
    min_separation: float | None = None
    closest: tuple[str, str, float] | None = None  # (robot i, robot j, t) of min_separation
    motion_checked: bool = False  # the pairs were checked (every trajectory could be evaluated)

    def separation_text(self) -> str:
        """One line: "min separation 0.7071 of the safety distance (robots 'a' and 'b' at
        t = 5)", or why there is no value."""
        if self.min_separation is None or self.closest is None:
            if self.motion_checked and self.pairs_checked == 0:
                return "min separation > 1 (no two paths come within the safety distance)"
            return "min separation n/a (the trajectories could not be evaluated)"
        i, j, t = self.closest
        return (
            f"min separation {self.min_separation:.4f} of the safety distance "
            f"(robots {i!r} and {j!r} at t = {t:.6g})"
        )

    def summary(self) -> str:
        if self.valid:
            clearance = "n/a" if self.min_clearance is None else f"{self.min_clearance:.6g} m"
            return (
                f"valid: R_A {self.actuation_time:.6g} s, {self.pairs_checked} pairs checked, "
                f"min clearance {clearance}"
            )
        more = len(self.errors) - 1
        return f"invalid: {self.errors[0]}" + (f" (+{more} more)" if more > 0 else "")


def verify(
    instance: Instance,
    solution: Solution | Sequence[Trajectory],
    tol: float = DEFAULT_TOL,
) -> VerificationReport:
    """Check a solution (or a list of trajectories) against an instance."""
    trajectories = solution.trajectories if isinstance(solution, Solution) else list(solution)
    report = VerificationReport(valid=True)
    if isinstance(solution, Solution) and not trajectories:
        report.errors.append(f"the solution holds no plan (status {solution.status.value})")
        report.valid = False
        return report

    by_id = _match_ids(instance, trajectories, report.errors)
    if by_id is None:
        report.valid = False
        return report
    followed = _followed_paths(instance, by_id, tol, report.errors)
    if followed is None:
        report.valid = False
        return report
    instance = followed
    for violation in clearance_violations(
        [r.path for r in instance.robots],
        [r.radius for r in instance.robots],
        instance.obstacles,
        instance.grid,
        limit=MAX_ERRORS,
    ):
        bad = instance.robots[violation.robot]
        report.errors.append(violation.describe(bad.id, bad.radius))
    usable = [
        _check_kinematics(robot, traj.knots, tol, report.errors)
        for robot, traj in zip(instance.robots, by_id, strict=True)
    ]
    for robot, traj, ok in zip(instance.robots, by_id, usable, strict=True):
        if ok and robot.leg_vmax is not None:
            _check_legs(robot, traj.knots, tol, report.errors)
    report.actuation_time = latest = actuation_time(by_id)
    if isinstance(solution, Solution) and solution.actuation_time is not None:
        claimed = solution.actuation_time
        if latest is None or abs(claimed - latest) > tol * max(1.0, latest):
            report.errors.append(
                f"actuation_time {claimed!r} differs from the latest arrival "
                f"{report.actuation_time!r}"
            )
    if all(usable):  # collisions need well-formed knots to evaluate
        _check_motion(instance, by_id, tol, report)
        report.motion_checked = True
    report.valid = not report.errors
    return report


def min_separation(
    instance: Instance,
    trajectories: Sequence[Trajectory],
    tol: float = DEFAULT_TOL,
    below: float | None = None,
) -> float:
    """The exact smallest distance / (r_i + r_j) that a motion reaches over all pairs, inf when
    no two paths come within their safety distance, without the rest of `verify`: at least 1
    means no two robots touch. Trajectories in robot order, along the instance's paths, with
    well-formed knots (what `verify` checks first). With `below`, only whether the minimum is
    below it is asked: the exact minimum where it is, else some value >= `below` (only the
    windows of reach `below` are measured, which hold every instant two robots are closer;
    at `below` = 1, a twentieth of the work at 20,000 drones)."""
    if instance.n < 2:
        return np.inf
    motion = _Motion(instance, list(trajectories))
    if below is not None:
        radii = np.array([r.radius for r in instance.robots])
        events = _robot_events(instance, motion, PIECE_REACHES * 2.0 * float(radii.max()))
        closest = _Closest()
        _scan(events, motion, radii, float(below), tol, closest, False)
        return closest.ratio

    def near() -> bool:
        return next(_near_path_pairs(instance, tol), None) is not None

    return _closest_approach(instance, motion, tol, near, collide=False).ratio


def keeps_apart(instance: Instance, trajectories: Sequence[Trajectory]) -> bool:
    """Whether no two robots ever come closer than r_i + r_j (`min_separation` >= 1, decided
    without the exact minimum): a sampled check first, which finds most collisions at a
    fraction of the cost, then `min_separation` asked only whether it is below 1."""
    if collides_at_samples(instance, trajectories):
        return False
    return min_separation(instance, trajectories, below=1.0) >= 1.0


def collides_at_samples(
    instance: Instance, trajectories: Sequence[Trajectory], samples: int = 64
) -> bool:
    """Whether two robots are closer than r_i + r_j at one of `samples` evenly spaced instants
    from 0 to the last arrival: True proves a collision (`min_separation` < 1), False proves
    nothing. Cheap (a k-d tree per instant) where the exact check is not: 20 ms against 600 ms
    on a 300-agent map import whose robots meet. The positions are computed a few instants at
    a time (memory: about `SAMPLED_POSITIONS` points)."""
    from scipy.spatial import cKDTree

    robots = instance.robots
    if len(robots) < 2:
        return False
    end = actuation_time(trajectories) or 0.0
    times = np.linspace(0.0, end, max(2, int(samples)))
    radii = np.array([r.radius for r in robots])
    motion = _Sampled(instance, trajectories)
    step = max(1, SAMPLED_POSITIONS // len(robots))
    for start in range(0, len(times), step):
        for points in motion.positions_at(times[start : start + step]):
            pairs = cKDTree(points).query_pairs(2.0 * float(radii.max()), output_type="ndarray")
            if len(pairs):
                gap = np.linalg.norm(points[pairs[:, 0]] - points[pairs[:, 1]], axis=1)
                if np.any(gap < radii[pairs].sum(axis=1)):
                    return True
    return False


SAMPLED_POSITIONS = 1_000_000


class _Sampled:
    """Every robot's position at given times, by the arithmetic of `evaluate_distance` and
    `point_at` (equal to them bit for bit), for all robots at once."""

    def __init__(self, instance: Instance, trajectories: Sequence[Trajectory]) -> None:
        self.knots = _Concat([t.knots[:, 0] for t in trajectories])
        kn = np.concatenate([t.knots for t in trajectories])
        self.kt, self.kd, self.kv = kn[:, 0], kn[:, 1], kn[:, 2]
        robots = instance.robots
        self.cum = _Concat([r.cumulative_length for r in robots])
        self.length = np.array([r.length for r in robots])
        self.path = np.concatenate([r.path for r in robots])

    def positions_at(self, times: np.ndarray) -> np.ndarray:
        """(S, n, dim): every robot's position at every time."""
        n = len(self.knots.offset) - 1
        r = np.repeat(np.arange(n), len(times))
        t = np.tile(times, n)
        first, last = self.knots.offset[r], self.knots.offset[r + 1] - 1
        kt, kd, kv = self.kt, self.kd, self.kv
        k = np.clip(self.knots.search(r, t) - 1, first, last)
        nxt = np.minimum(k + 1, last)
        span = kt[nxt] - kt[k]
        acc = np.where(span > 0, (kv[nxt] - kv[k]) / np.where(span > 0, span, 1.0), 0.0)
        dt = np.clip(t - kt[k], 0.0, np.where(nxt > k, span, 0.0))
        d = kd[k] + kv[k] * dt + 0.5 * acc * dt * dt
        d = np.where(t <= kt[first], kd[first], np.where(t >= kt[last], kd[last], d))
        d = np.clip(d, 0.0, self.length[r])
        c0 = self.cum.offset[r]
        seg = np.clip(self.cum.search(r, d) - 1, c0, self.cum.offset[r + 1] - 2)
        cum = self.cum.values
        frac = (d - cum[seg]) / (cum[seg + 1] - cum[seg])
        points = self.path[seg] + frac[:, None] * (self.path[seg + 1] - self.path[seg])
        return points.reshape(n, len(times), -1).transpose(1, 0, 2)


def _positions_at(
    instance: Instance, trajectories: Sequence[Trajectory], times: np.ndarray
) -> np.ndarray:
    """(S, n, dim): every robot's position at every time (`_Sampled`)."""
    return _Sampled(instance, trajectories).positions_at(np.asarray(times, dtype=float))


def _match_ids(instance: Instance, trajectories, errors) -> list[Trajectory] | None:
    by_id: dict[str, Trajectory] = {}
    for t in trajectories:
        if t.id in by_id:
            errors.append(f"robot {t.id!r} has two trajectories")
        by_id[t.id] = t
    missing = [r.id for r in instance.robots if r.id not in by_id]
    extra = sorted(set(by_id) - {r.id for r in instance.robots})
    if missing:
        errors.append(f"no trajectory for robot(s) {', '.join(map(repr, missing[:5]))}")
    if extra:
        errors.append(f"trajectory for unknown robot(s) {', '.join(map(repr, extra[:5]))}")
    if errors:
        return None
    return [by_id[r.id] for r in instance.robots]


def followed_instance(
    instance: Instance, trajectories: Sequence[Trajectory], tol: float = DEFAULT_TOL
) -> Instance:
    """The instance with every robot on the path it follows in `trajectories` (in the
    instance's robot order): a re-routed robot's own path; `InputError` if such a path is not
    allowed (fixed-path instance, wrong start or goal). For drawing and replaying plans."""
    from .instance import InputError

    errors: list[str] = []
    followed = _followed_paths(instance, list(trajectories), tol, errors)
    if followed is None:
        raise InputError(errors[0])
    return followed


def _followed_paths(
    instance: Instance, trajectories: list[Trajectory], tol: float, errors: list[str]
) -> Instance | None:
    """The instance with every robot on the path its trajectory says it follows (a re-routed
    robot's own path), or None if such a path is not allowed: the instance has fixed paths (no
    `grid`), or the path does not join the robot's start to its goal."""
    changed: dict[int, np.ndarray] = {}
    for k, (robot, traj) in enumerate(zip(instance.robots, trajectories, strict=True)):
        if traj.path is None:
            continue
        path = np.asarray(traj.path, dtype=float)
        if path.shape == robot.path.shape and np.allclose(path, robot.path, rtol=0.0, atol=tol):
            continue  # the instance's own path, written out
        if path.ndim != 2 or path.shape[1] != instance.dim:
            errors.append(
                f"robot {robot.id!r}: the solution's path has points of {path.shape[-1]} "
                f"coordinates, the instance is {instance.dim}-D"
            )
            continue
        if not instance.reroutable:
            errors.append(
                f"robot {robot.id!r}: the solution re-routes it, but the instance's paths are "
                "fixed (it has no free-space field 'grid' or 'airspace')"
            )
            continue
        for end, name in ((0, "start"), (-1, "goal")):
            if norm(path[end] - robot.path[end]) > tol:
                errors.append(
                    f"robot {robot.id!r}: its path {'starts' if end == 0 else 'ends'} at "
                    f"{path[end].tolist()}, not at its {name} {robot.path[end].tolist()}"
                )
        keep = np.ones(len(path), dtype=bool)
        keep[1:] = np.any(np.diff(path, axis=0) != 0.0, axis=1)
        changed[k] = path[keep]
    if errors:
        return None
    return instance.with_paths(changed) if changed else instance


def _check_kinematics(robot, knots: np.ndarray, tol: float, errors: list[str]) -> bool:
    """Append kinematic errors; False if the knots cannot even be evaluated."""

    def bad(msg: str) -> None:
        if len(errors) < MAX_ERRORS:
            errors.append(f"robot {robot.id!r}: {msg}")

    t, d, v = knots[:, 0], knots[:, 1], knots[:, 2]
    if np.any(np.abs(knots[0]) > tol):
        bad(f"must start at rest at d = 0 at t = 0, first knot is {knots[0].tolist()}")
    if len(knots) < 2:
        bad("needs at least two knots")
        return False
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.argmax(dt <= 0))
        bad(f"knot times must increase strictly (knot {k + 1} at t = {t[k + 1]!r})")
        return False
    if np.any(v < -tol) or np.any(v > robot.vmax + tol):
        k = int(np.argmax((v < -tol) | (v > robot.vmax + tol)))
        bad(f"speed {v[k]!r} at t = {t[k]!r} outside [0, vmax = {robot.vmax!r}]")
    dv = np.abs(np.diff(v))
    if np.any(dv > robot.amax * dt + tol):
        k = int(np.argmax(dv - robot.amax * dt))
        bad(f"acceleration {dv[k] / dt[k]!r} after t = {t[k]!r} exceeds amax = {robot.amax!r}")
    gap = np.abs(np.diff(d) - 0.5 * (v[1:] + v[:-1]) * dt)
    if np.any(gap > tol):
        k = int(np.argmax(gap))
        bad(f"knots inconsistent after t = {t[k]!r}: d jumps by {gap[k]!r} m")
    if np.any(np.diff(d) < -tol):
        bad("moves backwards")
    if abs(v[-1]) > tol:
        bad(f"does not end at rest (v = {v[-1]!r})")
    if abs(d[-1] - robot.length) > tol:
        bad(f"ends at d = {d[-1]!r}, the path length is {robot.length!r}")
    return True


def _check_legs(robot, knots: np.ndarray, tol: float, errors: list[str]) -> None:
    """A leg-by-leg robot (`Robot.leg_vmax`, DESIGN §15): at rest at every vertex of its path
    and on each leg within that leg's speed limit. Exact: the speed is linear in time between
    knots and d is monotone, so on every piece of a knot interval that stays on one leg the
    speed is largest at the piece's ends, which are knots or vertex crossings; the speed at
    the first instant d reaches a vertex c of interval k is sqrt(v_k^2 + 2 a_k (c - d_k))."""

    def bad(msg: str) -> None:
        if len(errors) < MAX_ERRORS:
            errors.append(f"robot {robot.id!r}: {msg}")

    t, d, v = knots[:, 0], knots[:, 1], knots[:, 2]
    cum, limits = robot.cumulative_length, robot.leg_vmax
    vertices = cum[1:-1]
    rest = tol + np.sqrt(2.0 * robot.amax * tol)  # a position tolerance, as a speed
    k = np.searchsorted(d, vertices, side="left") - 1  # the interval in which d reaches c
    crossing = (k >= 0) & (k < len(d) - 1)
    kk = np.clip(k, 0, len(d) - 2)
    acc = (v[kk + 1] - v[kk]) / (t[kk + 1] - t[kk])
    speed = np.sqrt(np.maximum(v[kk] ** 2 + 2.0 * acc * (vertices - d[kk]), 0.0))
    speed = np.where(crossing, speed, 0.0)
    if np.any(speed > rest):
        c = int(np.argmax(speed))
        bad(f"passes vertex {c + 1} of its path at speed {speed[c]!r}: a leg ends at rest")
    leg = np.clip(np.searchsorted(cum, d, side="right") - 1, 0, len(limits) - 1)
    limit = limits[leg]
    at_vertex = np.abs(d[:, None] - vertices[None, :]).min(axis=1, initial=np.inf) <= tol
    before = np.clip(np.searchsorted(cum, d, side="left") - 1, 0, len(limits) - 1)
    limit = np.where(at_vertex, np.minimum(limit, limits[before]), limit)
    over = v > limit + tol
    if np.any(over):
        i = int(np.argmax(over))
        bad(
            f"speed {v[i]!r} at t = {t[i]!r} above the limit {limit[i]!r} of leg {leg[i] + 1} "
            "of its path"
        )


# ----------------------------------------------------------------------------- motion


class _Concat:
    """Per-robot sorted arrays concatenated, with exact vectorized interval lookup."""

    def __init__(self, arrays: Sequence[np.ndarray]) -> None:
        sizes = np.array([len(a) for a in arrays], dtype=np.int64)
        self._index(np.concatenate(arrays), np.concatenate([[0], np.cumsum(sizes)]))

    @classmethod
    def of_sorted(cls, values: np.ndarray, owner: np.ndarray, n: int) -> _Concat:
        """From one array sorted by (owner, value), owners 0..n-1 (every one present)."""
        out = cls.__new__(cls)
        out._index(values, np.searchsorted(owner, np.arange(n + 1)))
        return out

    def _index(self, values: np.ndarray, offset: np.ndarray) -> None:
        self.values, self.offset = values, offset
        owner = np.repeat(np.arange(len(offset) - 1), np.diff(offset))
        self.scale = 2.0 * (np.max(np.abs(values)) + 1.0)
        self.keys = values + owner * self.scale

    def search(
        self, r: np.ndarray, x: np.ndarray, side: Literal["left", "right"] = "right"
    ) -> np.ndarray:
        """Global index of the first value of robot r above x (`side` "right") or at or above
        x ("left"): offset[r + 1] when there is none."""
        lo, hi = self.offset[r], self.offset[r + 1]
        k = np.clip(np.searchsorted(self.keys, x + r * self.scale, side=side), lo, hi)
        last = len(self.values) - 1
        while True:  # the combined key rounds; fix up exactly against the robot's own values
            before = self.values[np.maximum(k - 1, 0)]
            at = self.values[np.minimum(k, last)]
            if side == "right":
                down, up = (k > lo) & (before > x), (k < hi) & (at <= x)
            else:
                down, up = (k > lo) & (before >= x), (k < hi) & (at < x)
            if not (down.any() or up.any()):
                return k
            k = k - down + up

    def locate(self, r: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Global index k of robot r's interval holding x (values[k] <= x < values[k+1]),
        clipped to the robot's first and last intervals."""
        return np.clip(self.search(r, x) - 1, self.offset[r], self.offset[r + 1] - 2)


@dataclass
class _State:
    """Where robots are at time t, and how they move until their next event."""

    pos: np.ndarray  # (P, dim)
    d: np.ndarray
    vel: np.ndarray  # (P, dim): speed times the segment direction
    acc: np.ndarray  # (P, dim)


class _Motion:
    """Vectorized state and inverse distance of any robot at any time."""

    def __init__(self, instance: Instance, trajectories: list[Trajectory]) -> None:
        self.times = _Concat([t.knots[:, 0] for t in trajectories])
        self.dists = _Concat([t.knots[:, 1] for t in trajectories])
        kn = np.concatenate([t.knots for t in trajectories])
        self.kt, self.kd, self.kv = (np.ascontiguousarray(kn[:, c]) for c in range(3))
        span = np.diff(self.kt)
        # acceleration of interval k (meaningless across robot boundaries, never used there)
        self.ka = np.append(np.diff(self.kv) / np.where(span > 0, span, 1.0), 0.0)
        self.last = self.times.offset[1:] - 1
        self.paths = _Concat([r.cumulative_length for r in instance.robots])
        pts = np.concatenate([r.path for r in instance.robots])
        self.points = pts
        seg = np.diff(pts, axis=0)
        self.unit = seg / np.maximum(norm(seg), 1e-300)[:, None]

    def state(self, r: np.ndarray, t: np.ndarray) -> _State:
        return self.state_on(r, self.times.locate(r, t), t)

    def state_on(
        self, r: np.ndarray, k: np.ndarray, t: np.ndarray, seg: np.ndarray | None = None
    ) -> _State:
        """`state` of robots r at t in their knot intervals k (`_Concat.locate`) and, where
        known, on their path segments `seg`."""
        parked = t >= self.kt[self.last[r]]
        dt = np.clip(t - self.kt[k], 0.0, self.kt[k + 1] - self.kt[k])
        v = np.where(parked, 0.0, self.kv[k] + self.ka[k] * dt)
        a = np.where(parked, 0.0, self.ka[k])
        d = np.where(
            parked, self.kd[self.last[r]], self.kd[k] + self.kv[k] * dt + 0.5 * self.ka[k] * dt * dt
        )
        s = self.paths.locate(r, d) if seg is None else seg
        c = self.paths.values
        frac = np.clip((d - c[s]) / (c[s + 1] - c[s]), 0.0, 1.0)
        pos = self.points[s] + frac[:, None] * (self.points[s + 1] - self.points[s])
        u = self.unit[s]
        return _State(pos, d, v[:, None] * u, a[:, None] * u)

    def time_to_travel(self, r: np.ndarray, t: np.ndarray, d: np.ndarray, budget: np.ndarray):
        """First time after t at which robot r has gone further than d + budget (inf if never)."""
        target = d + budget
        k = self.dists.locate(r, target)  # kd[k] <= target < kd[k + 1]
        tau = _time_to_cover(np.maximum(target - self.kd[k], 0.0), self.kv[k], self.ka[k])
        when = self.kt[k] + np.minimum(tau, self.kt[k + 1] - self.kt[k])
        never = target >= self.kd[self.last[r]]
        return np.where(never, np.inf, np.maximum(when, t))


def _time_to_cover(dist: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Smallest tau >= 0 with v tau + a tau^2 / 2 = dist (inf if never), stable form."""
    root = np.sqrt(np.maximum(v * v + 2.0 * a * dist, 0.0))
    denom = v + root
    ok = (denom > 0) & (v * v + 2.0 * a * dist >= 0)
    return np.where(ok, 2.0 * dist / np.where(ok, denom, 1.0), np.inf)


@dataclass
class _Events:
    """`_robot_events`: per robot the sorted times at which its motion changes form or at
    which it has travelled another stretch; and the broad phase's pieces of motion."""

    times: _Concat
    owner_of: np.ndarray  # per event: its robot
    knot: np.ndarray  # per event: the knot interval and path segment of the motion after it
    seg: np.ndarray
    # pieces of motion in robot order: robot, time interval, its events (first to last, both
    # included), and a box holding the robot then
    owner: np.ndarray
    t0: np.ndarray
    t1: np.ndarray
    first: np.ndarray
    last: np.ndarray
    lo: np.ndarray  # (pieces, 3): x, y, z (z = 0 in the plane)
    hi: np.ndarray

    def boxes(self, grow: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The pieces' space-time boxes (x, y, z, t) with each robot's box grown by grow[r]."""
        g = grow[self.owner][:, None]
        lo = np.column_stack([self.lo - g, self.t0])
        hi = np.column_stack([self.hi + g, self.t1])
        return lo, hi


def _robot_events(instance: Instance, motion: _Motion, spacing: float) -> _Events:
    """Every robot's events: its knots, the first time it passes each interior vertex of its
    path, and the first time it passes each multiple of `spacing` metres along it."""
    n = instance.n
    robots = instance.robots
    inner = [r.cumulative_length[1:-1] for r in robots]
    marks = [np.arange(1, int(r.length // spacing) + 1) * spacing for r in robots]
    owner = np.repeat(np.arange(n), [len(x) + len(m) for x, m in zip(inner, marks, strict=True)])
    along = np.concatenate([np.concatenate([x, m]) for x, m in zip(inner, marks, strict=True)])
    is_mark = np.concatenate(
        [
            np.r_[np.zeros(len(x), bool), np.ones(len(m), bool)]
            for x, m in zip(inner, marks, strict=True)
        ]
    )
    passed = motion.time_to_travel(owner, np.zeros(len(along)), np.zeros(len(along)), along)
    knot_owner = np.repeat(np.arange(n), np.diff(motion.times.offset))
    t = np.concatenate([motion.kt, passed])
    r = np.concatenate([knot_owner, owner])
    cut = np.concatenate([np.zeros(len(motion.kt), bool), is_mark])
    keep = np.isfinite(t)
    t, r, cut = t[keep], r[keep], cut[keep]
    order = np.lexsort((t, r))
    t, r, cut = t[order], r[order], cut[order]
    first = np.r_[True, (r[1:] != r[:-1]) | (t[1:] != t[:-1])]
    cut = np.logical_or.reduceat(cut, np.flatnonzero(first))
    t, r = t[first], r[first]
    state = motion.state(r, t)
    # the motion after each event, read in the middle of the interval to the next one
    after = np.r_[t[1:], t[-1]]
    after = np.where(np.r_[r[1:] == r[:-1], False], 0.5 * (t + after), t)
    knot = motion.times.locate(r, after)
    seg = motion.paths.locate(r, motion.state_on(r, knot, after).d)
    end = max(float(motion.kt[motion.last].max()), 0.0)
    times = _Concat.of_sorted(t, r, n)
    return _Events(times, r, knot, seg, *_pieces(r, t, state, cut, end))


def _pieces(r: np.ndarray, t: np.ndarray, state: _State, cut: np.ndarray, end: float):
    """(owner, t0, t1, first, last, lo, hi) of the broad phase's pieces: runs of events of one robot,
    broken at every distance mark (`cut`) and where the robot stops or starts moving, so that a
    piece moves a bounded distance or rests; then each robot parked at its goal until `end`.
    A piece's box is the box of its events' positions: between two events a robot moves along
    one segment."""
    pos = state.pos if state.pos.shape[1] == 3 else np.pad(state.pos, ((0, 0), (0, 1)))
    last = np.r_[r[1:] != r[:-1], True]  # a robot's last event: its arrival
    rest = np.r_[state.d[1:] == state.d[:-1], False] & ~last  # the piece after the event rests
    first = np.r_[True, last[:-1]]
    head = np.flatnonzero((first | cut | (rest != np.r_[False, rest[:-1]])) & ~last)
    stop = np.r_[head[1:], len(t)]  # the next piece's first event, or the arrival
    stop = np.where(last[stop - 1], stop - 1, stop)
    lo = np.minimum(np.minimum.reduceat(pos, head), pos[stop])
    hi = np.maximum(np.maximum.reduceat(pos, head), pos[stop])
    arrival = np.flatnonzero(last)
    parked = arrival[t[arrival] < end]
    owner = np.r_[r[head], r[parked]]
    order = np.argsort(owner, kind="stable")
    t0 = np.r_[t[head], t[parked]][order]
    t1 = np.r_[t[stop], np.full(len(parked), end)][order]
    first, final = np.r_[head, parked][order], np.r_[stop, parked][order]
    lo, hi = np.r_[lo, pos[parked]][order], np.r_[hi, pos[parked]][order]
    return owner[order], t0, t1, first, final, lo, hi


# ----------------------------------------------------------------------------- windows

PIECE_REACHES = 4.0  # a broad-phase piece travels at most this many of the largest reaches
# The first windows reach this many safety distances: planned robots often pass between 1 and
# 1.5 apart (1/sqrt(2) cell at a corner, at r = 0.3 and 1 m cells: 1.18), and a minimum found
# within the reach of the windows needs no second pass.
FIRST_REACH = 1.5


@dataclass
class _Closest:
    """What the measured windows showed: the smallest distance over reach and where (robots,
    time), the smallest clearance and the first collision of each pair (up to `MAX_ERRORS`
    pairs) in the collision check's windows, and how many pieces were minimised."""

    ratio: float = np.inf
    pair: tuple[int, int] | None = None
    at: float = 0.0
    clearance: float = np.inf
    hits: dict[tuple[int, int], tuple[float, float]] = field(default_factory=dict)
    pieces: int = 0

    def add_hits(self, a: np.ndarray, b: np.ndarray, t: np.ndarray, depth: np.ndarray) -> None:
        """Keep each pair's earliest collision (time, penetration)."""
        for k in np.argsort(t, kind="stable"):
            key = (int(a[k]), int(b[k]))
            if key in self.hits and self.hits[key][0] <= t[k]:
                continue
            if key in self.hits or len(self.hits) < MAX_ERRORS:
                self.hits[key] = (float(t[k]), float(depth[k]))


def _check_motion(
    instance: Instance, trajectories: list[Trajectory], tol: float, report: VerificationReport
) -> None:
    """Collisions, clearance and the exact minimum separation of the motion, into `report`
    (module docstring); nothing to measure when no two paths come within their reach."""
    report.pairs_checked = sum(len(a) for a, _ in _near_path_pairs(instance, tol))
    if report.pairs_checked == 0:
        return
    motion = _Motion(instance, trajectories)
    closest = _closest_approach(instance, motion, tol, lambda: True, collide=True)
    robots = instance.robots
    radii = np.array([r.radius for r in robots])
    report.samples = closest.pieces
    report.min_clearance = closest.clearance if np.isfinite(closest.clearance) else None
    for (i, j), (t, depth) in sorted(closest.hits.items(), key=lambda hit: hit[1][0]):
        if len(report.errors) >= MAX_ERRORS:
            break
        reach = radii[i] + radii[j]
        report.collisions.append(Collision(robots[i].id, robots[j].id, t, depth))
        report.errors.append(
            f"robots {robots[i].id!r} and {robots[j].id!r} collide at t = {t:.9g} "
            f"(distance {reach - depth:.9g} < {reach:.9g})"
        )
    if closest.pair is not None:
        i, j = closest.pair
        report.min_separation = closest.ratio
        report.closest = (robots[i].id, robots[j].id, closest.at)


def _near_path_pairs(instance: Instance, tol: float) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Chunks of the robot pairs whose paths come within r_i + r_j + tol."""
    radii = np.array([r.radius for r in instance.robots])
    return polyline_pairs_within([r.path for r in instance.robots], radii + 0.5 * tol)


def _closest_approach(
    instance: Instance, motion: _Motion, tol: float, near: Callable[[], bool], collide: bool
) -> _Closest:
    """The windows of the collision check measured (module docstring), with the collisions when
    `collide`; then, when the smallest distance there is above the reach and `near()` (some
    two paths come within their reach), the windows of growing reach until the minimum over
    all pairs is certain."""
    radii = np.array([r.radius for r in instance.robots])
    events = _robot_events(instance, motion, PIECE_REACHES * 2.0 * float(radii.max()))
    closest = _Closest()
    scale = FIRST_REACH
    _scan(events, motion, radii, scale, tol, closest, collide)
    if closest.ratio < 1.0:  # robots touch: their paths come within the reach
        return closest
    if not near():  # then the value is inf whatever the windows saw (module docstring)
        closest.ratio, closest.pair = np.inf, None
        return closest
    if closest.ratio <= scale:
        return closest
    while closest.pair is None:  # nobody within the reach: widen until some pair is seen
        scale *= 2.0
        _scan(events, motion, radii, scale, tol, closest, False)
    if closest.ratio > scale:
        # A pair whose windows were not measured can come closer than `ratio` only within
        # `ratio` reaches of each other: measure those windows too.
        _scan(events, motion, radii, closest.ratio, tol, closest, False)
    return closest


def _scan(
    events: _Events,
    motion: _Motion,
    radii: np.ndarray,
    scale: float,
    tol: float,
    closest: _Closest,
    collide: bool,
) -> None:
    """Measure every window in which two robots' boxes, grown by `scale` radii and half the
    tolerance, overlap: every time at which they are within scale (r_i + r_j) + tol."""
    lo, hi = events.boxes(scale * radii + 0.5 * tol)
    slack = 1e-9 * (1.0 + max(float(np.abs(lo[:, :3]).max()), float(np.abs(hi[:, :3]).max())))
    lo[:, :3] -= slack
    hi[:, :3] += slack
    for p, q in box_pairs(lo, hi, events.owner):
        w0 = np.maximum(events.t0[p], events.t0[q])
        w1 = np.minimum(events.t1[p], events.t1[q])
        keep = w1 > w0  # an instant alone is also inside a window of positive length
        _measure(events, motion, radii, p[keep], q[keep], w0[keep], w1[keep], tol, closest, collide)


def _measure(
    events: _Events,
    motion: _Motion,
    radii: np.ndarray,
    p: np.ndarray,
    q: np.ndarray,
    w0: np.ndarray,
    w1: np.ndarray,
    tol: float,
    closest: _Closest,
    collide: bool,
) -> None:
    """Measure the windows [w0, w1] of the pieces p and q (of two robots), compiled
    (`_window_minima`): a window is cut at every event of either robot inside it; on each
    piece both move along one segment with constant acceleration, so the relative position
    is the quadratic rel + vel s + acc s^2 around the piece's midpoint (the state is read
    there, away from rounding at the events), and the smallest norm is found in closed form
    (the critical points of the cubic half-derivative of its square, then bisection on its
    monotone pieces: never below the true minimum, equal to it up to the bisection's
    resolution, the piece's length / 2^60). Only where it can matter: a piece whose distance
    at the midpoint minus what the motion can close in half the piece stays above the best
    found so far (and, with `collide`, above the reach minus the tolerance) is not minimised."""
    if not len(p):
        return
    found, where, hit_t, hit_depth = _window_minima(
        p, q, w0, w1, events.first, events.last, events.times.values, events.knot, events.seg,
        events.owner_of, motion.kt, motion.kd, motion.kv, motion.ka, motion.last,
        motion.paths.values, motion.points, motion.unit, radii, tol, collide, closest.ratio,
        closest.clearance,
    )  # fmt: skip
    a, b = events.owner[p], events.owner[q]
    closest.pieces += int(found[3])
    if where[0] >= 0:
        k = int(where[0])
        closest.ratio, closest.pair, closest.at = float(found[0]), (int(a[k]), int(b[k])), found[1]
    if collide:
        closest.clearance = float(found[2])
        hit = np.flatnonzero(hit_depth > 0)
        if len(hit):
            closest.add_hits(a[hit], b[hit], hit_t[hit], hit_depth[hit])


@lazy_njit(
    "Tuple((float64[::1], int64[::1], float64[::1], float64[::1]))(int64[::1], int64[::1], "
    "float64[::1], float64[::1], int64[::1], int64[::1], float64[::1], int64[::1], int64[::1], "
    "int64[::1], float64[::1], float64[::1], float64[::1], float64[::1], int64[::1], "
    "float64[::1], float64[:, ::1], float64[:, ::1], float64[::1], float64, boolean, "
    "float64, float64)"
)
def _window_minima(
    p,
    q,
    w0,
    w1,
    first,
    last,
    times,
    knot,
    seg,
    owner,
    kt,
    kd,
    kv,
    ka,
    final,
    cum,
    pts,
    unit,
    radii,
    tol,
    collide,
    best,
    clear,
):  # pragma: no cover - compiled
    """Plain-Python body of the kernel (numba compiles it; see `_measure`). Per window k: the
    pieces between consecutive events of either robot, each minimised as `_measure`
    says. Returns ([ratio, t, clearance, pieces], [window of the ratio], and per window the
    time and depth of its first collision (depth 0: none))."""
    dim = pts.shape[1]
    hit_t = np.zeros(len(p))
    hit_depth = np.zeros(len(p))
    where = np.full(1, -1, dtype=np.int64)
    at_best = 0.0
    pieces = 0
    state = np.empty((2, 3, dim))  # robot a, b: position, velocity, acceleration

    def read(r, e, t, out):
        """The position, velocity and acceleration of robot r at t (after its event e)."""
        k, s = knot[e], seg[e]
        if t >= kt[final[r]]:
            v, a, d = 0.0, 0.0, kd[final[r]]
        else:
            dt = min(max(t - kt[k], 0.0), kt[k + 1] - kt[k])
            v, a = kv[k] + ka[k] * dt, ka[k]
            d = kd[k] + kv[k] * dt + 0.5 * ka[k] * dt * dt
        length = cum[s + 1] - cum[s]
        frac = min(max((d - cum[s]) / length, 0.0), 1.0) if length > 0 else 0.0
        for c in range(dim):
            out[0, c] = pts[s, c] + frac * (pts[s + 1, c] - pts[s, c])
            out[1, c] = v * unit[s, c]
            out[2, c] = a * unit[s, c]

    def distance(rel, vel, acc, s):
        total = 0.0
        for c in range(dim):
            x = rel[c] + vel[c] * s + acc[c] * s * s
            total += x * x
        return np.sqrt(total)

    rel = np.empty(dim)
    vel = np.empty(dim)
    acc = np.empty(dim)
    ends = np.empty(4)
    for w in range(len(p)):
        a, b = owner[first[p[w]]], owner[first[q[w]]]
        reach = radii[a] + radii[b]
        ia, ib = first[p[w]], first[q[w]]
        while ia < last[p[w]] and times[ia + 1] <= w0[w]:
            ia += 1
        while ib < last[q[w]] and times[ib + 1] <= w0[w]:
            ib += 1
        now = w0[w]
        while now < w1[w]:
            next_a = times[ia + 1] if ia < last[p[w]] else np.inf
            next_b = times[ib + 1] if ib < last[q[w]] else np.inf
            then = min(next_a, next_b, w1[w])
            if then > now:
                mid, half = 0.5 * (now + then), 0.5 * (then - now)
                read(a, ia, mid, state[0])
                read(b, ib, mid, state[1])
                at_mid = speed = change = big = 0.0
                for c in range(dim):
                    rel[c] = state[0, 0, c] - state[1, 0, c]
                    vel[c] = state[0, 1, c] - state[1, 1, c]
                    acc[c] = 0.5 * (state[0, 2, c] - state[1, 2, c])
                    at_mid += rel[c] * rel[c]
                    speed += vel[c] * vel[c]
                    change += acc[c] * acc[c]
                    big = max(big, abs(state[0, 0, c]) + abs(state[1, 0, c]))
                at_mid = np.sqrt(at_mid)
                if at_mid / reach < best:
                    best, where[0], at_best = at_mid / reach, w, mid
                clear = min(clear, at_mid - reach)
                lower = at_mid - np.sqrt(speed) * half - np.sqrt(change) * half * half
                lower -= 1e-9 * (1.0 + big)
                need = lower / reach <= best
                if collide:
                    need = need or lower - reach <= clear or lower < reach - tol
                if need:
                    pieces += 1
                    # the quartic |rel + vel s + acc s^2|^2 on [-half, half]: half its
                    # derivative is g(s) = c3 s^3 + c2 s^2 + c1 s + c0
                    c3 = c2 = c1 = c0 = 0.0
                    for c in range(dim):
                        c3 += 2.0 * acc[c] * acc[c]
                        c2 += 3.0 * vel[c] * acc[c]
                        c1 += vel[c] * vel[c] + 2.0 * rel[c] * acc[c]
                        c0 += rel[c] * vel[c]
                    qa, qb, qc = 3.0 * c3, 2.0 * c2, c1
                    disc = qb * qb - 4.0 * qa * qc
                    r1 = r2 = -half
                    if disc >= 0.0:
                        root = -0.5 * (qb + math.copysign(math.sqrt(disc), qb))
                        if qa != 0.0 and math.isfinite(root / qa):
                            r1 = root / qa
                        if root != 0.0 and math.isfinite(qc / root):
                            r2 = qc / root
                    r1, r2 = min(max(r1, -half), half), min(max(r2, -half), half)
                    ends[0], ends[1], ends[2], ends[3] = -half, min(r1, r2), max(r1, r2), half
                    s_best, d_best = -half, distance(rel, vel, acc, -half)
                    for j in range(1, 4):
                        dist = distance(rel, vel, acc, ends[j])
                        if dist < d_best:
                            s_best, d_best = ends[j], dist
                    for j in range(3):
                        down, up = ends[j], ends[j + 1]
                        if not (((c3 * down + c2) * down + c1) * down + c0 < 0.0):
                            continue
                        if not (((c3 * up + c2) * up + c1) * up + c0 > 0.0):
                            continue
                        for _ in range(60):
                            s = 0.5 * (down + up)
                            if ((c3 * s + c2) * s + c1) * s + c0 > 0.0:
                                up = s
                            else:
                                down = s
                        s = 0.5 * (down + up)
                        dist = distance(rel, vel, acc, s)
                        if dist < d_best:
                            s_best, d_best = s, dist
                    if d_best / reach < best:
                        best, where[0], at_best = d_best / reach, w, mid + s_best
                    clear = min(clear, d_best - reach)
                    if collide and d_best - reach < -tol and hit_depth[w] == 0.0:
                        hit_t[w], hit_depth[w] = mid + s_best, reach - d_best
            now = then
            if next_a == then:
                ia += 1
            if next_b == then:
                ib += 1
    found = np.array([best, at_best, clear, float(pieces)])
    return found, where, hit_t, hit_depth

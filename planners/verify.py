"""The verifier (DESIGN §11): independent of the conflict model and of every planner.

It checks that every path keeps its robot's radius from every obstacle (robots stay on their
paths, so this static check is exact), the kinematics of every trajectory and, for every pair whose paths come within
r_i + r_j, that the robots never come closer than r_i + r_j in *continuous* time. The clearance
f(t) = |p_i(t) - p_j(t)| - (r_i + r_j) is Lipschitz with constant L = (max speed of i) + (max speed
of j), so a sample f(t_k) >= -tol proves f >= -tol - ... on [t_k, t_k + (f(t_k) + tol) / L]; the
next sample is taken right there (sphere tracing), so steps shrink only where the robots are close.
A sample below -tol is a collision.

Positions, velocities and accelerations are vectors of the instance's dimension (2-D discs or 3-D
spheres); everything is measured along the last axis. Candidate pairs come from shapely's
exact polyline distance in 2-D and from `geometry.segment_pairs_within` in 3-D.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import shapely

from .base import Solution
from .geometry import norm, segment_pairs_within
from .instance import Instance
from .obstacles import clearance_violations
from .trajectory import Trajectory

DEFAULT_TOL = 1e-6
MAX_STEPS = 2_000_000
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
    min_clearance: float | None = None  # smallest sampled f over checked pairs
    pairs_checked: int = 0
    samples: int = 0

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
    report.actuation_time = max(t.arrival for t in by_id)
    if isinstance(solution, Solution) and solution.actuation_time is not None:
        claimed = solution.actuation_time
        if abs(claimed - report.actuation_time) > tol * max(1.0, report.actuation_time):
            report.errors.append(
                f"actuation_time {claimed!r} differs from the latest arrival "
                f"{report.actuation_time!r}"
            )
    if all(usable):  # collisions need well-formed knots to evaluate
        _check_collisions(instance, by_id, tol, report)
    report.valid = not report.errors
    return report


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
        if instance.grid is None:
            errors.append(
                f"robot {robot.id!r}: the solution re-routes it, but the instance's paths are "
                "fixed (it has no free-space field 'grid')"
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


# ----------------------------------------------------------------------------- collisions


class _Concat:
    """Per-robot sorted arrays concatenated, with exact vectorized interval lookup."""

    def __init__(self, arrays: Sequence[np.ndarray]) -> None:
        self.values = np.concatenate(arrays)
        sizes = np.array([len(a) for a in arrays])
        self.offset = np.concatenate([[0], np.cumsum(sizes)])
        owner = np.repeat(np.arange(len(arrays)), sizes)
        self.scale = 2.0 * (np.max(np.abs(self.values)) + 1.0)
        self.keys = self.values + owner * self.scale

    def locate(self, r: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Global index k of robot r's interval holding x (values[k] <= x < values[k+1]),
        clipped to the robot's first and last intervals."""
        lo, hi = self.offset[r], self.offset[r + 1] - 2
        k = np.clip(np.searchsorted(self.keys, x + r * self.scale, side="right") - 1, lo, hi)
        while True:  # the combined key rounds; fix up exactly against the robot's own values
            down = (k > lo) & (self.values[k] > x)
            up = (k < hi) & (self.values[np.minimum(k + 1, len(self.values) - 1)] <= x)
            if not (down.any() or up.any()):
                return k
            k = k - down + up


@dataclass
class _State:
    """Where robots are at time t, and how they move until their next event."""

    pos: np.ndarray  # (P, dim)
    d: np.ndarray
    vel: np.ndarray  # (P, dim): speed times the segment direction
    acc: np.ndarray  # (P, dim)
    horizon: np.ndarray  # time until the next knot or path vertex (motion is one quadratic)


class _Motion:
    """Vectorized state and inverse distance of any robot at any time."""

    def __init__(self, instance: Instance, trajectories: list[Trajectory]) -> None:
        self.times = _Concat([t.knots[:, 0] for t in trajectories])
        self.dists = _Concat([t.knots[:, 1] for t in trajectories])
        kn = np.concatenate([t.knots for t in trajectories])
        self.kt, self.kd, self.kv = kn[:, 0], kn[:, 1], kn[:, 2]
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
        k = self.times.locate(r, t)
        parked = t >= self.kt[self.last[r]]
        dt = np.clip(t - self.kt[k], 0.0, self.kt[k + 1] - self.kt[k])
        v = np.where(parked, 0.0, self.kv[k] + self.ka[k] * dt)
        a = np.where(parked, 0.0, self.ka[k])
        d = np.where(
            parked, self.kd[self.last[r]], self.kd[k] + self.kv[k] * dt + 0.5 * self.ka[k] * dt * dt
        )
        knot_left = np.where(parked, np.inf, self.kt[k + 1] - t)
        s = self.paths.locate(r, d)
        c = self.paths.values
        frac = np.clip((d - c[s]) / (c[s + 1] - c[s]), 0.0, 1.0)
        pos = self.points[s] + frac[:, None] * (self.points[s + 1] - self.points[s])
        vertex_left = _time_to_cover(np.maximum(c[s + 1] - d, 0.0), v, a)
        u = self.unit[s]
        return _State(pos, d, v[:, None] * u, a[:, None] * u, np.minimum(knot_left, vertex_left))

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


def _certified_step(rel, rel_vel, rel_acc, horizon, reach, tol):
    """Largest tried step h <= horizon over which the clearance provably stays >= -tol.

    Until the next event the separation is exactly rel + rel_vel s + rel_acc s^2. Split the
    quadratic term into its part along e = rel_vel / |rel_vel| and the rest: the first keeps the
    motion on the line rel + e * phi(s), whose closest approach is exact (phi's range on [0, h] is
    known); the rest moves it by at most |rest| h^2. So the bound is exact whenever only one robot
    moves or both move at constant speed, which makes tangent passes cost one step.
    """
    speed = norm(rel_vel)
    acc = norm(rel_acc)
    moving = speed > 0
    e = np.where(
        moving[:, None],
        rel_vel / np.where(moving, speed, 1.0)[:, None],
        rel_acc / np.where(acc > 0, acc, 1.0)[:, None],
    )
    along = np.einsum("ij,ij->i", rel_acc, e)  # phi(s) = speed s + along s^2
    rest = norm(rel_acc - along[:, None] * e)
    target = -np.einsum("ij,ij->i", rel, e)  # phi of the closest point on the line
    turn = np.where(along != 0, -speed / np.where(along != 0, 2 * along, 1.0), -1.0)
    best = np.zeros(len(rel))
    for shrink in (1.0, 1 / 8, 1 / 64):
        h = np.minimum(horizon * shrink, 1e9)
        ends = np.stack([np.zeros_like(h), speed * h + along * h * h], 1)
        inner = np.where((turn > 0) & (turn < h), speed * turn + along * turn * turn, 0.0)
        lo = np.minimum(ends.min(1), inner)
        hi = np.maximum(ends.max(1), inner)
        phi = np.clip(target, lo, hi)
        closest = norm(rel + phi[:, None] * e)
        ok = closest - rest * h * h >= reach - tol
        best = np.where(ok & (best == 0), h, best)
    return best


def _candidate_pairs(instance: Instance, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Pairs whose paths come within r_i + r_j + tol (exact polyline distance)."""
    n = instance.n
    if n < 2:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    radii = np.array([r.radius for r in instance.robots])
    if instance.dim != 2:
        p0 = np.concatenate([r.path[:-1] for r in instance.robots])
        p1 = np.concatenate([r.path[1:] for r in instance.robots])
        owner = np.repeat(np.arange(n), [len(r.path) - 1 for r in instance.robots])
        sa, sb = segment_pairs_within(p0, p1, radii[owner] + 0.5 * tol, owner=owner)
        pairs = np.unique(np.column_stack([owner[sa], owner[sb]]), axis=0).reshape(-1, 2)
        return pairs[:, 0], pairs[:, 1]
    sizes = [len(r.path) for r in instance.robots]
    lines = shapely.linestrings(
        np.concatenate([r.path for r in instance.robots]), indices=np.repeat(np.arange(n), sizes)
    )
    tree = shapely.STRtree(lines)
    a, b = tree.query(lines, predicate="dwithin", distance=radii + radii.max() + tol)
    keep = a < b
    a, b = a[keep], b[keep]
    close = shapely.distance(lines[a], lines[b]) < radii[a] + radii[b] + tol
    return a[close], b[close]


def _check_collisions(instance, trajectories, tol: float, report: VerificationReport) -> None:
    a, b = _candidate_pairs(instance, tol)
    report.pairs_checked = len(a)
    if len(a) == 0:
        return
    robots = instance.robots
    radii = np.array([r.radius for r in robots])
    arrival = np.array([t.arrival for t in trajectories])
    motion = _Motion(instance, trajectories)
    t = np.zeros(len(a))
    t_end = np.maximum(arrival[a], arrival[b])  # both parked afterwards; goals never overlap
    reach = radii[a] + radii[b]
    min_f = np.inf
    steps = 0
    while len(a):
        steps += 1
        sa, sb = motion.state(a, t), motion.state(b, t)
        rel = sa.pos - sb.pos
        f = norm(rel) - reach
        report.samples += len(a)
        min_f = min(min_f, float(f.min()))
        hit = f < -tol
        for p in np.flatnonzero(hit)[: max(0, MAX_ERRORS - len(report.errors))]:
            i, j = robots[a[p]].id, robots[b[p]].id
            report.collisions.append(Collision(i, j, float(t[p]), float(-f[p])))
            report.errors.append(
                f"robots {i!r} and {j!r} collide at t = {t[p]:.9g} "
                f"(distance {f[p] + reach[p]:.9g} < {reach[p]:.9g})"
            )
        # First-order step: until each robot has moved half the margin along its path neither
        # can have closed more than that. Second-order step: the exact quadratic motion up to
        # the next knot or vertex. Take whichever certifies more.
        half = 0.5 * np.maximum(f + tol, 0.5 * tol)
        reach_a = motion.time_to_travel(a, t, sa.d, half)
        reach_b = motion.time_to_travel(b, t, sb.d, half)
        horizon = np.minimum(sa.horizon, sb.horizon)
        exact = _certified_step(rel, sa.vel - sb.vel, 0.5 * (sa.acc - sb.acc), horizon, reach, tol)
        t = np.maximum(np.minimum(reach_a, reach_b), t + exact)
        more = ~hit & (t <= t_end)
        if steps >= MAX_STEPS and more.any():
            report.errors.append(
                f"{int(more.sum())} pair(s) could not be certified in {steps} steps"
            )
            break
        a, b, t, t_end, reach = (x[more] for x in (a, b, t, t_end, reach))
    report.min_clearance = None if min_f == np.inf else min_f

"""The verifier (DESIGN §11): independent of the conflict model and of every planner.

It checks that every path keeps its robot's radius from every obstacle (robots stay on their
paths, so this static check is exact), the kinematics of every trajectory and, for every pair whose paths come within
r_i + r_j, that the robots never come closer than r_i + r_j in *continuous* time. The clearance
f(t) = |p_i(t) - p_j(t)| - (r_i + r_j) is Lipschitz with constant L = (max speed of i) + (max speed
of j), so a sample f(t_k) >= -tol proves f >= -tol - ... on [t_k, t_k + (f(t_k) + tol) / L]; the
next sample is taken right there (sphere tracing), so steps shrink only where the robots are close.
A sample below -tol is a collision.

The minimum separation (`VerificationReport.min_separation`) is the smallest distance two robots
reach, as a fraction of their safety distance r_i + r_j, minimised over pairs; it is computed
exactly, not sampled: between two events of a pair (a knot or a path vertex of either robot) both
robots move with constant acceleration along one segment each, so the squared distance is a
quartic in time, minimised on each piece in closed form (the critical points of its derivative,
then bisection on the monotone pieces). It is measured on the candidate pairs of the collision
check (paths within the safety distance: every other pair stays above 1); when the smallest
value there is above 1, the pairs whose paths come within that many safety distances are
measured too, so the value is the true minimum over all pairs whenever some pair is checked.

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
SEPARATION_CHUNK = 250_000  # events of pairs measured at once (memory: under 1 kB each)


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
    report.actuation_time = max(t.arrival for t in by_id)
    if isinstance(solution, Solution) and solution.actuation_time is not None:
        claimed = solution.actuation_time
        if abs(claimed - report.actuation_time) > tol * max(1.0, report.actuation_time):
            report.errors.append(
                f"actuation_time {claimed!r} differs from the latest arrival "
                f"{report.actuation_time!r}"
            )
    if all(usable):  # collisions need well-formed knots to evaluate
        a, b = _candidate_pairs(instance, tol)
        motion = _Motion(instance, by_id)
        sampled = _check_collisions(instance, by_id, tol, report, a, b, motion)
        _measure_separation(instance, tol, report, a, b, motion, sampled)
        report.motion_checked = True
    report.valid = not report.errors
    return report


def min_separation(
    instance: Instance, trajectories: Sequence[Trajectory], tol: float = DEFAULT_TOL
) -> float:
    """The exact smallest distance / (r_i + r_j) that a motion reaches over the pairs whose
    paths come within their safety distance (inf when none does), without the rest of
    `verify`: at least 1 means no two robots touch. Trajectories in robot order, along the
    instance's paths, with well-formed knots (what `verify` checks first)."""
    a, b = _candidate_pairs(instance, tol)
    if len(a) == 0:
        return np.inf
    motion = _Motion(instance, list(trajectories))
    radii = np.array([r.radius for r in instance.robots])
    value, _, _ = _closest_approach(_robot_events(instance, motion), motion, a, b, radii)
    return float(value)


def collides_at_samples(
    instance: Instance, trajectories: Sequence[Trajectory], samples: int = 64
) -> bool:
    """Whether two robots are closer than r_i + r_j at one of `samples` evenly spaced instants
    from 0 to the last arrival: True proves a collision (`min_separation` < 1), False proves
    nothing. Cheap (a k-d tree per instant) where the exact check is not: 20 ms against 600 ms
    on a 300-agent map import whose robots meet."""
    from scipy.spatial import cKDTree

    robots = instance.robots
    if len(robots) < 2:
        return False
    end = max(t.arrival for t in trajectories)
    where = _positions_at(instance, trajectories, np.linspace(0.0, end, max(2, int(samples))))
    radii = np.array([r.radius for r in robots])
    for points in where:
        pairs = cKDTree(points).query_pairs(2.0 * float(radii.max()), output_type="ndarray")
        if len(pairs):
            gap = np.linalg.norm(points[pairs[:, 0]] - points[pairs[:, 1]], axis=1)
            if np.any(gap < radii[pairs].sum(axis=1)):
                return True
    return False


def _padded(rows: list[np.ndarray], fill: float) -> np.ndarray:
    """Rows of different lengths as one (n, longest) array, `fill` after each row's end."""
    out = np.full((len(rows), max(len(r) for r in rows)), fill)
    for k, row in enumerate(rows):
        out[k, : len(row)] = row
    return out


def _last_at_or_below(ends: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Per row of `ends` (ascending, padded with inf) and column of `values` (n, S): the index of
    the last end <= the value (0 when none is). A loop over the columns of `ends`, which are
    few where this is used (rest-to-rest profiles, straight lines)."""
    index = np.full(values.shape, -1, dtype=np.int64)
    for column in range(ends.shape[1]):
        index += ends[:, column, None] <= values
    return np.maximum(index, 0)


def _positions_at(
    instance: Instance, trajectories: Sequence[Trajectory], times: np.ndarray
) -> np.ndarray:
    """(S, n, dim): every robot's position at every time, by the arithmetic of
    `evaluate_distance` and `point_at` for all robots at once."""
    knots = [t.knots for t in trajectories]
    kt, kd, kv = (_padded([k[:, c] for k in knots], np.inf) for c in range(3))
    last = np.array([len(k) - 1 for k in knots])
    rows = np.arange(len(knots))[:, None]
    k = np.minimum(
        _last_at_or_below(kt, np.broadcast_to(times, (len(knots), len(times)))), last[:, None]
    )
    nxt = np.minimum(k + 1, last[:, None])
    span = kt[rows, nxt] - kt[rows, k]
    acc = np.where(span > 0, (kv[rows, nxt] - kv[rows, k]) / np.where(span > 0, span, 1.0), 0.0)
    dt = np.clip(times - kt[rows, k], 0.0, np.where(nxt > k, span, 0.0))
    d = kd[rows, k] + kv[rows, k] * dt + 0.5 * acc * dt * dt
    final = kd[np.arange(len(knots)), last][:, None]
    d = np.where(
        times <= kt[:, :1], kd[:, :1], np.where(times >= kt[rows, last[:, None]], final, d)
    )

    robots = instance.robots
    cum = _padded([r.cumulative_length for r in robots], np.inf)
    length = np.array([r.length for r in robots])[:, None]
    d = np.clip(d, 0.0, length)
    segments = np.array([len(r.path) - 2 for r in robots])[:, None]
    seg = np.minimum(_last_at_or_below(cum, d), segments)
    dim = robots[0].path.shape[1]
    path = np.stack([_padded([r.path[:, c] for r in robots], 0.0) for c in range(dim)], axis=2)
    frac = (d - cum[rows, seg]) / (cum[rows, seg + 1] - cum[rows, seg])
    points = path[rows, seg] + frac[..., None] * (path[rows, seg + 1] - path[rows, seg])
    return points.transpose(1, 0, 2)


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


def _candidate_pairs(
    instance: Instance, tol: float, scale: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Pairs whose paths come within scale (r_i + r_j) + tol (exact polyline distance)."""
    n = instance.n
    if n < 2:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    radii = scale * np.array([r.radius for r in instance.robots])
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


def _check_collisions(
    instance: Instance,
    trajectories: list[Trajectory],
    tol: float,
    report: VerificationReport,
    a: np.ndarray,
    b: np.ndarray,
    motion: _Motion,
) -> float:
    """Sample every candidate pair (module docstring); return the smallest sampled distance
    over r_i + r_j (inf without pairs)."""
    report.pairs_checked = len(a)
    if len(a) == 0:
        return np.inf
    robots = instance.robots
    radii = np.array([r.radius for r in robots])
    arrival = np.array([t.arrival for t in trajectories])
    t = np.zeros(len(a))
    t_end = np.maximum(arrival[a], arrival[b])  # both parked afterwards; goals never overlap
    reach = radii[a] + radii[b]
    min_f = np.inf
    min_ratio = np.inf  # smallest sampled distance / reach: the exact minimum is at most this
    steps = 0
    while len(a):
        steps += 1
        sa, sb = motion.state(a, t), motion.state(b, t)
        rel = sa.pos - sb.pos
        f = norm(rel) - reach
        report.samples += len(a)
        min_f = min(min_f, float(f.min()))
        min_ratio = min(min_ratio, float((f / reach).min()) + 1.0)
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
    return min_ratio


# ----------------------------------------------------------------------------- separation


def _measure_separation(
    instance: Instance,
    tol: float,
    report: VerificationReport,
    a: np.ndarray,
    b: np.ndarray,
    motion: _Motion,
    sampled: float = np.inf,
) -> None:
    """Set `report.min_separation` and `report.closest` (module docstring); `sampled` is a
    distance ratio some pair of (a, b) reaches (the collision check's smallest sample)."""
    if len(a) == 0:
        return  # no pair's paths come within the safety distance: nobody goes below 1
    radii = np.array([r.radius for r in instance.robots])
    events = _robot_events(instance, motion)
    value, k, at = _closest_approach(events, motion, a, b, radii, prune=sampled)
    pair = (a[k], b[k]) if k >= 0 else None
    if 1.0 < value < np.inf:
        # A pair whose paths stay apart can still come closer than `value` safety distances:
        # measure those whose paths come within it too (they cannot go below their path gap).
        wa, wb = _candidate_pairs(instance, tol, scale=value)
        seen = set(zip(a.tolist(), b.tolist(), strict=True))
        new = np.array([(i, j) not in seen for i, j in zip(wa, wb, strict=True)], dtype=bool)
        if new.any():
            wa, wb = wa[new], wb[new]
            other, k, t = _closest_approach(events, motion, wa, wb, radii, value)
            if other < value:
                value, pair, at = other, (wa[k], wb[k]), t
    if pair is not None:
        robots = instance.robots
        report.min_separation = value
        report.closest = (robots[pair[0]].id, robots[pair[1]].id, at)


def _closest_approach(
    events: _Events,
    motion: _Motion,
    a: np.ndarray,
    b: np.ndarray,
    radii: np.ndarray,
    bound: float = np.inf,
    prune: float = np.inf,
) -> tuple[float, int, float]:
    """The smallest distance / (r_a + r_b) over the pairs (a[p], b[p]) and all time, if below
    `bound`: (ratio, p, t), or (bound, -1, 0) if no pair goes below it. `prune` is a ratio some
    pair is known to reach (the minimum is at most that): pieces that stay above it are skipped.

    A pair's time line is cut at every event of either robot (`events`: a knot, the first time
    it passes a path vertex) up to the later arrival; on each piece both robots move along one
    segment with constant acceleration, so their relative position is the quadratic
    rel + vel s + acc s^2 around the piece's midpoint (the state is read there, away from
    rounding at the events), whose smallest norm `_quartic_min` finds. Pieces of all pairs are
    handled at once, in chunks of about `SEPARATION_CHUNK` events; a piece whose distance at
    the midpoint minus what the motion can close in half the piece is above the best distance
    found so far cannot hold the minimum and is not minimised. Before any state is evaluated,
    a piece is skipped when the robots' own chords (each robot moves along one segment between
    two of its own events) stay further apart than `prune` or the best found so far."""
    sizes = np.diff(events.times.offset)
    load = np.cumsum(sizes[a] + sizes[b])
    best = (bound, -1, 0.0)
    start = 0
    while start < len(a):
        stop = min(
            max(start + 1, int(np.searchsorted(load, load[start] + SEPARATION_CHUNK))), len(a)
        )
        found = _chunk_approach(
            events, motion, a[start:stop], b[start:stop], radii, best[0], min(prune, best[0])
        )
        if found[1] >= 0:
            best = (found[0], start + found[1], found[2])
        start = stop
    return best


def _robot_events(instance: Instance, motion: _Motion) -> _Events:
    """Per robot, the sorted times at which its motion changes form (its knots and the first
    time it passes each interior vertex of its path), and where it is then."""
    per_robot = []
    for r, robot in enumerate(instance.robots):
        knots = motion.kt[motion.times.offset[r] : motion.times.offset[r + 1]]
        inner = robot.cumulative_length[1:-1]
        if len(inner):
            rr = np.full(len(inner), r)
            passed = motion.time_to_travel(rr, np.zeros(len(inner)), np.zeros(len(inner)), inner)
            knots = np.concatenate([knots, passed[np.isfinite(passed)]])
        per_robot.append(np.unique(knots))
    times = _Concat(per_robot)
    owner = np.repeat(np.arange(instance.n), np.diff(times.offset))
    return _Events(times, motion.state(owner, times.values).pos)


@dataclass
class _Events:
    """`_robot_events`: event times per robot, and each robot's position at its events."""

    times: _Concat
    pos: np.ndarray  # (events, dim), aligned with times.values

    def chords(self, r: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Midpoint and half length of the straight piece robot r moves on from its last event
        at or before t to its next one (a point once it has arrived)."""
        k = self.times.locate(r, t)
        last = self.times.offset[r + 1] - 1
        parked = t >= self.times.values[last]
        k0, k1 = np.where(parked, last, k), np.where(parked, last, k + 1)
        p0, p1 = self.pos[k0], self.pos[k1]
        return 0.5 * (p0 + p1), 0.5 * norm(p1 - p0)


def _chunk_approach(
    events: _Events,
    motion: _Motion,
    a: np.ndarray,
    b: np.ndarray,
    radii: np.ndarray,
    bound: float,
    prune: float,
) -> tuple[float, int, float]:
    """`_closest_approach` of one chunk of pairs."""
    owners = (a, b)
    times = events.times
    sizes = np.diff(times.offset)
    counts = [sizes[r] for r in owners]
    pair = np.concatenate([np.repeat(np.arange(len(a)), c) for c in counts])
    index = np.concatenate(
        [_ranges(times.offset[r], c) for r, c in zip(owners, counts, strict=True)]
    )
    t = times.values[index]
    order = np.lexsort((t, pair))
    pair, t = pair[order], t[order]
    # A piece joins consecutive events of one pair (a pair's last event is the later arrival:
    # after it both are parked, and its last piece ends there).
    piece = (pair[1:] == pair[:-1]) & (t[1:] > t[:-1])
    p = pair[:-1][piece]
    t0, t1 = t[:-1][piece], t[1:][piece]
    reach = radii[a[p]] + radii[b[p]]
    if np.isfinite(prune):  # chords further apart than `prune`: no state needed
        (ma, la), (mb, lb) = events.chords(a[p], t0), events.chords(b[p], t0)
        gap = norm(ma - mb) - la - lb - _rounding(ma, mb)
        near = np.flatnonzero(gap / reach <= prune)
        p, t0, t1, reach = p[near], t0[near], t1[near], reach[near]
    if not len(p):
        return bound, -1, 0.0
    mid, half = 0.5 * (t0 + t1), 0.5 * (t1 - t0)
    sa, sb = motion.state(a[p], mid), motion.state(b[p], mid)
    rel, vel, acc = sa.pos - sb.pos, sa.vel - sb.vel, 0.5 * (sa.acc - sb.acc)
    at_mid = norm(rel) / reach
    upper = min(bound, float(at_mid.min()))
    closing = norm(vel) * half + norm(acc) * half * half + _rounding(sa.pos, sb.pos)
    keep = np.flatnonzero(at_mid - closing / reach <= upper)
    if not len(keep):
        return bound, -1, 0.0
    s, dist = _quartic_min(rel[keep], vel[keep], acc[keep], -half[keep], half[keep])
    ratio = dist / reach[keep]
    k = int(np.argmin(ratio))
    if not ratio[k] < bound:
        return bound, -1, 0.0
    return float(ratio[k]), int(p[keep[k]]), float(mid[keep[k]] + s[k])


def _rounding(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Metres a bound on |p - q| may be off by rounding: pruning never drops a piece for it."""
    return 1e-9 * (1.0 + np.abs(p).max(axis=1) + np.abs(q).max(axis=1))


def _ranges(starts: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """concatenate([arange(s, s + c) for s, c in zip(starts, counts)]), vectorized."""
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    shift = np.repeat(starts - np.concatenate([[0], np.cumsum(counts)[:-1]]), counts)
    return np.arange(total) + shift


def _quartic_min(
    rel: np.ndarray,
    vel: np.ndarray,
    acc: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    iterations: int = 60,
) -> tuple[np.ndarray, np.ndarray]:
    """Per row: the s in [lo, hi] minimising |rel + vel s + acc s^2|, and that norm.

    g(s) = (half the derivative of the squared norm) = c3 s^3 + c2 s^2 + c1 s + c0. The roots
    of g' split [lo, hi] into at most three pieces on which g is monotone; a piece where g goes
    from < 0 to > 0 holds a minimum, found by bisection. The candidates (ends, split points,
    minima) are all points of the motion, so the result is never below the true minimum, and
    it is the true minimum up to the bisection's resolution ((hi - lo) / 2^iterations)."""

    def dot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return np.einsum("ij,ij->i", x, y)

    c3, c2 = 2.0 * dot(acc, acc), 3.0 * dot(vel, acc)
    c1, c0 = dot(vel, vel) + 2.0 * dot(rel, acc), dot(rel, vel)

    def g(s: np.ndarray, rows: np.ndarray | slice = slice(None)) -> np.ndarray:
        return ((c3[rows, None] * s + c2[rows, None]) * s + c1[rows, None]) * s + c0[rows, None]

    # Roots of g' = A s^2 + B s + C in the stable form (no cancellation; A = 0 gives -C / B).
    qa, qb, qc = 3.0 * c3, 2.0 * c2, c1
    disc = qb * qb - 4.0 * qa * qc
    with np.errstate(divide="ignore", invalid="ignore"):
        q = -0.5 * (qb + np.copysign(np.sqrt(np.maximum(disc, 0.0)), qb))
        roots = np.stack([q / qa, qc / q], axis=1)
    roots = np.where((disc >= 0)[:, None] & np.isfinite(roots), roots, lo[:, None])
    cuts = np.sort(np.clip(roots, lo[:, None], hi[:, None]), axis=1)
    ends = np.column_stack([lo, cuts, hi])  # (P, 4): three monotone pieces of g
    left, right = ends[:, :-1], ends[:, 1:]
    bracket = (g(left) < 0) & (g(right) > 0)
    minima = np.column_stack([lo, lo, lo])
    rows = np.flatnonzero(bracket.any(axis=1))  # most pieces have their minimum at an end
    if len(rows):
        down, up, inside = left[rows].copy(), right[rows].copy(), bracket[rows]
        for _ in range(iterations):
            mid = 0.5 * (down + up)
            rising = g(mid, rows) > 0
            up = np.where(inside & rising, mid, up)
            down = np.where(inside & ~rising, mid, down)
        minima[rows] = np.where(inside, 0.5 * (down + up), lo[rows, None])
    candidates = np.column_stack([ends, minima])
    s = candidates[..., None]
    points = rel[:, None, :] + vel[:, None, :] * s + acc[:, None, :] * s * s
    dist = np.sqrt(np.einsum("ijk,ijk->ij", points, points))
    k = np.argmin(dist, axis=1)
    at = np.arange(len(lo))
    return candidates[at, k], dist[at, k]

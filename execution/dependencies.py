"""The dependency graph of a plan (`stsf-adg/1`, DESIGN §16): actions and who waits for whom.

A plan passes every box of the conflict model in one order (planners/conflicts.py, DESIGN §5).
Box [a_i, b_i] x [a_j, b_j] passed by i first becomes the dependency "j may move beyond a_j only
once i has reached b_i": every motion that keeps it stays out of the box's interior, and since
every point of the obstacle region lies inside some box (open cover), every motion that keeps
all of them is collision-free, whatever its speeds and stops. The order is read off the plan's
own motion, exactly on its quadratic pieces (`milp.orders.trajectory_passage_times`), so the
plan keeps every dependency and the graph has no cycle: along any chain of dependencies and
actions the plan's own times grow. A plan that is not a box schedule (lockstep MAPF executions,
synchronised drone flights) may pass a box with both robots inside at once, without touching;
the boxes of such pairs are cut finer (half the slice length at a time) until the plan clears
each of them one robot after the other: a box of slice length h lies within h of the obstacle
region, so a pair that keeps h more than its safety distance is separated at that length.

Each robot's path is cut into consecutive actions [s0, s1] at the arcs the dependencies name: a
dependency reads "robot B may start action b (move beyond its s0) only once robot A has
finished action a (reached its s1)". Redundant dependencies go: per robot pair, one implied by
another (it waits for less, earlier); then every one implied through other robots (the exact
transitive reduction over the actions: a search from both ends of each, pruned by the plan's
own times and by interval labels, `transitive_redundant`). Consecutive actions that no
remaining dependency separates are merged. Boxes are built for r_i + r_j - TOUCH_TOL, so that robots a plan keeps exactly touching are no
conflict (`_touching`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from ..milp.model import tie_groups
from ..milp.orders import arc_passage_times, trajectory_passage_times
from ..planners.conflicts import DEFAULT_SLICE_FACTOR, build_conflict_model, distinct_per_robot
from ..planners.geometry import group_by_key
from ..planners.instance import (
    InputError,
    Instance,
    check_document,
    jsonable,
    load_document,
    write_json,
)
from ..planners.trajectory import Trajectory
from ..planners.verify import followed_instance

ADG_FORMAT = "stsf-adg/1"
# seconds: a robot clears a box first if it leaves within this of the other's entry
ORDER_TOL = 1e-9
FINEST_SLICE = 1.0 / 64  # finest slice factor tried for pairs the plan passes inside one box
REFINE = 2  # each refinement cuts the shared pieces' slices this many times shorter
TOUCH_TOL = 1e-9  # metres: boxes keep robots r_i + r_j - TOUCH_TOL apart (see `_touching`)
REACH_LABELS = 2  # interval labels per action (visits on 1,000 robots: 161 M bare, 53 M with 2)
SEARCH_CAP = 1 << 22  # nodes a transitive-reduction search visits at most for one dependency
PLAN_TOL = 1e-6  # seconds: the plan's orders hold within this (ORDER_TOL, rounding)


@dataclass(frozen=True, eq=False)
class Passings:
    """The boxes of a plan with the order the plan passes each in (robot pairs whose plan
    shares a box were cut finer). Column d of the (B, 2) arrays is side d of a box."""

    instance: Instance  # the robots on the paths they follow in the plan
    robot: np.ndarray  # (B, 2) int
    lo: np.ndarray  # (B, 2) float
    hi: np.ndarray
    start: np.ndarray  # (B, 2) bool: the side holds its robot's start
    goal: np.ndarray  # (B, 2) bool: the side holds its robot's goal
    first: np.ndarray  # (B,) int: the side whose robot clears the box first
    paths: tuple[np.ndarray | None, ...] = ()  # per robot the plan's own path (None: instance's)
    plan: tuple[Trajectory, ...] = ()  # the plan's trajectories
    stats: dict[str, Any] = field(default_factory=dict)

    @functools.cached_property
    def group(self) -> np.ndarray:
        """(B,) int: tie group (overlapping boxes of one pair, `milp.model`); only the
        executor of `reorder` reads it, so the graph does not pay for it."""
        return tie_groups(self)

    @property
    def n_robots(self) -> int:
        return self.instance.n

    @property
    def n_boxes(self) -> int:
        return len(self.first)

    def arcs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(source robot, arc it must reach, target robot, arc it may not pass before), one
        dependency per box."""
        b = np.arange(self.n_boxes)
        second = 1 - self.first
        return (
            self.robot[b, self.first],
            self.hi[b, self.first],
            self.robot[b, second],
            self.lo[b, second],
        )


def read_passings(
    instance: Instance,
    trajectories: list[Trajectory],
    slice_factor: float = DEFAULT_SLICE_FACTOR,
    finest: float = FINEST_SLICE,
) -> Passings:
    """The order in which the plan `trajectories` (in the instance's robot order) passes every
    box; `InputError` if the trajectories do not fit the instance (re-routed paths where the
    instance's are fixed, other start or goal)."""
    followed = check_plan(instance, trajectories)
    touching = _touching(followed)
    model = build_conflict_model(touching, slice_factor=slice_factor, boxes_only=True)
    boxes = _BoxSet.of(model, followed)
    first, shared = boxes.passed(trajectories)
    stats: dict[str, Any] = {"boxes_shared": int(shared.sum())}
    factor, refined = slice_factor, 0
    while shared.any() and factor / REFINE >= finest * (1 - 1e-12):
        factor /= REFINE
        pieces = boxes.pieces_of(shared)
        refined = max(refined, len(pieces))
        finer = _BoxSet.of_pieces(touching, pieces, factor, model.eps)
        keep = boxes.runs_without(pieces)
        found = finer.passed(trajectories)  # only the new boxes' passages are read
        boxes = boxes.replaced(keep, finer)
        first, shared = (_kept_and(a, keep, b) for a, b in zip((first, shared), found, strict=True))
    stats.update(
        refined_pieces=refined,
        finest_slice_factor=factor,
        unresolved_boxes=int(shared.sum()),
    )
    paths = tuple(t.path for t in trajectories)
    return Passings(
        followed,
        boxes.robot,
        boxes.lo,
        boxes.hi,
        boxes.start,
        boxes.goal,
        first,
        paths,
        tuple(trajectories),
        stats,
    )


def _touching(instance: Instance) -> Instance:
    """The instance with every radius TOUCH_TOL / 2 smaller: the boxes of the graph are those
    of distances below r_i + r_j - TOUCH_TOL, so that robots a plan keeps exactly r_i + r_j
    apart (touching is no collision, and map plans do: a robot that passes another one parked
    at a corner) are not taken to be in conflict by rounding at the tangent point."""
    return dataclasses.replace(
        instance,
        robots=tuple(
            dataclasses.replace(r, radius=r.radius - TOUCH_TOL / 2) for r in instance.robots
        ),
    )


def check_plan(instance: Instance, trajectories: list[Trajectory]) -> Instance:
    """The instance on the paths the plan follows, once the plan is seen to fit it: its
    re-routed paths are allowed (`followed_instance`) and every trajectory ends at rest at
    the end of its path (else the plan belongs to another instance): `InputError`."""
    followed = followed_instance(instance, trajectories)
    for robot, traj in zip(followed.robots, trajectories, strict=True):
        end = float(traj.knots[-1, 1])
        if (
            abs(end - robot.length) > LENGTH_TOL + 1e-9 * robot.length
            or abs(traj.knots[-1, 2]) > LENGTH_TOL
        ):
            raise InputError(
                f"robot {robot.id!r} ends at d = {end:.6g} m, its path is {robot.length:.6g} m "
                "long: the plan is not one of this instance"
            )
    return followed


@dataclass(frozen=True, eq=False)
class _BoxSet:
    """Boxes as flat arrays, the columns of a `ConflictModel` that the orders need, and the
    path segment each side lies on (a box slices the convex piece of one segment pair)."""

    n_robots: int
    robot: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    start: np.ndarray
    goal: np.ndarray
    seg: np.ndarray

    @classmethod
    def of(cls, model, instance: Instance) -> _BoxSet:
        cum = [r.cumulative_length for r in instance.robots]
        seg = np.empty(model.robot.shape, dtype=np.int64)  # numpy's huge pages (`_slice_pieces`)
        _segment_of(
            seg,
            np.concatenate(cum).astype(np.float64),
            np.concatenate([[0], np.cumsum([len(c) for c in cum])]).astype(np.int64),
            np.ascontiguousarray(model.robot, dtype=np.int64),
            model.lo,
            model.hi,
            np.ascontiguousarray(model.segment, dtype=np.int64),
        )
        return cls(model.n_robots, model.robot, model.lo, model.hi, model.start, model.goal, seg)

    @classmethod
    def of_pieces(cls, instance: Instance, pieces: np.ndarray, factor: float, eps: float):
        """The boxes of the convex pieces `pieces` (rows [robot i, segment, robot j, segment])
        at slice factor `factor`: each segment pair alone (robots 2k and 2k + 1 of one
        instance), back in path coordinates, widened by `eps` where a segment end is a
        vertex inside the path (as `planners.conflicts` does), flagged only at the path's ends."""
        robots = instance.robots
        sub = []
        for k, (ri, si, rj, sj) in enumerate(pieces.tolist()):
            for r, s, tag in ((ri, si, "a"), (rj, sj, "b")):
                rb = robots[r]
                # one segment: its boxes are geometry alone, whatever the legs' speed limits
                piece = rb.path[s : s + 2]
                sub.append(dataclasses.replace(rb, id=f"{k}{tag}", path=piece, leg_vmax=None))
        twins = 2 * np.arange(len(pieces))
        model = build_conflict_model(
            dataclasses.replace(instance, robots=tuple(sub)),
            slice_factor=factor,
            eps=eps,
            boxes_only=True,
            robot_pairs=np.column_stack([twins, twins + 1]),
        )
        k = model.robot[:, 0] // 2
        owner = pieces[k][:, [0, 2]]
        seg = pieces[k][:, [1, 3]]
        lo, hi = model.lo, model.hi
        start, goal = model.start.copy(), model.goal.copy()
        cum = np.concatenate([r.cumulative_length for r in robots])
        base = np.concatenate([[0], np.cumsum([len(r.path) for r in robots])[:-1]])
        segments = np.array([len(r.path) - 1 for r in robots])
        offset = cum[base[owner] + seg]
        length = cum[base[owner] + seg + 1] - offset
        last = seg == segments[owner] - 1
        first = seg == 0
        at_lo, at_hi = lo <= 0.0, hi >= length
        start &= first
        goal &= last
        path_lo = np.maximum(offset + lo - np.where(at_lo & ~first, eps, 0.0), 0.0)
        path_hi = offset + hi + np.where(at_hi & ~last, eps, 0.0)
        total = np.array([r.length for r in robots])[owner]
        return cls(instance.n, owner, path_lo, np.minimum(path_hi, total), start, goal, seg)

    @property
    def n_boxes(self) -> int:
        return len(self.robot)

    def runs_without(self, pieces: np.ndarray) -> np.ndarray:
        """(R, 2) [start, stop) of the runs of boxes (ascending) that slice none of the convex
        pieces `pieces` (rows [robot i, segment i, robot j, segment j]): one compiled pass,
        no per-box keys (`_key_of`)."""
        wanted = np.unique(_piece_key(pieces))
        return _runs_without(self.robot, self.seg, wanted)

    def pieces(self, mask: np.ndarray | slice) -> np.ndarray:
        """Rows [robot i, segment i, robot j, segment j] of the boxes of `mask`."""
        robot, seg = self.robot[mask], self.seg[mask]
        return np.column_stack([robot[:, 0], seg[:, 0], robot[:, 1], seg[:, 1]])

    def pieces_of(self, mask: np.ndarray) -> np.ndarray:
        return np.unique(self.pieces(mask), axis=0)

    def replaced(self, keep: np.ndarray, other: _BoxSet) -> _BoxSet:
        """The boxes of the runs `keep` (`_kept_and`), then `other`'s."""
        return _BoxSet(
            self.n_robots,
            *(_kept_and(getattr(self, f), keep, getattr(other, f)) for f in _BOX_FIELDS),
        )

    def boxes_of(self, r: int) -> tuple[np.ndarray, np.ndarray]:
        """(boxes, side) of robot r, as `ConflictModel.boxes_of` (for the passage times)."""
        if "_index" not in self.__dict__:
            owners = self.robot.reshape(-1)
            order = np.argsort(owners, kind="stable")
            ptr = np.searchsorted(owners[order], np.arange(self.n_robots + 1))
            object.__setattr__(self, "_index", (ptr, order))
        ptr, order = self.__dict__["_index"]
        entries = order[ptr[r] : ptr[r + 1]]
        return entries >> 1, entries & 1

    def passed(self, trajectories: list[Trajectory]) -> tuple[np.ndarray, np.ndarray]:
        """(B,) the side that clears each box first (`_first_sides`) and (B,) whether the plan
        has both robots inside at once (neither side's robot leaves the box before the other
        one enters, `clears_first`, among the orders `possible_orders` allows): the boxes to
        cut finer."""
        entry, exit_ = trajectory_passage_times(self, trajectories)
        return _first_sides(entry, exit_, self.start, self.goal, ORDER_TOL)


@njit(
    "void(int64[:, ::1], float64[::1], int64[::1], int64[:, ::1], float64[:, ::1], "
    "float64[:, ::1], int64[:, ::1])",
    cache=True,
)
def _segment_of(out, cum, ptr, robot, lo, hi, guess):  # pragma: no cover - compiled
    """Per box side: the segment of its robot's path that holds the side's midpoint
    (lo + hi) / 2 (robot r's cumulative lengths cum[ptr[r] : ptr[r + 1]]; what
    np.searchsorted(..., side="right") - 1 clipped to the segments gives), written into
    `out`: a walk from the segment the conflict model sliced (`guess`), which holds the
    midpoint unless eps widening pushed that of a side thinner than eps past a vertex."""
    for x in range(robot.shape[0]):
        for d in range(2):
            base, n = ptr[robot[x, d]], ptr[robot[x, d] + 1] - ptr[robot[x, d]]
            value = (lo[x, d] + hi[x, d]) / 2
            k = guess[x, d]
            if cum[base + k] <= value:
                while k + 1 < n and cum[base + k + 1] <= value:
                    k += 1
            else:
                while k >= 0 and cum[base + k] > value:
                    k -= 1
            out[x, d] = min(max(k, 0), n - 2)


_BOX_FIELDS = ("robot", "lo", "hi", "start", "goal", "seg")


def _kept_and(a: np.ndarray, keep: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a's rows in the runs `keep` ((R, 2) [start, stop), ascending: `_runs_without`), then b's,
    written once by slices (a few shared pieces leave a few long runs: memcpy, 10x faster
    than np.compress on rows of two)."""
    sizes = keep[:, 1] - keep[:, 0]
    n = int(sizes.sum())
    out = np.empty((n + len(b), *a.shape[1:]), dtype=a.dtype)
    at = 0
    for (lo, hi), size in zip(keep.tolist(), sizes.tolist(), strict=True):
        out[at : at + size] = a[lo:hi]
        at += size
    out[n:] = b
    return out


@njit("int64[:, ::1](int64[:, ::1], int64[:, ::1], int64[::1])", cache=True)
def _runs_without(robot, seg, wanted):  # pragma: no cover - compiled
    """`_BoxSet.runs_without`: the runs [start, stop) of the boxes whose `_key_of` is not
    in `wanted` (sorted), by bisection per box."""
    nb = robot.shape[0]
    runs = np.empty((nb // 2 + 1, 2), dtype=np.int64)
    count = 0
    inside = False
    for x in range(nb + 1):
        kept = x < nb
        if kept and len(wanted) > 0:
            key = ((robot[x, 0] << 11 | seg[x, 0]) << 20 | robot[x, 1]) << 11 | seg[x, 1]
            at = np.searchsorted(wanted, key)
            kept = not (at < len(wanted) and wanted[at] == key)
        if kept and not inside:
            runs[count, 0] = x
            inside = True
        elif not kept and inside:
            runs[count, 1] = x
            count += 1
            inside = False
    return runs[:count].copy()


def _piece_key(rows: np.ndarray) -> np.ndarray:
    """Rows [robot i, segment i, robot j, segment j] as one integer each (`_key_of`)."""
    rows = np.asarray(rows, dtype=np.int64).reshape(-1, 4)
    return _key_of(rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3])


def _key_of(ri: np.ndarray, si: np.ndarray, rj: np.ndarray, sj: np.ndarray) -> np.ndarray:
    """(robot i, segment i, robot j, segment j) as one integer (collision free for fewer than
    2^20 robots and 2^11 segments a path)."""
    return ((ri.astype(np.int64) << 11 | si) << 20 | rj) << 11 | sj


@njit(
    "Tuple((int64[::1], boolean[::1]))(float64[:, ::1], float64[:, ::1], boolean[:, ::1], "
    "boolean[:, ::1], float64)",
    cache=True,
)
def _first_sides(entry, exit_, start, goal, tol):  # pragma: no cover - compiled
    """The side that clears each box first: the plan's order (side d's robot leaves before the
    other one enters, within `tol`, where the flags allow d first: not if d's robot parks
    inside or the other one starts inside); where the plan held both robots inside (a plan
    whose robots touch, at the finest boxes), the order the plan breaks least (the smaller
    overlap of the two windows) among those the flags allow; and whether the box is so shared.
    (`planners.timing.clears_first` and `milp.model.possible_orders` box by box.) A dependency
    graph is safe with any order; `graph_of` checks that the orders close no cycle."""
    nb = entry.shape[0]
    first = np.empty(nb, dtype=np.int64)
    shared = np.empty(nb, dtype=np.bool_)
    for x in range(nb):
        may0 = not goal[x, 0] and not start[x, 1]
        may1 = not goal[x, 1] and not start[x, 0]
        first0 = exit_[x, 0] <= entry[x, 1] + tol and may0
        first1 = exit_[x, 1] <= entry[x, 0] + tol and may1
        shared[x] = not (first0 or first1)
        if first0:
            first[x] = 0
        elif first1:
            first[x] = 1
        else:  # how long side d is still inside after the other one's entry
            over0 = exit_[x, 0] - entry[x, 1] if may0 else np.inf
            over1 = exit_[x, 1] - entry[x, 0] if may1 else np.inf
            first[x] = 0 if over0 <= over1 else 1
    return first, shared


# ----------------------------------------------------------------------------- the graph


@dataclass(frozen=True, eq=False)
class DependencyGraph:
    """Actions per robot (`bounds[r]`: arcs 0 = s0 of action 0 < s1 of action 0 = s0 of action
    1 < ... = the path's length) and dependencies: robot `before[e, 0]` must have finished its
    action `before[e, 1]` before robot `after[e, 0]` may start its action `after[e, 1]`."""

    instance: str
    ids: tuple[str, ...]
    bounds: tuple[np.ndarray, ...]
    before: np.ndarray  # (E, 2) int: robot, action
    after: np.ndarray  # (E, 2) int
    paths: tuple[np.ndarray | None, ...]  # per robot the plan's own path, None: the instance's
    planner: str = ""
    stats: dict[str, Any] = field(default_factory=dict)

    @property
    def n_robots(self) -> int:
        return len(self.ids)

    @property
    def n_dependencies(self) -> int:
        return len(self.before)

    @property
    def n_actions(self) -> int:
        return sum(len(b) - 1 for b in self.bounds)

    def actions(self, r: int) -> np.ndarray:
        """(k, 2) [s0, s1] of robot r's actions."""
        b = self.bounds[r]
        return np.column_stack([b[:-1], b[1:]])

    def gate_arcs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(source robot, arc it must reach, target robot, arc it may not pass before) of every
        dependency: the s1 of the action before and the s0 of the action after."""
        src, a = self.before[:, 0], self.before[:, 1]
        dst, b = self.after[:, 0], self.after[:, 1]
        h = np.array([self.bounds[r][k + 1] for r, k in zip(src, a, strict=True)], dtype=float)
        g = np.array([self.bounds[r][k] for r, k in zip(dst, b, strict=True)], dtype=float)
        return src, h, dst, g

    def to_dict(self) -> dict[str, Any]:
        robots = []
        for r, rid in enumerate(self.ids):
            b = self.bounds[r]
            entry: dict[str, Any] = {
                "id": rid,
                "actions": [
                    {"s0": float(s0), "s1": float(s1)} for s0, s1 in zip(b[:-1], b[1:], strict=True)
                ],
            }
            if self.paths[r] is not None:
                entry["path"] = [[float(c) for c in p] for p in self.paths[r]]
            robots.append(entry)
        ids = self.ids
        return {
            "format": ADG_FORMAT,
            "instance": self.instance,
            "planner": self.planner,
            "robots": robots,
            "dependencies": [
                {"before": [ids[int(a)], int(k)], "after": [ids[int(b)], int(m)]}
                for (a, k), (b, m) in zip(self.before, self.after, strict=True)
            ],
            "stats": jsonable(self.stats),
        }

    def save(self, target: str | Path) -> None:
        write_json(self.to_dict(), target)

    @classmethod
    def load(cls, source: str | Path, instance: Instance) -> DependencyGraph:
        return load_document(source, lambda data, name: cls.from_dict(data, instance, name))

    @classmethod
    def from_dict(
        cls, data: Any, instance: Instance, source: str = "<dependencies>"
    ) -> DependencyGraph:
        """Read and check a `stsf-adg/1` document against `instance` (its robots, their paths
        and path lengths); `InputError` naming `source` and the field otherwise."""
        return _parse_graph(data, instance, source)


LENGTH_TOL = 1e-6  # metres: a file's last s1 against the path's length


def _parse_graph(data: Any, instance: Instance, source: str) -> DependencyGraph:
    fail = check_document(data, ADG_FORMAT, source)
    if data.get("instance") != instance.name:
        raise fail(
            f"field 'instance' is {data.get('instance')!r}, but the instance is "
            f"{instance.name!r}: the dependency graph belongs to another instance"
        )
    raw = data.get("robots")
    if not isinstance(raw, list):
        raise fail("field 'robots' must be a list")
    ids = [r.id for r in instance.robots]
    given = [rd.get("id") if isinstance(rd, dict) else None for rd in raw]
    if given != ids:
        raise fail(
            f"field 'robots' lists {len(raw)} robots that are not the instance's {len(ids)} "
            f"(in its order: {ids[:3]}...)"
        )
    paths = tuple(_parse_path(rd, k, fail) for k, rd in enumerate(raw))
    followed = _followed(instance, paths, fail)
    bounds = tuple(
        _parse_actions(rd, k, robot.length, fail)
        for k, (rd, robot) in enumerate(zip(raw, followed.robots, strict=True))
    )
    before, after = _parse_dependencies(data.get("dependencies"), ids, bounds, fail)
    if not acyclic(bounds, before, after):
        raise fail("field 'dependencies': the dependencies close a cycle (a deadlock)")
    stats = data.get("stats", {})
    return DependencyGraph(
        instance.name,
        tuple(ids),
        bounds,
        before,
        after,
        paths,
        str(data.get("planner", "")),
        stats if isinstance(stats, dict) else {},
    )


def _parse_path(rd: dict, k: int, fail) -> np.ndarray | None:
    if "path" not in rd:
        return None
    points = rd["path"]
    where = f"robots[{k}] (id {rd['id']!r}): 'path'"
    try:
        path = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        raise fail(f"{where} must be a list of points") from None
    if path.ndim != 2 or len(path) < 2 or not np.all(np.isfinite(path)):
        raise fail(f"{where} must be a list of at least 2 finite points")
    return path


def _followed(instance: Instance, paths, fail) -> Instance:
    """The instance on the file's paths (re-routed robots: only where the instance allows)."""
    stand_ins = [
        Trajectory(r.id, np.zeros((1, 3)), path)
        for r, path in zip(instance.robots, paths, strict=True)
    ]
    try:
        return followed_instance(instance, stand_ins)
    except InputError as exc:
        raise fail(f"field 'robots': {exc}") from None


def _parse_actions(rd: dict, k: int, length: float, fail) -> np.ndarray:
    where = f"robots[{k}] (id {rd['id']!r}): 'actions'"
    actions = rd.get("actions")
    if not isinstance(actions, list) or not actions:
        raise fail(f"{where} must be a non-empty list of {{'s0', 's1'}}")
    arcs = []
    for m, action in enumerate(actions):
        pair = [action.get(key) if isinstance(action, dict) else None for key in ("s0", "s1")]
        if not all(_finite(x) for x in pair):
            raise fail(f"{where}[{m}] needs finite numbers 's0' and 's1'")
        arcs.append([float(x) for x in pair])
    arcs_a = np.array(arcs)
    if arcs_a[0, 0] != 0.0 or np.any(arcs_a[:, 1] <= arcs_a[:, 0]):
        raise fail(f"{where}: actions must start at s0 = 0 and each have s1 > s0")
    if np.any(arcs_a[1:, 0] != arcs_a[:-1, 1]):
        raise fail(f"{where}: each action must start where the one before ends (s0 = s1 before)")
    if abs(arcs_a[-1, 1] - length) > LENGTH_TOL + 1e-9 * length:
        raise fail(
            f"{where}: the last action ends at {arcs_a[-1, 1]:.9g} m, the robot's path is "
            f"{length:.9g} m long"
        )
    return np.append(arcs_a[:, 0], length)


def _finite(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _parse_dependencies(raw: Any, ids, bounds, fail) -> tuple[np.ndarray, np.ndarray]:
    if not isinstance(raw, list):
        raise fail("field 'dependencies' must be a list")
    index = {rid: k for k, rid in enumerate(ids)}
    rows = []
    for e, dep in enumerate(raw):
        ends = []
        for key in ("before", "after"):
            end = dep.get(key) if isinstance(dep, dict) else None
            ok = isinstance(end, list) and len(end) == 2 and end[0] in index
            ok = ok and isinstance(end[1], int) and not isinstance(end[1], bool)
            if not ok or not 0 <= end[1] < len(bounds[index[end[0]]]) - 1:
                raise fail(
                    f"dependencies[{e}]: {key!r} must be [robot id, action index] of a robot "
                    f"and one of its actions, got {end!r}"
                )
            ends.append([index[end[0]], end[1]])
        if ends[0][0] == ends[1][0]:
            raise fail(f"dependencies[{e}]: 'before' and 'after' name the same robot")
        rows.append(ends)
    table = np.array(rows, dtype=np.int64).reshape(-1, 2, 2)
    return table[:, 0].copy(), table[:, 1].copy()


def build_dependencies(
    instance: Instance, trajectories: list[Trajectory], planner: str = ""
) -> DependencyGraph:
    """The reduced dependency graph of a plan (trajectories in the instance's robot order)."""
    began = time.perf_counter()
    passings = read_passings(instance, trajectories)
    graph = graph_of(passings, planner=planner)
    graph.stats["build_seconds"] = time.perf_counter() - began
    return graph


def graph_of(passings: Passings, planner: str = "", reduce: bool = True) -> DependencyGraph:
    """The dependency graph of the boxes' orders: one dependency per box, those implied by
    another of the same pair dropped, then (`reduce`) those implied through other robots, and
    the actions merged where no dependency separates them. `InputError` if the orders close a
    cycle (a plan's own orders never do; see `_first_sides`)."""
    inst = passings.instance
    n = inst.n
    keep, src, h, dst, g, by_pair = _box_front(
        np.ascontiguousarray(passings.robot, dtype=np.int64),
        np.ascontiguousarray(passings.lo, dtype=np.float64),
        np.ascontiguousarray(passings.hi, dtype=np.float64),
        np.ascontiguousarray(passings.first, dtype=np.int64),
        n,
    )  # pareto_front(src * n + dst, h, g) of passings.arcs(), without the per-box arrays
    stats = dict(passings.stats, boxes=passings.n_boxes, pairwise=int(keep.sum()))
    lengths = np.array([r.length for r in inst.robots])
    bounds, before, after = _actions(n, lengths, src, h, dst, g)
    stats["actions_unmerged"] = sum(len(b) - 1 for b in bounds)
    if not reduce and not acyclic(bounds, before, after):
        raise InputError(_cycle_message(inst))
    if reduce:  # the reduction's first traversal checks that there is no cycle
        _, robot_of, _ = node_index(bounds)
        start, finish = arc_passage_times(
            passings.plan,
            robot_of,
            np.concatenate([b[:-1] for b in bounds]),
            np.concatenate([b[1:] for b in bounds]),
        )
        try:
            redundant, stats["searches_cut_short"] = _reduction(
                bounds, before, after, finish, SEARCH_CAP, start, by_pair
            )
        except CyclicGraph:
            raise InputError(_cycle_message(inst)) from None
        src, h, dst, g = src[~redundant], h[~redundant], dst[~redundant], g[~redundant]
        bounds, before, after = _actions(n, lengths, src, h, dst, g)
    stats.update(dependencies=len(src), actions=sum(len(b) - 1 for b in bounds))
    ids = tuple(r.id for r in inst.robots)
    paths = passings.paths or (None,) * n
    return DependencyGraph(inst.name, ids, bounds, before, after, paths, planner, stats)


def _cycle_message(instance: Instance) -> str:
    return (
        f"instance {instance.name!r}: the plan's passing orders close a cycle of dependencies "
        "(robots that pass within one box at the finest slices)"
    )


def pareto_front(key: np.ndarray, h: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Mask of the dependencies (group `key`: one source and one target robot; reach arc h,
    gate arc g) that no other of their group implies: (h2, g2) implies (h1, g1) when h2 >= h1
    and g2 <= g1 (waiting at g2 for h2 covers waiting at g1 for h1). Of equal ones the first
    stays (the order `np.lexsort((-h, g, key))` gives; one stable sort by key, a counting
    sort where the keys are dense as robot pairs are, and one per group in `_front_grouped`)."""
    key = np.asarray(key, dtype=np.int64)
    if len(key) == 0:
        return np.zeros(0, dtype=bool)
    size = int(key.max()) + 1
    if key.min() >= 0 and size <= 4 * len(key) + 4096:  # a counting sort (robot pairs)
        order = group_by_key(key, size, np.arange(len(key), dtype=np.int64))[1]
    else:
        order = np.argsort(key, kind="stable")
    keep = np.zeros(len(key), dtype=bool)
    keep[order] = _front_grouped(
        key[order],
        np.ascontiguousarray(h[order], dtype=np.float64),
        np.ascontiguousarray(g[order], dtype=np.float64),
    )
    return keep


_SMALL_GROUP = 32  # `_front_grouped` sorts groups up to this size by insertion


@njit(cache=True)
def _group_front(h, g, order, keep):  # pragma: no cover - compiled
    """One group's rows (h, g in input order): by g ascending then h descending (stable),
    keep[q] for each row whose h beats every h before it. Groups of up to `_SMALL_GROUP`
    rows (nearly all: 12 on average at 1,000 robots) are sorted by insertion in `order` (a
    buffer of that size), larger ones by two stable argsorts."""
    m = len(h)
    if m <= _SMALL_GROUP:
        for p in range(m):  # insertion: stable, by (g, -h)
            at = p
            while at > 0 and (
                g[order[at - 1]] > g[p] or (g[order[at - 1]] == g[p] and h[order[at - 1]] < h[p])
            ):
                order[at] = order[at - 1]
                at -= 1
            order[at] = p
        by_g = order[:m]
    else:
        by_h = np.argsort(-h, kind="mergesort")
        by_g = by_h[np.argsort(g[by_h], kind="mergesort")]
    best = -np.inf
    for p in by_g:
        if h[p] > best:
            keep[p] = True
            best = h[p]


@njit("boolean[::1](int64[::1], float64[::1], float64[::1])", cache=True)
def _front_grouped(key, h, g):  # pragma: no cover - compiled
    """Grouped by key: in each group, the rows `_group_front` keeps."""
    keep = np.zeros(len(key), dtype=np.bool_)
    order = np.empty(_SMALL_GROUP, dtype=np.int64)
    i = 0
    while i < len(key):
        j = i + 1
        while j < len(key) and key[j] == key[i]:
            j += 1
        _group_front(h[i:j], g[i:j], order, keep[i:j])
        i = j
    return keep


@njit(cache=True)
def _box_front(robot, lo, hi, first, n):  # pragma: no cover - compiled
    """`pareto_front` of the boxes' dependencies (`Passings.arcs`: source robot
    robot[x, first[x]] reaching hi[x, first[x]], target robot the other side's, gate its lo)
    grouped by (source, target) robot pair, read through `first` in one pass: (keep mask,
    then the kept dependencies' source robot, h, target robot, g in box order, and their
    indices by pair, each pair's by g: `implied_through_one_robot`'s `by_pair`). The pairs
    by two stable counting sorts (target, then source: input order inside a pair, as the
    counting sort by src * n + dst), with no per-box key, h or g array (1.5 M boxes: each
    such array is 12 MB of fresh memory)."""
    nb = len(first)
    by_target = np.empty(nb, dtype=np.int32)
    order = np.empty(nb, dtype=np.int32)
    for side, source, target in (
        (1, np.arange(nb).astype(np.int32), by_target),
        (0, by_target, order),
    ):
        fill = np.zeros(n + 1, dtype=np.int64)
        for x in range(nb):
            fill[robot[x, first[x] ^ side] + 1] += 1
        for r in range(n):
            fill[r + 1] += fill[r]
        for k in range(nb):
            x = source[k]
            c = robot[x, first[x] ^ side]
            target[fill[c]] = x
            fill[c] += 1
    keep = np.zeros(nb, dtype=np.bool_)
    pair_rank = np.empty(nb, dtype=np.int32)  # the kept boxes by pair, then g
    n_kept = 0
    scratch = np.empty(_SMALL_GROUP, dtype=np.int64)
    h_of, g_of = np.empty(_SMALL_GROUP), np.empty(_SMALL_GROUP)
    kept = np.zeros(_SMALL_GROUP, dtype=np.bool_)
    i = 0
    while i < nb:
        x = order[i]
        pair_src, pair_dst = robot[x, first[x]], robot[x, 1 - first[x]]
        j = i + 1
        while (
            j < nb
            and robot[order[j], first[order[j]]] == pair_src
            and (robot[order[j], 1 - first[order[j]]] == pair_dst)
        ):
            j += 1
        if j - i > len(h_of):
            h_of, g_of = np.empty(2 * (j - i)), np.empty(2 * (j - i))
            kept = np.zeros(2 * (j - i), dtype=np.bool_)
        for q in range(j - i):
            x = order[i + q]
            h_of[q], g_of[q] = hi[x, first[x]], lo[x, 1 - first[x]]
            kept[q] = False
        _group_front(h_of[: j - i], g_of[: j - i], scratch, kept[: j - i])
        first_kept = n_kept
        for q in range(j - i):  # the pair's kept boxes by g (their h grows with it)
            keep[order[i + q]] = kept[q]
            if kept[q]:
                at = n_kept
                while at > first_kept and g_of[pair_rank[at - 1]] > g_of[q]:
                    pair_rank[at] = pair_rank[at - 1]
                    at -= 1
                pair_rank[at] = q
                n_kept += 1
        for t in range(first_kept, n_kept):
            pair_rank[t] = order[i + pair_rank[t]]
        i = j
    src, dst = np.empty(n_kept, dtype=np.int64), np.empty(n_kept, dtype=np.int64)
    h, g = np.empty(n_kept), np.empty(n_kept)
    rank_of = by_target  # free again: a kept box's index among the kept ones
    m = 0
    for x in range(nb):
        if keep[x]:
            f = first[x]
            src[m], h[m], dst[m], g[m] = robot[x, f], hi[x, f], robot[x, 1 - f], lo[x, 1 - f]
            rank_of[x] = m
            m += 1
    by_pair = np.empty(n_kept, dtype=np.int64)
    for t in range(n_kept):
        by_pair[t] = rank_of[pair_rank[t]]
    return keep, src, h, dst, g, by_pair


def _actions(n, lengths, src, h, dst, g):
    """Per robot the sorted distinct action boundaries (0, the path length, every arc a
    dependency names on it), and the dependencies as (before, after) (E, 2): the action that
    ends at h and the one that starts at g."""
    owner = np.concatenate([src, dst, np.arange(n), np.arange(n)]).astype(np.int64)
    arcs = np.concatenate([h, g, np.zeros(n), lengths]).astype(np.float64)
    uniq, start_of, local = distinct_per_robot(n, owner, arcs)
    bounds = tuple(uniq[start_of[r] : start_of[r + 1]] for r in range(n))
    e = len(src)
    before = np.column_stack([src, local[:e] - 1]).astype(np.int64).reshape(-1, 2)
    after = np.column_stack([dst, local[e : 2 * e]]).astype(np.int64).reshape(-1, 2)
    return bounds, before, after


def node_index(bounds: tuple[np.ndarray, ...]):
    """(offset, robot of each action, its index on its robot) of the actions numbered robot by
    robot."""
    sizes = np.array([len(b) - 1 for b in bounds], dtype=np.int64)
    offset = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    robot_of = np.repeat(np.arange(len(sizes)), sizes).astype(np.int64)
    index_of = (np.arange(int(offset[-1])) - offset[robot_of]).astype(np.int64)
    return offset, robot_of, index_of


def acyclic(bounds: tuple[np.ndarray, ...], before: np.ndarray, after: np.ndarray) -> bool:
    """Whether the actions' chains and the dependencies have no cycle (no deadlock)."""
    offset, robot_of, _ = node_index(bounds)
    u = (offset[before[:, 0]] + before[:, 1]).astype(np.int64)
    v = (offset[after[:, 0]] + after[:, 1]).astype(np.int64)
    return _topological(int(offset[-1]), offset, robot_of, u, v) is not None


class CyclicGraph(ValueError):
    """The dependencies close a cycle with the robots' chains of actions (a deadlock)."""


def transitive_redundant(
    bounds: tuple[np.ndarray, ...],
    before: np.ndarray,
    after: np.ndarray,
    finish: np.ndarray,
    cap: int = SEARCH_CAP,
    start: np.ndarray | None = None,
) -> np.ndarray:
    """Mask of the dependencies that the others imply with the robots' chains of actions (the
    transitive reduction of an acyclic graph). Those a path through one third robot implies are
    found first by merging sorted lists (`implied_through_one_robot`: 98 % of the redundant
    ones on the 1,000-robot plans, a third of the searches' visits saved). For each other
    dependency u -> x, a search from both ends, a
    step on the side with the smaller frontier each time, not through u -> x: backwards from x
    over what must be finished before x starts, forwards from u over what may start only after
    u; it succeeds where they meet, or where the backward one reaches u's robot at or after u,
    or the forward one x's robot at or before x. It fails once either side has nothing left:
    that side's set is complete. The plan's own times prune both (along any path the plan's
    times grow): backwards, a node the plan started (`start`; else finished, `finish`) before u
    finished cannot be reached from u; forwards, a node the plan finished after x started cannot
    reach x; and so do interval labels (`_interval_labels`): a node whose label does not nest in
    u's (x's in its) is not reachable from u (does not reach x). A search that visits more than
    `cap` nodes keeps its dependency (a redundant dependency kept is only one more wait;
    `graph_of` counts them in its stats as `searches_cut_short`); none is on the 1,000-robot
    plans measured, so the graph is the transitive reduction, whatever the order of the boxes.
    `CyclicGraph` if the graph has a cycle (found by the labels' first traversal)."""
    return _reduction(bounds, before, after, finish, cap, start)[0]


def _reduction(bounds, before, after, finish, cap, start, by_pair=None) -> tuple[np.ndarray, int]:
    """`transitive_redundant`'s mask and the number of its searches cut short."""
    offset, robot_of, index_of = node_index(bounds)
    u = (offset[before[:, 0]] + before[:, 1]).astype(np.int64)
    v = (offset[after[:, 0]] + after[:, 1]).astype(np.int64)
    n_nodes = int(offset[-1])
    edge_ids = np.arange(len(u), dtype=np.int64)
    in_ptr, into = group_by_key(v, n_nodes, edge_ids)  # CSR by target, then by source
    out_ptr, out_of = group_by_key(u, n_nodes, edge_ids)
    finish = np.ascontiguousarray(finish, dtype=np.float64)
    start = finish if start is None else np.ascontiguousarray(start, dtype=np.float64)
    # 32-bit ids where they fit (less memory to fetch)
    width = np.int32 if max(n_nodes, len(u)) < 2**31 - 1 else np.int64
    low, rank = (np.empty((n_nodes, REACH_LABELS), dtype=width) for _ in range(2))
    if _interval_labels(offset, robot_of, out_ptr, v[out_of], low, rank):
        raise CyclicGraph("the dependencies and the robots' chains of actions close a cycle")
    node = np.empty((n_nodes + 1, _NODE_COLUMNS), dtype=width)
    _fill_records(node, offset, robot_of, index_of, in_ptr, out_ptr, low, rank, start, finish)
    edges = [a.astype(width) for a in (u[into], v[out_of], u, v)]
    redundant = implied_through_one_robot(len(bounds), before, after, by_pair)
    capped = _implied(node, *edges, redundant, int(cap))
    return redundant, int(capped)


def implied_through_one_robot(
    n_robots: int, before: np.ndarray, after: np.ndarray, by_pair: np.ndarray | None = None
) -> np.ndarray:
    """Mask of the dependencies (E, 2) [robot, action] `before` -> `after` that a path through
    one third robot implies (`_two_hop`): a subset of those the transitive reduction drops,
    and on the dependencies of a pairwise front all that one third robot implies. `by_pair`:
    the dependencies' indices by (source robot, target robot), each pair's by action (what
    `_box_front` gives), else the pass sorts them."""
    width = np.int32 if len(before) < 2**31 - 1 else np.int64
    columns = (np.ascontiguousarray(c, dtype=width) for c in (*before.T, *after.T))
    given = np.zeros(0, dtype=np.int64) if by_pair is None else by_pair
    return _two_hop(n_robots, *columns, np.ascontiguousarray(given, dtype=np.int64))


@njit(cache=True)
def _by_pair(n, sa, sb):  # pragma: no cover - compiled
    """The dependencies' indices by (sa, sb), input order inside a pair: two stable counting
    sorts (by sb, then by sa)."""
    e_count = len(sa)
    by_target = np.empty(e_count, dtype=sa.dtype)
    order = np.empty(e_count, dtype=sa.dtype)
    for keys, source, target in (
        (sb, np.arange(e_count).astype(sa.dtype), by_target),
        (sa, by_target, order),
    ):
        fill = np.zeros(n + 1, dtype=np.int64)
        for e in range(e_count):
            fill[keys[e] + 1] += 1
        for r in range(n):
            fill[r + 1] += fill[r]
        for k in range(e_count):
            e = source[k]
            target[fill[keys[e]]] = e
            fill[keys[e]] += 1
    return order


@njit(cache=True)
def _pair_table(n, sa, ia, sb, ib, given):  # pragma: no cover - compiled
    """The dependencies (source robot `sa`, action `ia`; target robot `sb`, action `ib`) grouped
    by robot pair: (order, table), `order` the dependencies by (sa, sb), then (ia, ib) inside a
    pair, `table` a row per pair [sa, sb, start, stop, first ia, last ia, first ib, last ib,
    monotone] over `order` (monotone: ia and ib never decrease along the pair's order, as in
    a pairwise front). `given`: such an order if the caller has one (`_box_front`'s), used
    as it is when it is by (sa, sb) (a pair whose actions it does not sort is only taken for
    not monotone); else (empty) two stable counting sorts, then an insertion sort per pair (5
    a pair on average at 1,000 robots; a stable argsort above `_SMALL_GROUP`)."""
    e_count = len(sa)
    grouped = len(given) == e_count
    for k in range(1, e_count if grouped else 0):
        x, y = given[k - 1], given[k]
        if sa[x] > sa[y] or (sa[x] == sa[y] and sb[x] > sb[y]):
            grouped = False
            break
    order = given.astype(sa.dtype) if grouped else _by_pair(n, sa, sb)
    n_pairs = 0
    for k in range(e_count):
        if k == 0 or sa[order[k]] != sa[order[k - 1]] or sb[order[k]] != sb[order[k - 1]]:
            n_pairs += 1
    table = np.empty((n_pairs, 9), dtype=sa.dtype)
    p, k = 0, 0
    while k < e_count:
        stop = k + 1
        while (
            stop < e_count and sa[order[stop]] == sa[order[k]] and sb[order[stop]] == sb[order[k]]
        ):
            stop += 1
        if grouped:
            pass  # the caller's order inside the pair
        elif stop - k > _SMALL_GROUP:  # a long pair: one stable sort by (ia, ib)
            members = order[k:stop].copy()
            ranks = ia[members].astype(np.int64) * (np.int64(ib.max()) + 1) + ib[members]
            order[k:stop] = members[np.argsort(ranks, kind="mergesort")]
        short = not grouped and stop - k <= _SMALL_GROUP
        for m in range(k + 1, stop if short else k):  # insertion (short pairs)
            e, at = order[m], m
            while at > k and (
                ia[order[at - 1]] > ia[e]
                or (ia[order[at - 1]] == ia[e] and ib[order[at - 1]] > ib[e])
            ):
                order[at] = order[at - 1]
                at -= 1
            order[at] = e
        monotone = 1
        for m in range(k + 1, stop):
            if ib[order[m]] < ib[order[m - 1]] or ia[order[m]] < ia[order[m - 1]]:
                monotone = 0
        first, last = order[k], order[stop - 1]
        table[p, 0], table[p, 1], table[p, 2], table[p, 3] = sa[first], sb[first], k, stop
        table[p, 4], table[p, 5], table[p, 6], table[p, 7] = (
            ia[first],
            ia[last],
            ib[first],
            ib[last],
        )
        table[p, 8] = monotone
        p += 1
        k = stop
    return order, table


@njit(cache=True)
def _two_hop(n, sa, ia, sb, ib, given):  # pragma: no cover - compiled
    """Mask of the dependencies implied through one third robot: A's action a before B's b
    (robot pair A -> B) goes when some C has a dependency from A's a' >= a to C's c1 and one
    from C's c2 >= c1 to B's b' <= b (a path along A's chain, C's and B's). Where a pair's
    dependencies grow in both actions (a pairwise front), the least c1 is that of the first
    a' >= a and the greatest c2 that of the last b' <= b, so each triangle of pairs is one
    merge of their sorted lists; pairs that do not grow so are left to the search. The pairs
    into B are marked by their source robot, then the pairs out of each A into B are matched
    against the marks; a triangle that cannot imply any of A -> B's dependencies (by the
    pairs' first and last actions) is skipped. Sound on any graph: every dependency it marks
    has the path it names, which avoids the dependency itself (C is neither A nor B)."""
    order, table = _pair_table(n, sa, ia, sb, ib, given)
    a_of, b_of = ia[order], ib[order]
    n_pairs = len(table)
    out_ptr = np.zeros(n + 1, dtype=np.int64)
    in_ptr = np.zeros(n + 1, dtype=np.int64)
    for p in range(n_pairs):
        out_ptr[table[p, 0] + 1] += 1
        in_ptr[table[p, 1] + 1] += 1
    for r in range(n):
        out_ptr[r + 1] += out_ptr[r]
        in_ptr[r + 1] += in_ptr[r]
    partner = table[:, 1].copy()  # pairs are by (sa, sb): those out of A are contiguous
    fill = in_ptr[:-1].copy()
    into = np.empty(n_pairs, dtype=np.int64)
    for p in range(n_pairs):
        into[fill[table[p, 1]]] = p
        fill[table[p, 1]] += 1
    mark = np.full(n, -1, dtype=np.int64)
    via = np.empty(n, dtype=np.int64)
    found = np.zeros(len(sa), dtype=np.bool_)
    for b_robot in range(n):
        for k in range(in_ptr[b_robot], in_ptr[b_robot + 1]):
            q = into[k]
            if table[q, 8]:
                mark[table[q, 0]] = b_robot
                via[table[q, 0]] = q
        for k in range(in_ptr[b_robot], in_ptr[b_robot + 1]):
            p = into[k]
            if not table[p, 8]:
                continue
            left = table[p, 3] - table[p, 2]
            for i in range(out_ptr[table[p, 0]], out_ptr[table[p, 0] + 1]):
                if mark[partner[i]] != b_robot or not table[i, 8]:
                    continue
                q = via[partner[i]]  # A -> C is pair i, C -> B pair q
                if i == p or q == p:  # C is A or B (a dependency within one robot)
                    continue
                if (
                    table[i, 5] < table[p, 4]
                    or table[q, 6] > table[p, 7]
                    or table[i, 6] > table[q, 5]
                ):
                    continue
                x, x_end = table[i, 2], table[i, 3]
                y_first, y_end = table[q, 2], table[q, 3]
                y = y_first - 1
                for m in range(table[p, 2], table[p, 3]):
                    while x < x_end and a_of[x] < a_of[m]:
                        x += 1
                    if x == x_end:
                        break
                    while y + 1 < y_end and b_of[y + 1] <= b_of[m]:
                        y += 1
                    if y >= y_first and b_of[x] <= a_of[y] and not found[order[m]]:
                        found[order[m]] = True
                        left -= 1
                if left == 0:
                    break
    return found


# One record per action for the searches (every field a visit reads, in one 64-byte line at
# 32-bit ids: 1.6x faster searches than one array per field): robot, index, down, up, in_ptr,
# backward stamp, out_ptr, forward stamp, REACH_LABELS lows and ranks, then start and finish
# (float64 in the last 16 bytes).
_LOW = 8
_NODE_COLUMNS = _LOW + 2 * REACH_LABELS + 4


@njit(cache=True, inline="always")
def _may_reach(node, a, b, k):  # pragma: no cover - compiled
    """Whether the k interval labels (`_interval_labels`, in the search records) let action a
    reach action b: a's intervals nest b's in every traversal (a necessary condition)."""
    nested = True
    for t in range(k):
        if node[a, _LOW + t] > node[b, _LOW + t]:
            nested = False
        if node[b, _LOW + k + t] > node[a, _LOW + k + t]:
            nested = False
    return nested


@njit(cache=True)
def _interval_labels(offset, robot_of, out_ptr, out_dst, low, rank):  # pragma: no cover - compiled
    """GRAIL labels (Yildirim, Chaoji, Zaki, VLDB 2010) of the actions' graph (chains and
    dependencies): per depth-first traversal t, rank[y, t] is y's post-order number and
    low[y, t] the least rank below y, so y reaches z only if low[y] <= low[z] and
    rank[z] <= rank[y] in every traversal. Traversals differ in their root order (ascending,
    descending) and the child each node starts at. Written into `low` and `rank` (n, k)
    (allocated by the caller, 32-bit where the actions fit: the traversals' memory).
    Returns whether the graph has a cycle (an edge to a node still on the first traversal's
    stack; the labels mean nothing then): the check `acyclic` makes, for free."""
    n, k = low.shape
    cycle = False
    for y in range(n):
        rank[y, 0] = -1  # not finished: on the stack once seen
    seen = np.zeros(n, dtype=low.dtype)
    stack = np.empty(n, dtype=low.dtype)
    slot = np.zeros(n, dtype=low.dtype)
    for t in range(k):
        counter = 0
        for q in range(n):
            root = q if t % 2 == 0 else n - 1 - q
            if seen[root] == t + 1:
                continue
            seen[root] = t + 1
            slot[root] = 0
            low[root, t] = n
            stack[0] = root
            top = 1
            while top > 0:
                y = stack[top - 1]
                dependents = out_ptr[y + 1] - out_ptr[y]
                degree = dependents + (1 if y + 1 != offset[robot_of[y] + 1] else 0)
                if slot[y] < degree:
                    j = (slot[y] + y * (2 * t + 1) + 7919 * t) % degree
                    slot[y] += 1
                    z = out_dst[out_ptr[y] + j] if j < dependents else y + 1
                    if seen[z] != t + 1:
                        seen[z] = t + 1
                        slot[z] = 0
                        low[z, t] = n
                        stack[top] = z
                        top += 1
                    else:
                        if t == 0 and rank[z, 0] < 0:  # z is still on the stack
                            cycle = True
                        if low[z, t] < low[y, t]:
                            low[y, t] = low[z, t]
                    continue
                rank[y, t] = counter
                low[y, t] = min(low[y, t], counter)
                counter += 1
                top -= 1
                if top > 0 and low[y, t] < low[stack[top - 1], t]:
                    low[stack[top - 1], t] = low[y, t]
    return cycle


@njit(cache=True)
def _fill_records(
    node, offset, robot_of, index_of, in_ptr, out_ptr, low, rank, start, finish
):  # pragma: no cover - compiled
    """`_implied`'s records, row by row (one pass over the 64-byte rows, not one per field),
    with the chain steps: per action the nearest earlier action of its robot that is the
    target of a dependency (`down`) and the nearest later one that is the source of one
    (`up`), -1 where none."""
    times = node.view(np.float64)
    t0 = times.shape[1] - 2
    k = low.shape[1]
    for y in range(node.shape[0]):
        node[y, 4], node[y, 6] = in_ptr[y], out_ptr[y]
        node[y, 5], node[y, 7] = -1, -1  # the searches' stamps
        if y == len(robot_of):  # the row that closes the CSR pointers
            continue
        node[y, 0], node[y, 1] = robot_of[y], index_of[y]
        for t in range(k):
            node[y, _LOW + t], node[y, _LOW + k + t] = low[y, t], rank[y, t]
        times[y, t0], times[y, t0 + 1] = start[y], finish[y]
    for r in range(len(offset) - 1):
        target = -1
        for y in range(offset[r], offset[r + 1]):
            node[y, 2] = target
            if in_ptr[y + 1] > in_ptr[y]:
                target = y
        source = -1
        for y in range(offset[r + 1] - 1, offset[r] - 1, -1):
            node[y, 3] = source
            if out_ptr[y + 1] > out_ptr[y]:
                source = y


@njit(cache=True)
def _implied(node, in_src, out_dst, u, v, redundant, cap):  # pragma: no cover - compiled
    """`transitive_redundant`'s searches: marks in `redundant` (on entry the dependencies
    `_two_hop` found, not searched again) and returns the number of searches cut short.
    `node` holds one record per action (`_NODE_COLUMNS`; its in_ptr and out_ptr columns have
    one row more); `in_src` / `out_dst` the source / target action of each dependency in the
    CSR order of its target / source. Stamps (columns 5 and 7, -1 at first) are the
    dependency's index; `back`, `fore` the stacks. Along a chain the search steps to the nearest
    action that has dependencies to follow (`_fill_records`): a path that runs along a robot's
    chain enters it at a dependency's target and leaves it at a dependency's source, so both
    searches still stamp the nodes where two paths meet. The dependency u -> x itself is left
    out by its ends (no two dependencies join the same two actions). (The pushes are written
    out: as inlined helpers the kernel ran 4x slower.)"""
    times = node.view(np.float64)
    t0 = times.shape[1] - 2  # start; finish is t0 + 1
    k = REACH_LABELS
    back = np.empty(node.shape[0], dtype=node.dtype)
    fore = np.empty(node.shape[0], dtype=node.dtype)
    capped = 0
    for e in range(len(u)):
        if redundant[e]:  # `_two_hop` found its path
            continue
        x, w = v[e], u[e]
        a_robot, a_index, floor = node[w, 0], node[w, 1], times[w, t0 + 1] - PLAN_TOL
        b_robot, b_index, ceiling = node[x, 0], node[x, 1], times[x, t0] + PLAN_TOL
        node[x, 5] = e
        node[w, 7] = e
        nb = 0
        z = node[x, 2]
        if z >= 0:
            node[z, 5] = e
            back[nb] = z
            nb += 1
        for q in range(node[x, 4], node[x + 1, 4]):
            z = in_src[q]
            if z != w and node[z, 5] != e:
                node[z, 5] = e
                back[nb] = z
                nb += 1
        nf = 0
        z = node[w, 3]
        if z >= 0:
            node[z, 7] = e
            fore[nf] = z
            nf += 1
        for q in range(node[w, 6], node[w + 1, 6]):
            z = out_dst[q]
            if z != x and node[z, 7] != e:
                node[z, 7] = e
                fore[nf] = z
                nf += 1
        visits = 0
        while nb > 0 and nf > 0:
            if visits >= cap:
                capped += 1
                break
            visits += 1
            if nb <= nf:
                nb -= 1
                y = back[nb]
                if node[y, 0] == a_robot:
                    if node[y, 1] >= a_index:
                        redundant[e] = True
                        break
                    continue
                if node[y, 7] == e:
                    redundant[e] = True
                    break
                if times[y, t0] < floor:
                    continue
                if not _may_reach(node, w, y, k):
                    continue
                z = node[y, 2]
                if z >= 0 and node[z, 5] != e:
                    node[z, 5] = e
                    back[nb] = z
                    nb += 1
                for q in range(node[y, 4], node[y + 1, 4]):
                    z = in_src[q]
                    if node[z, 5] != e:
                        node[z, 5] = e
                        back[nb] = z
                        nb += 1
            else:
                nf -= 1
                y = fore[nf]
                if node[y, 0] == b_robot:
                    if node[y, 1] <= b_index:
                        redundant[e] = True
                        break
                    continue
                if node[y, 5] == e:
                    redundant[e] = True
                    break
                if times[y, t0 + 1] > ceiling:
                    continue
                if not _may_reach(node, y, x, k):
                    continue
                z = node[y, 3]
                if z >= 0 and node[z, 7] != e:
                    node[z, 7] = e
                    fore[nf] = z
                    nf += 1
                for q in range(node[y, 6], node[y + 1, 6]):
                    z = out_dst[q]
                    if node[z, 7] != e:
                        node[z, 7] = e
                        fore[nf] = z
                        nf += 1
    return capped


def _topological(n_nodes, offset, robot_of, u, v) -> np.ndarray | None:
    order = _kahn(n_nodes, offset, robot_of, u, v)
    return order if len(order) == n_nodes else None


@njit("int64[::1](int64, int64[::1], int64[::1], int64[::1], int64[::1])", cache=True)
def _kahn(n_nodes, offset, robot_of, u, v):  # pragma: no cover - compiled
    """A topological order of the actions (chains plus dependencies); shorter on a cycle."""
    indeg = np.zeros(n_nodes, dtype=np.int64)
    for e in range(len(v)):
        indeg[v[e]] += 1
    for x in range(n_nodes):
        if x != offset[robot_of[x]]:
            indeg[x] += 1
    out_ptr = np.zeros(n_nodes + 1, dtype=np.int64)
    for e in range(len(u)):
        out_ptr[u[e] + 1] += 1
    for x in range(n_nodes):
        out_ptr[x + 1] += out_ptr[x]
    fill = out_ptr[:-1].copy()
    out = np.empty(len(u), dtype=np.int64)
    for e in range(len(u)):
        out[fill[u[e]]] = v[e]
        fill[u[e]] += 1
    stack = np.empty(n_nodes, dtype=np.int64)
    top = 0
    for x in range(n_nodes):
        if indeg[x] == 0:
            stack[top] = x
            top += 1
    order = np.empty(n_nodes, dtype=np.int64)
    done = 0
    while top > 0:
        top -= 1
        x = stack[top]
        order[done] = x
        done += 1
        last = offset[robot_of[x] + 1] - 1
        if x < last:
            indeg[x + 1] -= 1
            if indeg[x + 1] == 0:
                stack[top] = x + 1
                top += 1
        for k in range(out_ptr[x], out_ptr[x + 1]):
            y = out[k]
            indeg[y] -= 1
            if indeg[y] == 0:
                stack[top] = y
                top += 1
    return order[:done].copy()

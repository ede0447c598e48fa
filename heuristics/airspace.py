"""3-D path choice for drones in an airspace (DESIGN §15), and the plan `stsf-lns` flies there.

A transition's straight lines fail in two ways: a drone's line passes another drone's start or
goal (the precedence graph of DESIGN §7 then orders the two; in a cycle no schedule exists), or
lines cross so that drones wait for each other. In an airspace (`Instance.airspace`) drones may
take other paths, each leg under its own speed limit and at rest at every vertex:

- *Landing approach* (`landing_path`): a drone whose line passes low over other drones' goals
  ends with a vertical descent onto its own goal from `approach_height` above it (1.2 x the
  safety distance), so no other path comes near a goal on the ground any more; taken where
  the column above the goal is clear. *Lift-off* (`lift_off_path`) is its mirror at the start.
- *Altitude layer* (`layer_paths`): across at the start's altitude, then straight down (or
  up) onto the goal, or the reverse; *lift-and-cross*: up above both ends, across, down.
- *Side step* (`side_step_path`): a leg that passes another drone's start or goal is bent
  around it at one new vertex, the direction (sideways, up, down) chosen for the least time.
- *Glide* (`glide_paths`): a line steeper than the ratio of the vertical to the horizontal
  speed limit (so held to the vertical one) crosses at that slope, under the horizontal limit
  with the vertical one not binding, and drops the rest of the height straight onto its goal:
  alone as fast as the line but for one stop, and out of the column of drones it started in.
- *Waypoint* (`waypoint_paths`): two legs through a point off the straight line, sideways or
  in its vertical plane; tried by the re-routing on the drones the latest one waits for.
- *Shared layers* (`layered_paths`): every drone straight up or down to one of a few layers
  above and below every start and goal, across, and straight onto its goal; the fallback
  where every set of detours leaves a drone of a cycle without a flight (a scramble, every
  goal another drone's start), flown with a drone that finds no flight moved before the
  drone it must precede (`Flights.schedule_repaired`).

`choose_paths` measures every candidate by the other drones' starts and goals it passes
(each one an order the precedence graph imposes, and a wait) and by its own flight alone:
a drone whose line passes some takes the detour that passes the fewest, where that is fewer
and its flight stays within the straight-line bound; then side steps (and the end detours)
on the precedence cycles that remain, until none is left. `airspace_plan` flies the paths of
four such choices (PATH_SETS, the last one every steep passing drone on its glide; heuristics/flights.py: exact motions, earliest arrivals in
priority order), keeps the earliest, re-routes single drones along the chain of waits of
the latest one (`waypoint_paths` off straight lines, other shared layers; `_Reroute`),
improves it by the ordering evolution, and returns the
plan with the path every re-routed drone follows; its lower bound is the straight-line bound
of the assignment.

The phase needs an instance with an airspace and the run's clock (and stop rule); it returns
a `PlanResult` (status, trajectories with the re-routed paths, the straight-line bound, stats
"start": "airspace flights") or None when no plan came out, and builds nothing the rest of
`stsf-lns` uses: it can sit anywhere before the box-model search.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ..planners.base import WORK_RATES, Clock, Halt, PlanResult, Status, Termination
from ..planners.geometry import point_segment_distance
from ..planners.instance import Instance, direction_speed_limit, rest_to_rest_time
from ..planners.stopping import Progress, rt_halt
from ..planners.trajectory import Trajectory
from .flights import LARGE_FLEET, Flights, flight_slice_factor
from .ordering import EvolutionHalt

APPROACH_FACTOR = 1.2  # a landing approach starts this many safety distances above the goal
STEP_MARGIN = 1.05  # a side step clears the point it avoids by this factor of the distance
STEP_GROWTH = 1.4  # ... grown by this factor while a new leg still passes too close
STEP_TRIES = 6
CYCLE_ROUNDS = 12  # rounds of side steps on precedence cycles before giving up
# moves of a drone of a cycle before the drones it must precede, on the shared layers (the
# detour sets are flown without: none of them was rescued, b-wall-home's "all", the scramble's
# four sets at 64 and 400 moves, and their failing flights took longer)
REPAIRS = 64
LAYER_REACH = 2.0  # a shared layer keeps a drone's flight alone within this many bounds
EVOLUTION_PATIENCE = 20  # ordering-evolution steps without a gain before the search ends
GLIDE_SLOPE = 0.98  # a glide's slope, of the vertical over the horizontal speed limit
GROUND = 0.0  # the lowest altitude of a shared layer is its spacing above this (a show's ground)
# The re-routing of single drones on the chain of waits of the latest one (`_Reroute`): where a
# waypoint sits along a straight line, and how far off it (in safety distances: more than one,
# so that two drones sent different ways come apart). Only up to LARGE_FLEET drones: every
# move re-flies the whole fleet.
WAYPOINT_SHARES = (0.2, 0.4, 0.6)
WAYPOINT_OFFSETS = (4.0 / 3.0, 7.0 / 3.0)


# ----------------------------------------------------------------------------- candidate paths


def _close(a: np.ndarray, b: np.ndarray) -> bool:
    """np.allclose(a, b) for a few coordinates, without its overhead (40 us a call: 4 s of
    the path choice at 20,000 drones)."""
    return all(
        abs(x - y) <= 1e-8 + 1e-5 * abs(y) for x, y in zip(a.tolist(), b.tolist(), strict=True)
    )


def approach_height(instance: Instance) -> float:
    """How far above its goal a landing approach starts: 1.2 x the largest safety distance."""
    return APPROACH_FACTOR * 2.0 * max(r.radius for r in instance.robots)


def landing_path(start: np.ndarray, goal: np.ndarray, height: float) -> np.ndarray | None:
    """start -> `height` above the goal -> the goal, or None when the start is not above that."""
    top = goal + np.array([0.0, 0.0, height])
    if start[2] <= top[2] or _close(start[:2], goal[:2]):
        return None
    return np.array([start, top, goal])


def lift_off_path(start: np.ndarray, goal: np.ndarray, height: float) -> np.ndarray | None:
    """The start -> `height` above it -> the goal, or None when the goal is not above that."""
    top = start + np.array([0.0, 0.0, height])
    if goal[2] <= top[2] or _close(start[:2], goal[:2]):
        return None
    return np.array([start, top, goal])


def _perpendiculars(u: np.ndarray, away: np.ndarray) -> list[np.ndarray]:
    """Unit directions perpendicular to the unit leg direction `u`: away from the point (when
    it is off the line), the two horizontal sides and up and down (each projected off u)."""
    out = []
    for d in (away, np.array([-u[1], u[0], 0.0]), np.array([u[1], -u[0], 0.0])):
        out.append(d)
    out += [np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, -1.0])]
    units = []
    for d in out:
        d = d - np.dot(d, u) * u
        size = float(np.linalg.norm(d))
        if size > 1e-9:
            units.append(d / size)
    return units


def side_step_path(path: np.ndarray, leg: int, point: np.ndarray, reach: float) -> list[np.ndarray]:
    """Paths that bend leg `leg` of `path` around `point` at one new vertex so that both new
    legs keep at least `reach` from it: one per direction of `_perpendiculars` that works."""
    a, b = path[leg], path[leg + 1]
    delta = b - a
    u = delta / np.linalg.norm(delta)
    s = float(np.clip(np.dot(point - a, u), 0.0, np.linalg.norm(delta)))
    closest = a + s * u
    out = []
    for n in _perpendiculars(u, closest - point):
        offset = reach * STEP_MARGIN
        for _ in range(STEP_TRIES):
            w = point + (closest - point) - np.dot(closest - point, n) * n + n * offset
            near = point_segment_distance(point[None], np.array([a, w]), np.array([w, b]))
            if near.min() >= reach * (1 + 1e-6):
                out.append(np.vstack([path[: leg + 1], w, path[leg + 1 :]]))
                break
            offset *= STEP_GROWTH
    return out


# ----------------------------------------------------------------------------- choice


@dataclass
class PathChoice:
    """The paths chosen (robot index -> path) and why (counts per kind of detour)."""

    paths: dict[int, np.ndarray] = field(default_factory=dict)
    kinds: dict[int, str] = field(default_factory=dict)
    cycle_rounds: int = 0
    acyclic: bool = True

    def counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for kind in self.kinds.values():
            out[kind] = out.get(kind, 0) + 1
        return out


class _Endpoints:
    """Every start and goal of an instance in a k-d tree, to ask which lie near a segment: the
    segment is sampled at most 2 `reach` apart, so a point within `reach` of it lies within
    sqrt(2) reach of a sample (small balls: a long leg in one ball would hold thousands)."""

    def __init__(self, instance: Instance) -> None:
        self.points = np.array([p for r in instance.robots for p in (r.start, r.goal)])
        self.owner = np.repeat(np.arange(instance.n), 2)  # point 2k is robot k's start
        self.tree = cKDTree(self.points)
        self.r_max = max(r.radius for r in instance.robots)

    def pairs(self, a: np.ndarray, b: np.ndarray, reach, but) -> tuple:
        """(segment index, endpoint index) of every endpoint of a robot other than `but`
        closer than `reach` to segment [a_i, b_i] (a, b of shape (L, 3); `reach` and `but`
        one value or one per segment)."""
        a, b = np.atleast_2d(a), np.atleast_2d(b)
        reach = np.broadcast_to(np.asarray(reach, dtype=float), (len(a),))
        but = np.broadcast_to(np.asarray(but, dtype=np.int64), (len(a),))
        spacing = 2.0 * reach
        count = np.maximum(np.ceil(np.linalg.norm(b - a, axis=1) / spacing).astype(int), 1) + 1
        leg = np.repeat(np.arange(len(a)), count)
        share = (np.arange(len(leg)) - np.repeat(np.cumsum(count) - count, count)) / (
            count[leg] - 1
        )
        samples = a[leg] + share[:, None] * (b - a)[leg]
        # a point within reach of the segment is within sqrt(2) reach of a sample; one tree
        # against the other gives the pairs as arrays (a ball query per sample gave a Python
        # list each: 4.4 s for the 27,000 legs of a return home of 20,000 drones)
        near = self.tree.sparse_distance_matrix(
            cKDTree(samples), float(reach.max()) * 1.4143, output_type="ndarray"
        )
        if not len(near):
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        found, seg = near["i"].astype(np.int64), leg[near["j"]]
        key = np.unique(seg * len(self.points) + found)
        seg, found = key // len(self.points), key % len(self.points)
        keep = self.owner[found] != but[seg]
        seg, found = seg[keep], found[keep]
        close = point_segment_distance(self.points[found], a[seg], b[seg]) < reach[seg]
        return seg[close], found[close]

    def near(self, a: np.ndarray, b: np.ndarray, reach: float, but: int) -> np.ndarray:
        """Indices of the endpoints of other robots than `but` closer than `reach` to [a, b]."""
        return self.pairs(a, b, reach, but)[1]

    def count_near(self, a: np.ndarray, b: np.ndarray, reach, but) -> np.ndarray:
        """For every segment [a_i, b_i], how many endpoints of other robots than `but` lie
        closer than `reach` to it."""
        seg, _ = self.pairs(a, b, reach, but)
        return np.bincount(seg, minlength=len(np.atleast_2d(a)))


def layer_paths(start: np.ndarray, goal: np.ndarray, height: float) -> list[tuple[np.ndarray, str]]:
    """Paths that cross at one altitude: at the start's (then straight down or up onto the
    goal), at the goal's (straight up or down first), and lift-and-cross (up `height` above
    both ends, across, down)."""
    if _close(start[:2], goal[:2]):
        return []
    out = []
    for corner in (np.array([goal[0], goal[1], start[2]]), np.array([start[0], start[1], goal[2]])):
        if not (_close(corner, start) or _close(corner, goal)):
            out.append((np.array([start, corner, goal]), "altitude layer"))
    top = max(start[2], goal[2]) + height
    above = [np.array([start[0], start[1], top]), np.array([goal[0], goal[1], top])]
    out.append((np.array([start, *above, goal]), "lift-and-cross"))
    return out


def glide_paths(start: np.ndarray, goal: np.ndarray, ratio: float) -> list[tuple[np.ndarray, str]]:
    """Where a straight line is steeper than `ratio` (the vertical over the horizontal speed
    limit, so its flight is held to the vertical limit): paths that climb or descend at that
    slope on the horizontal crossing (flown at the horizontal limit, the vertical one not
    binding) and fly the rest of the height straight up or down, over the goal or at the
    start: as fast alone as the line but for the stop, and off the line's column."""
    h = float(np.hypot(*(goal[:2] - start[:2])))
    dz = float(goal[2] - start[2])
    if h < 1e-6 or abs(dz) <= ratio * h:
        return []
    rise = math.copysign(ratio * h, dz)
    over_goal = np.array([goal[0], goal[1], start[2] + rise])
    at_start = np.array([start[0], start[1], goal[2] - rise])
    return [(np.array([start, corner, goal]), "glide") for corner in (over_goal, at_start)]


def waypoint_paths(start: np.ndarray, goal: np.ndarray, offsets: Sequence[float]) -> list:
    """Two-leg paths start -> w -> goal through a waypoint w off the straight line: at each
    share of WAYPOINT_SHARES along it, moved by each offset sideways (horizontal, across the
    line) or in the line's vertical plane (across it), either way."""
    delta = goal - start
    side = np.array([-delta[1], delta[0], 0.0])
    if np.linalg.norm(side) < 1e-9:  # a vertical line: any horizontal direction is across it
        side = np.array([1.0, 0.0, 0.0])
    side /= np.linalg.norm(side)
    lift = np.cross(delta / np.linalg.norm(delta), side)
    return [
        np.array([start, start + share * delta + offset * way, goal])
        for share in WAYPOINT_SHARES
        for way in (side, -side, lift, -lift)
        for offset in offsets
    ]


def _path_times(paths: np.ndarray, amax: np.ndarray, airspace) -> np.ndarray:
    """The flights alone (rest to rest on every leg) of paths of one shape (m, vertices, 3)."""
    delta = np.diff(paths, axis=1).reshape(-1, 3)
    speeds = direction_speed_limit(
        delta, airspace.horizontal_speed, airspace.vertical_speed, airspace.speed
    )
    legs = rest_to_rest_time(
        np.linalg.norm(delta, axis=1), speeds, np.repeat(amax, paths.shape[1] - 1)
    )
    return legs.reshape(len(paths), -1).sum(axis=1)


def layer_spacing(instance: Instance) -> float:
    """How far apart the shared layers are, and the lowest above the highest start or goal: a
    drone hovering over a column stays outside every box of the flights' cover with a drone at
    rest at its foot (a box reaches a slice factor of the safety distance beyond it)."""
    reach = 2.0 * max(r.radius for r in instance.robots)
    return reach * (1.0 + flight_slice_factor(instance.n)) * STEP_MARGIN


def layer_levels(instance: Instance, height: float) -> np.ndarray:
    """The altitudes of the shared layers: `height` apart above every start and goal, and below
    them down to `height` over the ground (z = 0, a show's take-off level), as many as a drone
    could climb to and come back from within the straight-line bound at the vertical limit."""
    airspace = instance.airspace
    assert airspace is not None
    ends = np.array([p[2] for r in instance.robots for p in (r.start, r.goal)])
    reach = LAYER_REACH * instance.straight_line_bound()
    count = max(1, int(reach * airspace.vertical_speed / (2 * height)))
    up = ends.max() + height * np.arange(1, count + 1)
    down = ends.min() - height * np.arange(1, count + 1)
    return np.concatenate([up, down[down >= GROUND + height]])


def _layer_graph(starts: np.ndarray, goals: np.ndarray, radii: np.ndarray) -> tuple:
    """Per drone, for `layered_paths`: the drones whose crossings come within the safety
    distance of its own seen from above (`segment_pairs_within`); the drones whose columns
    meet its own (one's goal, seen from above, within the safety distance of the other's
    start: one descends where the other lifts off); and those of both kinds."""
    from ..planners.geometry import segment_pairs_within

    n = len(starts)
    a, b = segment_pairs_within(starts * [1.0, 1.0, 0.0], goals * [1.0, 1.0, 0.0], radii)
    tree = cKDTree(starts[:, :2])
    columns = set()
    for j, near in enumerate(tree.query_ball_point(goals[:, :2], 2.0 * float(radii.max()))):
        for i in near:
            if i != j and np.hypot(*(starts[i, :2] - goals[j, :2])) < radii[i] + radii[j]:
                columns.add((min(i, j), max(i, j)))
    crossing: list[list[int]] = [[] for _ in range(n)]
    column: list[list[int]] = [[] for _ in range(n)]
    both: list[list[int]] = [[] for _ in range(n)]
    for i, j in columns:
        column[i].append(j)
        column[j].append(i)
    for i, j in zip(a.tolist(), b.tolist(), strict=True):
        crossing[i].append(j)
        crossing[j].append(i)
        if (min(i, j), max(i, j)) in columns:
            both[i].append(j)
            both[j].append(i)
    return crossing, column, both


def layered_paths(instance: Instance, height: float) -> dict[int, np.ndarray]:
    """Every drone straight up or down from its start to one of the shared layers
    (`layer_levels`), across, and straight onto its goal. The drones with the longest
    crossings choose first; a drone's layer is one on which its flight alone stays within
    LAYER_REACH x the straight-line bound (the fastest one where none does), not one of a
    drone whose crossing meets its own and whose column meets its own (the two would wait for
    each other there); then the one on the other side of the endpoints (above or below) from
    the drones whose columns meet its own (one lifts off where the other comes down: on
    opposite sides their columns do not cross), then the one with the fewest drones whose
    crossings meet its own, then the fastest. Drones whose crossings meet on one layer wait
    for each other (the flights' search), so a few layers serve a fleet whose every goal is
    another's start (a scramble: a layer of its own for every set of crossing drones took 55
    layers there, 208 s against a bound of 13.4 s). The fallback where a precedence cycle is
    left that no flight gets round."""
    robots, airspace = instance.robots, instance.airspace
    assert airspace is not None
    starts = np.array([r.start for r in robots])
    goals = np.array([r.goal for r in robots])
    crossing, column, both = _layer_graph(starts, goals, np.array([r.radius for r in robots]))
    levels = layer_levels(instance, height)
    most = LAYER_REACH * instance.straight_line_bound()
    layer = np.full(len(robots), -1)
    paths = {}
    moving = [k for k, r in enumerate(robots) if not _close(r.start[:2], r.goal[:2])]
    span = np.linalg.norm((goals - starts)[:, :2], axis=1)
    for k in sorted(moving, key=lambda k: -float(span[k])):
        s, g = starts[k], goals[k]
        mine = np.array([[s, [*s[:2], z], [*g[:2], z], g] for z in levels])
        alone = _path_times(mine, np.full(len(levels), robots[k].amax), airspace)
        taken = set(layer[both[k]].tolist())
        free = [c for c in range(len(levels)) if c not in taken] or list(range(len(levels)))
        fits = [c for c in free if alone[c] <= most] or [min(free, key=lambda c: alone[c])]
        there = layer[crossing[k]]
        crowd = np.bincount(there[there >= 0], minlength=len(levels))
        sides = [levels[layer[q]] > s[2] for q in column[k] if layer[q] >= 0]
        same = {c: sum(1 for up in sides if up == (levels[c] > s[2])) for c in fits}
        layer[k] = min(fits, key=lambda c: (same[c], int(crowd[c]), float(alone[c])))
        paths[k] = mine[layer[k]]
    return paths


def choose_paths(instance: Instance, detours: str = "all") -> PathChoice:
    """For every drone whose line passes other drones' starts or goals, the detour that passes
    the fewest (of the set `detours`: "ends", landing approaches and lift-offs; "all", also
    altitude layers and lift-and-cross; "none"; "glides": `PathChooser._glides`, "layers":
    `layered_paths`), where it passes fewer than the line and keeps
    the drone's own flight within the straight-line bound; then side steps (and detours at the
    ends) on what remains of the precedence graph's cycles (module docstring)."""
    return PathChooser(instance).choose(detours)


class PathChooser:
    """What the detours of one instance are measured against: its drones' starts and goals (a
    k-d tree), the contacts of the straight lines, the approach height and the bound."""

    def __init__(self, instance: Instance) -> None:
        self.instance = instance
        self.height = approach_height(instance)
        self.bound = instance.straight_line_bound()
        self.endpoints = _Endpoints(instance)
        self.radii = np.array([r.radius for r in instance.robots])
        self.amax = np.array([r.amax for r in instance.robots])
        self.contacts = self._line_contacts()
        self.passes = np.bincount(self.contacts[2], minlength=instance.n)
        air = instance.airspace
        self.glide_ratio = GLIDE_SLOPE * air.vertical_speed / air.horizontal_speed if air else 0.0

    def choose(self, detours: str = "all") -> PathChoice:
        """The paths of detour set `detours` (`choose_paths`; "layers": `layered_paths`):
        every passing drone's candidates scored at once (one k-d tree query for all legs)."""
        choice = PathChoice()
        if detours == "glides":
            return self._glides()
        if detours == "layers":
            choice.paths = layered_paths(self.instance, layer_spacing(self.instance))
            choice.kinds = dict.fromkeys(choice.paths, "altitude layer")
            return choice
        owners: list[int] = []
        candidates: list[tuple[np.ndarray, str]] = []
        passing = np.flatnonzero(self.passes if detours != "none" else []).tolist()
        robots = self.instance.robots
        ends = self._end_detours_of(passing, [robots[k].path for k in passing])
        for k, mine in zip(passing, ends, strict=True):
            if detours == "all":
                mine += layer_paths(robots[k].start, robots[k].goal, self.height)
            owners += [k] * len(mine)
            candidates += mine
        touching, alone = self._scores(np.array(owners, dtype=np.int64), candidates)
        best: dict[int, tuple] = {}
        for n, k in enumerate(owners):
            if touching[n] < self.passes[k] and alone[n] <= self.bound:
                key = (touching[n], alone[n], n)
                if k not in best or key < best[k]:
                    best[k] = key
        for k, (_, _, n) in best.items():
            choice.paths[k], choice.kinds[k] = candidates[n]
        self._break_cycles(choice)
        return choice

    def _glides(self) -> PathChoice:
        """Every drone whose line passes other drones' starts or goals and is steeper than the
        glide ratio takes the glide over its goal (`glide_paths`), where the column down onto
        the goal is clear; then side steps on the cycles left (`_break_cycles`)."""
        choice = PathChoice()
        robots = self.instance.robots
        made, column = [], []
        for k in np.flatnonzero(self.passes).tolist():
            glides = glide_paths(robots[k].start, robots[k].goal, self.glide_ratio)
            if glides:
                made.append((k, glides[0][0]))
                column.append(glides[0][0][1:])
        if made:
            owner = np.array([k for k, _ in made], dtype=np.int64)
            a, b = (np.array([c[j] for c in column]) for j in range(2))
            reach = self.radii[owner] + self.endpoints.r_max
            blocked = self.endpoints.count_near(a, b, reach, owner)
            for (k, path), hits in zip(made, blocked, strict=True):
                if not hits:
                    choice.paths[k], choice.kinds[k] = path, "glide"
        self._break_cycles(choice)
        return choice

    def _break_cycles(self, choice: PathChoice) -> None:
        """Side steps (or detours at the ends), one per drone and round, for the contacts on
        precedence cycles: the drone whose path passes the point takes the detour that passes
        the fewest other starts and goals, then the fastest. The contacts of a drone given a
        new path are found again for that path alone (its own start and goal stay)."""
        instance = self.instance
        current = [choice.paths.get(k, r.path) for k, r in enumerate(instance.robots)]
        contacts = self._contacts_of(sorted(choice.paths), current, self.contacts)
        for rounds in range(CYCLE_ROUNDS + 1):
            me, is_start, other, seg = contacts
            on_cycle = _cycle_contacts(instance.n, me, is_start, other)
            choice.cycle_rounds, choice.acyclic = rounds, not len(on_cycle)
            if choice.acyclic or rounds == CYCLE_ROUNDS:
                return
            moved = self._detours_on_cycles(on_cycle, contacts, current)
            for k, (path, kind) in moved.items():
                choice.paths[k], choice.kinds[k], current[k] = path, kind, path
            contacts = self._contacts_of(sorted(moved), current, contacts)

    def _detours_on_cycles(self, on_cycle: np.ndarray, contacts: tuple, current: list) -> dict:
        """One round of `_break_cycles`: for each drone k whose path passes a point on a
        cycle, the best (`_best_of`) of the side steps around the first such point in
        `on_cycle` order and k's end detours; a drone without any candidate there tries its
        next point. All drones of a pass are scored in one query."""
        me, is_start, other, seg = contacts
        robots = self.instance.robots
        queue: dict[int, list[int]] = {}
        for q in on_cycle.tolist():
            queue.setdefault(int(other[q]), []).append(q)
        drones = list(queue)
        ends = dict(
            zip(drones, self._end_detours_of(drones, [current[k] for k in drones]), strict=True)
        )
        moved: dict[int, tuple[np.ndarray, str]] = {}
        while queue:
            owners: list[int] = []
            candidates: list[tuple[np.ndarray, str]] = []
            for k, points in queue.items():
                q = points.pop(0)
                u = int(me[q])
                point = robots[u].start if is_start[q] else robots[u].goal
                reach = float(self.radii[k] + self.radii[u])
                steps = side_step_path(current[k], int(seg[q]), point, reach)
                mine = [(path, "side step") for path in steps] + ends[k]
                owners += [k] * len(mine)
                candidates += mine
            for k, best in self._best_of(np.array(owners, dtype=np.int64), candidates).items():
                moved[k] = best
            queue = {k: points for k, points in queue.items() if k not in moved and points}
        return moved

    def _line_contacts(self) -> tuple:
        """`endpoint_contacts` of the instance's paths (its precedence graph's contacts), by
        the k-d tree of the endpoints (`_contacts_of` of every drone: 4.4 s in the planners'
        segment grid at 20,000 drones, which pairs every segment with every other too, 1 s
        here), in endpoint_contacts' order, (endpoint, segment) pairs by their indices in
        its query (every segment, then the starts, then the goals), the one of the lower
        robot first: the cycles' side steps are chosen in that order."""
        robots = self.instance.robots
        paths = [r.path for r in robots]
        none = np.zeros(0, dtype=np.int64)
        me, is_start, other, seg = self._contacts_of(
            list(range(len(robots))), paths, (none, none.astype(bool), none, none)
        )
        sizes = np.array([len(p) - 1 for p in paths])
        segment = (np.cumsum(sizes) - sizes)[other] + seg
        endpoint = sizes.sum() + me + np.where(is_start, 0, len(robots))
        first = np.where(me < other, endpoint, segment)
        order = np.lexsort((np.where(me < other, segment, endpoint), first))
        return me[order], is_start[order], other[order], seg[order]

    def _contacts_of(self, changed: list[int], current: list[np.ndarray], contacts: tuple):
        """`contacts` (me, is_start, other, seg: `endpoint_contacts`) with those of the paths
        of the drones `changed` found again on their `current` paths (one query for all)."""
        me, is_start, other, seg = contacts
        if not changed:
            return contacts
        keep = ~np.isin(other, changed)
        owners = np.repeat(changed, [len(current[k]) - 1 for k in changed])
        first = np.concatenate([[0], np.cumsum([len(current[k]) - 1 for k in changed])])
        a = np.concatenate([current[k][:-1] for k in changed])
        b = np.concatenate([current[k][1:] for k in changed])
        legs, found = self.endpoints.pairs(a, b, self.radii[owners] + self.endpoints.r_max, owners)
        u = self.endpoints.owner[found]
        k = owners[legs]
        exact = point_segment_distance(self.endpoints.points[found], a[legs], b[legs])
        close = exact < self.radii[k] + self.radii[u]
        local = legs - first[np.searchsorted(changed, k)]
        new = (u[close], found[close] % 2 == 0, k[close], local[close])
        old = (me[keep], is_start[keep], other[keep], seg[keep])
        return tuple(np.concatenate([x, y]) for x, y in zip(old, new, strict=True))

    def _end_detours_of(self, drones: list[int], paths: list[np.ndarray]) -> list[list]:
        """Per drone its path with the last leg turned into a landing approach and with the
        first leg into a lift-off, where the vertical leg's column is clear (one query)."""
        found: list[list] = [[] for _ in drones]
        made, column = [], []
        for i, path in enumerate(paths):
            landing = landing_path(path[-2], path[-1], self.height)
            if landing is not None:
                made.append((i, np.vstack([path[:-2], landing]), "landing approach"))
                column.append((landing[1], landing[2]))
            lift = lift_off_path(path[0], path[1], self.height)
            if lift is not None:
                made.append((i, np.vstack([lift, path[2:]]), "lift-off"))
                column.append((lift[0], lift[1]))
        if not made:
            return found
        owner = np.array([drones[i] for i, _, _ in made], dtype=np.int64)
        a, b = (np.array([c[j] for c in column]) for j in range(2))
        blocked = self.endpoints.count_near(a, b, self.radii[owner] + self.endpoints.r_max, owner)
        for (i, path, kind), hits in zip(made, blocked, strict=True):
            if not hits:
                found[i].append((path, kind))
        return found

    def _best_of(self, owners: np.ndarray, candidates: list[tuple[np.ndarray, str]]) -> dict:
        """Per drone of `owners` its best candidate (path, kind): fewest other starts and
        goals passed, then fastest flight alone, then first given (one query for all)."""
        touching, alone = self._scores(owners, candidates)
        best: dict[int, tuple[np.ndarray, str]] = {}
        for n in np.lexsort((np.arange(len(candidates)), alone, touching, owners)).tolist():
            best.setdefault(int(owners[n]), candidates[n])
        return best

    def _scores(self, owners: np.ndarray, candidates: list[tuple[np.ndarray, str]]) -> tuple:
        """For every candidate path (of drone owners[i]): the other drones' starts and goals
        it passes, and its flight alone (rest to rest on every leg)."""
        if not candidates:
            return np.zeros(0), np.zeros(0)
        airspace = self.instance.airspace
        assert airspace is not None
        sizes = [len(path) - 1 for path, _ in candidates]
        a = np.concatenate([path[:-1] for path, _ in candidates])
        b = np.concatenate([path[1:] for path, _ in candidates])
        which = np.repeat(np.arange(len(candidates)), sizes)
        drone = owners[which]
        passed = self.endpoints.count_near(a, b, self.radii[drone] + self.endpoints.r_max, drone)
        touching = np.bincount(which, weights=passed, minlength=len(candidates))
        speeds = direction_speed_limit(
            b - a, airspace.horizontal_speed, airspace.vertical_speed, airspace.speed
        )
        legs = rest_to_rest_time(np.linalg.norm(b - a, axis=1), speeds, self.amax[drone])
        return touching, np.bincount(which, weights=legs, minlength=len(candidates))


def _cycle_contacts(n: int, me, is_start, other) -> np.ndarray:
    """Indices of the contacts whose precedence edge lies on a cycle (both robots in one
    strongly connected component of more than one robot)."""
    u = np.where(is_start, me, other)  # u must go before v
    v = np.where(is_start, other, me)
    if not len(u):
        return np.zeros(0, dtype=np.int64)
    graph = coo_matrix((np.ones(len(u)), (u, v)), shape=(n, n)).tocsr()
    _, label = connected_components(graph, directed=True, connection="strong")
    size = np.bincount(label, minlength=n)
    return np.flatnonzero((label[u] == label[v]) & (size[label[u]] > 1))


# ----------------------------------------------------------------------------- the plan


# The sets of detours `airspace_plan` measures, in the order it tries them (choose_paths):
# every steep passing drone on its glide (where no line is steep, the straight lines but where
# a cycle needs a detour); landing approaches and lift-offs where a line passes other drones'
# ends; none; every kind of detour. Each is best somewhere (design cases, ends / none / all:
# text -> grid at 1,000 drones, fixed, 1.001 / 1.001 / 1.022 x the bound; random -> torus at
# 3.5 m 1.136 / 1.136 / 1.014; a pyramid of 200 home 1.156 / 1.069 / 1.156). The glides
# first: a vertical wall of 300 going home at 3.2 m 1.48 / 1.48 / no flight, glides 1.22
# (1.125 after the evolution; a held-out case when designed); the return home of 20,000
# drones (show-20000) 1.128 / - / 1.087, glides 1.054, and there, under `rt`, the first set
# flown may be the only one (the next set is flown while the gap to the bound exceeds what
# the last set cost: 15 s against some 15 s after the glides).
PATH_SETS = ("glides", "ends", "none", "all")
# Under `rt` a further set of detours is flown while the gap to the bound is at least this many
# times what the last set cost: a set may close the whole gap, but mostly closes part of it or
# none. The 20,000-drone show's return home (gap 15.3 s after the glides) flew one to three
# more sets of 12-16 s each on a quiet machine, none of them earlier (R_C 30.6-62.7 s for that
# step); on a loaded one, where a set cost more than the gap, it flew one.
SET_PAYS = 2.0


@dataclass
class _Candidate:
    kind: str
    choice: PathChoice
    flights: Flights
    order: list[int]
    dep: np.ndarray

    @property
    def actuation_time(self) -> float:
        return float(self.flights.arrivals(self.dep).max())


def airspace_plan(instance: Instance, clock: Clock, stop: str = "rt") -> PlanResult | None:
    """The plan of the drones of an airspace instance on chosen paths (module docstring), or
    None when a precedence cycle is left that no flight of its drones gets round. The sets of
    detours of PATH_SETS are flown one after another while the best so far is further from
    the straight-line bound than SET_PAYS x what the last set cost to measure (under `rt`; all
    of them under `limit`), then the ordering evolution improves the best. The computation is the caller's
    R_C."""
    bound = instance.straight_line_bound()
    best: _Candidate | None = None
    previous: Flights | None = None
    tried: dict[str, float | None] = {}
    cost = 0.0
    chooser = PathChooser(instance)
    for kind in PATH_SETS:
        if best is not None and best.actuation_time <= bound * (1 + 1e-9) + 1e-9:
            break
        if best is not None and stop == "rt" and best.actuation_time - bound <= SET_PAYS * cost:
            break
        began = clock.elapsed()
        candidate = _flown(chooser, kind, previous)
        cost = clock.elapsed() - began
        tried[kind] = None if candidate is None else candidate.actuation_time
        if candidate is None:
            continue
        previous = candidate.flights
        if best is None or candidate.actuation_time < best.actuation_time - 1e-9:
            best = candidate
    if best is None:  # every set left a cycle that no flight got round
        best = _flown(chooser, "layers", previous, REPAIRS)
        tried["layers"] = None if best is None else best.actuation_time
    if best is None:
        return None
    path_seconds = clock.elapsed()
    reroute = _Reroute(chooser, best, cost)
    if instance.n <= LARGE_FLEET:
        best = reroute.run(clock, stop)
    search = _Evolution(best.flights, best.order, best.dep)
    progress = Progress(lower_bound=bound)
    search.run(clock, progress, stop)
    return _plan_result(instance, best, search, progress, tried, path_seconds, reroute)


def _flown(
    chooser: PathChooser, kind: str, previous: Flights | None, repairs: int = 0
) -> _Candidate | None:
    """The flights of the paths of detour set `kind`, in the initial order (a drone of a
    cycle that finds no flight moved up to `repairs` times: `Flights.schedule_repaired`);
    None if a drone of a cycle still finds none."""
    instance = chooser.instance
    choice = chooser.choose(kind)
    chosen = instance.with_paths(choice.paths) if choice.paths else instance
    flights = Flights(chosen, previous=previous)
    try:  # where a cycle is left, its drones may still find flights that keep apart
        order, dep = flights.schedule_repaired(flights.initial_order(cycles=True), repairs)
    except ValueError:
        return None
    return _Candidate(kind, choice, flights, order, dep)


def _plan_result(
    instance, best: _Candidate, search, progress, tried, path_seconds, reroute
) -> PlanResult:
    bound = instance.straight_line_bound()
    choice = best.choice
    stats: dict[str, Any] = {
        "start": "airspace flights",
        "detours": best.kind,
        "paths": choice.counts(),
        "tried": tried,
        "rerouted": {"moves": reroute.moves, "flown": reroute.flown, "halt": reroute.halt},
        "cycle_rounds": choice.cycle_rounds,
        "boxes": best.flights.conflicts.n_boxes,
        "orderings": search.steps,
        "halt": search.halt,
        "path_seconds": path_seconds,
    }
    trajectories = [
        Trajectory(t.id, t.knots, choice.paths.get(k, None))
        for k, t in enumerate(best.flights.trajectories(search.dep))
    ]
    actuation_time = float(search.arrival.max())
    optimal = actuation_time <= bound * (1 + 1e-9) + 1e-9
    return PlanResult(
        Status.OPTIMAL if optimal else Status.FEASIBLE,
        Termination.PROVEN if optimal else search.halt.termination,
        trajectories=trajectories,
        lower_bound=bound,
        stats=stats,
        trace=reroute.progress.history + progress.history,
    )


class _Reroute:
    """Single drones given other paths, one at a time, along the chain of waits of the drone
    that arrives last (that drone, the one it waits for, the one that one waits for, ...):
    a drone on a shared layer tries the other layers, any other drone the waypoints off its
    straight line (`waypoint_paths`, in place of its line or detour), each where its flight alone stays within the reach of its set
    (the straight-line bound; LAYER_REACH x it on the layers). Every candidate is flown with
    the whole fleet (the box cover updated for that drone, the initial order of the new
    precedence graph) and the first that leaves the latest arrival no later and lowers the
    sum of squared arrivals past the bound is kept; the chain is then read again. Ends when
    no drone of the chain has an untried candidate that pays, or by the stop rule (`rt`:
    while the rule finds a flight worth its cost)."""

    def __init__(self, chooser: PathChooser, best: _Candidate, cost: float) -> None:
        """From the flights `best`; `cost`: what flying a set of paths took (the first
        flight's estimate for the stop rule)."""
        self.instance, self.best, self.cost = chooser.instance, best, cost
        self.bound = chooser.bound
        self.progress = Progress(lower_bound=self.bound)
        self.layers = best.kind == "layers"
        self.levels = layer_levels(self.instance, layer_spacing(self.instance))
        self.offsets = [f * 2.0 * float(chooser.radii.max()) for f in WAYPOINT_OFFSETS]
        self.repairs = REPAIRS if self.layers else 0
        self.moves, self.flown, self.halt = 0, 0, str(EvolutionHalt.EVOLUTION_ENDED)
        self.tried: set[tuple[int, bytes]] = set()

    def run(self, clock: Clock, stop: str) -> _Candidate:
        progress = self.progress
        progress.record(clock.elapsed(), self.best.actuation_time)
        while True:
            moved = False
            for k in self._chain():
                for path, kind in self._candidates(k):
                    key = (k, path.tobytes())
                    if key in self.tried:
                        continue
                    halt = self._halt(clock, progress, stop)
                    if halt is not None:
                        self.halt = str(halt)
                        return self.best
                    self.tried.add(key)
                    began = clock.elapsed()
                    flown = self._flown(k, path, kind)
                    self.flown += 1
                    clock.charge(WORK_RATES.pts_robot * self.instance.n)
                    progress.piece_done(clock.elapsed() - began, clock.elapsed())
                    if flown is not None and self._better(flown):
                        self.best, self.moves, moved = flown, self.moves + 1, True
                        self.tried.clear()  # the other drones' candidates may pay now
                        progress.record(clock.elapsed(), flown.actuation_time)
                        break
                if moved:
                    break
            if not moved:
                return self.best

    def _halt(self, clock: Clock, progress: Progress, stop: str) -> Halt | None:
        if progress.proven_optimal():
            return Halt.BOUND_MET
        if clock.expired():
            return Halt.TIME_LIMIT
        if stop == "rt":
            return rt_halt(progress, clock.elapsed(), None if self.flown else self.cost)
        return None

    def _excess(self, candidate: _Candidate) -> float:
        late = np.maximum(candidate.flights.arrivals(candidate.dep) - self.bound, 0.0)
        return float((late**2).sum())

    def _better(self, flown: _Candidate) -> bool:
        slack = 1e-9 * max(1.0, self.best.actuation_time)
        return flown.actuation_time <= self.best.actuation_time + slack and (
            self._excess(flown) < self._excess(self.best) - slack
        )

    def _chain(self) -> list[int]:
        """The latest drone, the one it waits for longest, and so on while one is left."""
        best = self.best
        arrival = best.flights.arrivals(best.dep)
        position = {r: p for p, r in enumerate(best.order)}
        k = int(np.argmax(arrival))
        chain = [k]
        while True:
            planned = np.zeros(self.instance.n, dtype=bool)
            planned[best.order[: position[k]]] = True
            waits = [b for b in best.flights.delayed_by(k, best.dep, planned) if b not in chain]
            if not waits:
                return chain
            k = max(waits, key=lambda b: arrival[b])
            chain.append(k)

    def _candidates(self, k: int) -> list[tuple[np.ndarray, str]]:
        """Drone k's other paths: the other layers, or the waypoints off its straight line."""
        robot, choice = self.instance.robots[k], self.best.choice
        s, g = robot.start, robot.goal
        if self.layers and choice.kinds.get(k) == "altitude layer":
            paths = [np.array([s, [*s[:2], z], [*g[:2], z], g]) for z in self.levels]
            reach, kind = LAYER_REACH * self.bound, "altitude layer"
        elif choice.kinds.get(k) != "altitude layer" and not _close(s, g):
            paths, reach, kind = waypoint_paths(s, g, self.offsets), self.bound, "waypoint"
        else:
            return []
        alone = _path_times(
            np.array(paths), np.full(len(paths), robot.amax), self.instance.airspace
        )
        current = choice.paths.get(k, robot.path)
        return [
            (path, kind)
            for path, time in zip(paths, alone.tolist(), strict=True)
            if time <= reach and not (path.shape == current.shape and np.allclose(path, current))
        ]

    def _flown(self, k: int, path: np.ndarray, kind: str) -> _Candidate | None:
        """The whole fleet flown with drone k on `path` (None where a drone finds no flight)."""
        best = self.best
        choice = PathChoice(
            {**best.choice.paths, k: path},
            {**best.choice.kinds, k: kind},
            best.choice.cycle_rounds,
            best.choice.acyclic,
        )
        flights = Flights(self.instance.with_paths(choice.paths), previous=best.flights)
        try:
            order, dep = flights.schedule_repaired(flights.initial_order(cycles=True), self.repairs)
        except ValueError:
            return None
        return _Candidate(best.kind, choice, flights, order, dep)


class _Evolution:
    """The ordering evolution on flights: the drone that arrives last is raised above the
    drones it waits for, the suffix replanned, the new order kept when R_A does not get worse
    (ties only when the sum of arrivals drops); under `rt` while the stopping rule finds it
    worth its cost."""

    def __init__(self, flights: Flights, order: list[int], dep: np.ndarray) -> None:
        self.flights, self.order, self.dep = flights, list(order), dep
        self.arrival = flights.arrivals(dep)
        self.steps = 0
        self.halt = EvolutionHalt.EVOLUTION_ENDED
        self.seen = {tuple(self.order)}
        self.position = {r: p for p, r in enumerate(self.order)}

    def run(self, clock: Clock, progress: Progress, stop: str) -> None:
        progress.record(clock.elapsed(), float(self.arrival.max()))
        failed = 0
        while True:
            halt = self._halt(clock, progress, stop, failed)
            if halt is not None:
                self.halt = halt
                return
            began = clock.elapsed()
            order, first = self._next_order(failed)
            if order is None:
                return
            try:
                dep = self.flights.schedule(order, self.dep, first=first)
            except ValueError:  # a drone of a precedence cycle found no flight in this order
                dep = None
            self.steps += 1
            clock.charge(WORK_RATES.pts_robot * len(order))  # a work clock: one pass of flights
            progress.piece_done(clock.elapsed() - began, clock.elapsed())
            if dep is None:
                failed += 1
                continue
            arrival = self.flights.arrivals(dep)
            slack = 1e-9 * max(1.0, float(self.arrival.max()))
            if arrival.max() < self.arrival.max() - slack or (
                arrival.max() <= self.arrival.max() + slack
                and arrival.sum() < self.arrival.sum() - slack
            ):
                gained = progress.record(clock.elapsed(), float(arrival.max()))
                self.order, self.dep, self.arrival = order, dep, arrival
                self.position = {r: p for p, r in enumerate(order)}
                failed = 0 if gained else failed + 1
            else:
                failed += 1

    def _halt(self, clock: Clock, progress: Progress, stop: str, failed: int) -> Halt | None:
        if progress.proven_optimal():
            return Halt.BOUND_MET
        if clock.expired():
            return Halt.TIME_LIMIT
        if failed >= EVOLUTION_PATIENCE:
            return EvolutionHalt.EVOLUTION_ENDED
        if stop == "rt" and self.steps:
            return rt_halt(progress, clock.elapsed())
        return None

    def _next_order(self, rank: int) -> tuple[list[int] | None, int]:
        """A drone that arrives late (the latest after a gain, the next ones while moves fail)
        raised, with every drone it must follow (its ancestors in the precedence graph, so the
        order stays topological), to the position of the earliest drone it waits for; the new
        order and its first changed position, or None (with the halt set) when none is new."""
        flights, position = self.flights, self.position
        for late in np.argsort(-self.arrival, kind="stable")[rank:].tolist():
            at = position[late]
            planned = np.zeros(flights.n, dtype=bool)
            planned[self.order[:at]] = True
            waits_for = flights.delayed_by(late, self.dep, planned)
            if not waits_for:
                continue
            target = min(position[p] for p in waits_for)
            raised = {late}
            stack = [late]
            while stack:
                for p in flights.precedence.predecessors[stack.pop()]:
                    if p not in raised and position[p] >= target:
                        raised.add(p)
                        stack.append(p)
            rest = self.order[target:]
            order = self.order[:target] + [r for r in rest if r in raised]
            order += [r for r in rest if r not in raised]
            if tuple(order) not in self.seen:
                self.seen.add(tuple(order))
                return order, target
        self.halt = EvolutionHalt.ORDERING_EXHAUSTED
        return None, 0

"""3-D path choice for drones in an airspace (DESIGN §15), and the plan `stsf-lns` flies there.

A transition's straight lines fail in two ways: a drone's line passes another drone's start or
goal (the precedence graph of DESIGN §7 then orders the two; in a cycle no schedule exists), or
lines cross so that drones wait for each other. In an airspace (`Instance.airspace`) drones may
take other paths, each leg under its own speed limit and at rest at every vertex:

- *Landing approach* (`landing_path`): a drone whose line passes low over other drones' goals
  ends with a vertical descent onto its own goal from `approach_height` above it (1.2 x the
  safety distance), so no other path comes near a goal on the ground any more; taken where
  the column above the goal is clear. *Lift-off* (`lift_off_path`) is its mirror at the start.
- *Side step* (`side_step_path`): a leg that passes another drone's start or goal is bent
  around it at one new vertex, the direction (sideways, up, down) chosen for the least time.

`choose_paths` applies them where the precedence graph needs them: landing approaches for
the drones that pass goals in clear columns, then side steps on the precedence cycles that
remain, until none is left. `airspace_plan` flies the chosen paths (heuristics/flights.py:
exact motions, earliest arrivals in priority order, then the ordering evolution), tries a
drone that sets R_A on its straight line again when its detour is what makes it late, and
returns the plan with the path every re-routed drone follows; its lower bound is the
straight-line bound of the assignment.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ..planners.base import Clock, Halt, PlanResult, Status, Termination
from ..planners.geometry import point_segment_distance
from ..planners.instance import Instance
from ..planners.precedence import endpoint_contacts
from ..planners.stopping import Progress, rt_decision
from ..planners.trajectory import Trajectory
from .flights import Flights

APPROACH_FACTOR = 1.2  # a landing approach starts this many safety distances above the goal
STEP_MARGIN = 1.05  # a side step clears the point it avoids by this factor of the distance
STEP_GROWTH = 1.4  # ... grown by this factor while a new leg still passes too close
STEP_TRIES = 6
CYCLE_ROUNDS = 12  # rounds of side steps on precedence cycles before giving up
EVOLUTION_PATIENCE = 20  # ordering-evolution steps without a gain before the search ends


# ----------------------------------------------------------------------------- candidate paths


def approach_height(instance: Instance) -> float:
    """How far above its goal a landing approach starts: 1.2 x the largest safety distance."""
    return APPROACH_FACTOR * 2.0 * max(r.radius for r in instance.robots)


def landing_path(start: np.ndarray, goal: np.ndarray, height: float) -> np.ndarray | None:
    """start -> `height` above the goal -> the goal, or None when the start is not above that."""
    top = goal + np.array([0.0, 0.0, height])
    if start[2] <= top[2] or np.allclose(start[:2], goal[:2]):
        return None
    return np.array([start, top, goal])


def lift_off_path(start: np.ndarray, goal: np.ndarray, height: float) -> np.ndarray | None:
    """The start -> `height` above it -> the goal, or None when the goal is not above that."""
    top = start + np.array([0.0, 0.0, height])
    if goal[2] <= top[2] or np.allclose(start[:2], goal[:2]):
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


def _contacts(instance: Instance, paths: dict[int, np.ndarray]):
    current = [paths.get(k, r.path) for k, r in enumerate(instance.robots)]
    radii = np.array([r.radius for r in instance.robots])
    return current, radii, endpoint_contacts(current, radii)


class _Endpoints:
    """Every start and goal of an instance in a k-d tree, to ask which lie near a segment."""

    def __init__(self, instance: Instance) -> None:
        self.points = np.array([p for r in instance.robots for p in (r.start, r.goal)])
        self.owner = np.repeat(np.arange(instance.n), 2)
        self.tree = cKDTree(self.points)
        self.r_max = max(r.radius for r in instance.robots)

    def near(self, a: np.ndarray, b: np.ndarray, reach: float, but: int) -> np.ndarray:
        """Indices of the endpoints of other robots than `but` closer than `reach` to [a, b]."""
        middle, half = 0.5 * (a + b), 0.5 * float(np.linalg.norm(b - a))
        found = np.array(self.tree.query_ball_point(middle, half + reach), dtype=np.int64)
        found = found[self.owner[found] != but]
        if not len(found):
            return found
        return found[point_segment_distance(self.points[found], a, b) < reach]


def choose_paths(instance: Instance) -> PathChoice:
    """Landing approaches for the drones whose lines pass other drones' goals in clear columns
    (lift-offs for the ones that pass starts so), where the detour keeps the drone's own
    flight within the straight-line bound, then side steps on what remains of the precedence
    graph's cycles (module docstring)."""
    choice = PathChoice()
    height = approach_height(instance)
    bound = instance.straight_line_bound()
    endpoints = _Endpoints(instance)
    _, _, (me, is_start, other, _) = _contacts(instance, {})
    for kind, passes, detour in (
        ("landing approach", ~is_start, landing_path),
        ("lift-off", is_start, lift_off_path),
    ):
        for k in np.unique(other[passes]).tolist():  # its line passes another's goal / start
            if k in choice.paths:
                continue
            r = instance.robots[k]
            path = detour(r.start, r.goal, height)
            if path is not None and _clear_detour(instance, endpoints, k, path, bound):
                choice.paths[k], choice.kinds[k] = path, kind
    _break_cycles(instance, choice, endpoints)
    return choice


def _clear_detour(
    instance: Instance, endpoints: _Endpoints, k: int, path: np.ndarray, bound: float
) -> bool:
    """Whether drone k's two-leg detour keeps its vertical leg clear of every other start and
    goal and its flight within `bound`."""
    robot = instance.robots[k]
    assert instance.airspace is not None
    drone = instance.airspace.robot(robot.id, robot.radius, robot.amax, path)
    if drone.min_travel_time() > bound:
        return False
    vertical = np.allclose(path[1][:2], path[2][:2])
    a, b = (path[1], path[2]) if vertical else (path[0], path[1])
    return not len(endpoints.near(a, b, robot.radius + endpoints.r_max, k))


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


def _break_cycles(instance: Instance, choice: PathChoice, endpoints: _Endpoints) -> None:
    """Side steps, one per drone and round, for the contacts on precedence cycles: the drone
    whose path passes the point bends around it, the cheapest way that adds no contact."""
    reach_of = np.array([r.radius for r in instance.robots])
    for rounds in range(CYCLE_ROUNDS):
        current, radii, (me, is_start, other, seg) = _contacts(instance, choice.paths)
        on_cycle = _cycle_contacts(instance.n, me, is_start, other)
        choice.cycle_rounds = rounds
        if not len(on_cycle):
            choice.acyclic = True
            return
        choice.acyclic = False
        moved: set[int] = set()
        for q in on_cycle.tolist():
            k = int(other[q])
            if k in moved:
                continue
            point = instance.robots[me[q]].start if is_start[q] else instance.robots[me[q]].goal
            reach = float(reach_of[k] + reach_of[me[q]])
            candidates = [
                (path, "side step")
                for path in side_step_path(current[k], int(seg[q]), point, reach)
            ]
            candidates += _end_detours(instance, endpoints, k, current[k])
            best = _cheapest(instance, endpoints, k, candidates)
            if best is not None:
                choice.paths[k], choice.kinds[k] = best
                current[k] = best[0]
                moved.add(k)
    current, radii, (me, is_start, other, _) = _contacts(instance, choice.paths)
    choice.cycle_rounds = CYCLE_ROUNDS
    choice.acyclic = not len(_cycle_contacts(instance.n, me, is_start, other))


def _end_detours(
    instance: Instance, endpoints: _Endpoints, k: int, path: np.ndarray
) -> list[tuple[np.ndarray, str]]:
    """Drone k's path with its last leg turned into a landing approach and with its first leg
    into a lift-off, where the vertical leg's column is clear."""
    height = approach_height(instance)
    reach = instance.robots[k].radius + endpoints.r_max
    out = []
    landing = landing_path(path[-2], path[-1], height)
    if landing is not None and not len(endpoints.near(landing[1], landing[2], reach, k)):
        out.append((np.vstack([path[:-2], landing]), "landing approach"))
    lift = lift_off_path(path[0], path[1], height)
    if lift is not None and not len(endpoints.near(lift[0], lift[1], reach, k)):
        out.append((np.vstack([lift, path[2:]]), "lift-off"))
    return out


def _cheapest(
    instance: Instance,
    endpoints: _Endpoints,
    k: int,
    candidates: list[tuple[np.ndarray, str]],
) -> tuple[np.ndarray, str] | None:
    """The candidate (path, kind) of drone k that passes the fewest other starts and goals,
    then flies fastest alone."""
    if not candidates:
        return None
    robot = instance.robots[k]
    airspace = instance.airspace
    assert airspace is not None
    reach = robot.radius + endpoints.r_max
    scored = []
    for path, _ in candidates:
        touching = sum(
            len(endpoints.near(a, b, reach, k)) for a, b in zip(path[:-1], path[1:], strict=True)
        )
        alone = airspace.robot(robot.id, robot.radius, robot.amax, path).min_travel_time()
        scored.append((touching, alone, len(scored)))
    return candidates[min(scored)[2]]


# ----------------------------------------------------------------------------- the plan


def airspace_plan(instance: Instance, clock: Clock, stop: str = "rt") -> PlanResult | None:
    """The plan of the drones of an airspace instance on chosen paths (module docstring), or
    None when a precedence cycle is left that no flight of its drones gets round. The
    computation is the caller's R_C."""
    began = clock.elapsed()
    choice = choose_paths(instance)
    chosen = instance.with_paths(choice.paths) if choice.paths else instance
    flights = Flights(chosen)
    order = flights.initial_order(cycles=True)
    try:  # where a cycle is left, its drones may still find flights that keep apart
        dep = flights.schedule(order)
    except ValueError:
        return None
    search = _Evolution(flights, order, dep)
    bound = instance.straight_line_bound()
    progress = Progress(lower_bound=bound)
    path_seconds = clock.elapsed() - began
    search.run(clock, progress, stop)
    stats: dict[str, Any] = {
        "start": "airspace flights",
        "paths": choice.counts(),
        "cycle_rounds": choice.cycle_rounds,
        "boxes": flights.conflicts.n_boxes,
        "orderings": search.steps,
        "halt": search.halt,
        "path_seconds": path_seconds,
    }
    trajectories = [
        Trajectory(t.id, t.knots, choice.paths.get(k, None))
        for k, t in enumerate(flights.trajectories(search.dep))
    ]
    actuation_time = float(search.arrival.max())
    optimal = actuation_time <= bound * (1 + 1e-9) + 1e-9
    return PlanResult(
        Status.OPTIMAL if optimal else Status.FEASIBLE,
        Termination.OPTIMAL if optimal else search.halt.termination,
        trajectories=trajectories,
        lower_bound=bound,
        stats=stats,
        trace=progress.history,
    )


class _Evolution:
    """The ordering evolution on flights: the drone that arrives last is raised above the
    drones it waits for, the suffix replanned, the new order kept when R_A does not get worse
    (ties only when the sum of arrivals drops); under `rt` while the stopping rule finds it
    worth its cost."""

    def __init__(self, flights: Flights, order: list[int], dep: np.ndarray) -> None:
        self.flights, self.order, self.dep = flights, list(order), dep
        self.arrival = flights.arrivals(dep)
        self.steps = 0
        self.halt = Halt.EVOLUTION_ENDED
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
            began = time.perf_counter()
            order, first = self._next_order(failed)
            if order is None:
                return
            try:
                dep = self.flights.schedule(order, self.dep, first=first)
            except ValueError:  # a drone of a precedence cycle found no flight in this order
                dep = None
            self.steps += 1
            progress.piece_done(time.perf_counter() - began, clock.elapsed())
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
            return Halt.EVOLUTION_ENDED
        if stop == "rt" and self.steps:
            decision = rt_decision(progress, clock.elapsed())
            if not decision.go_on:
                return Halt(decision.reason)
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
        self.halt = Halt.ORDERING_EXHAUSTED
        return None, 0

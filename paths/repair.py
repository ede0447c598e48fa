"""Cycle repair: re-route robots until the precedence graph of the paths has no cycle.

Every remaining cycle of the precedence graph (edges from geometry,
`stsf.planners.precedence.endpoint_precedence_edges`; cycles as the strongly connected components
of scipy.sparse.csgraph) is broken by re-routing robots of the cycle around the starts or goals
that put them on it (those endpoints become forbidden, or heavy contacts avoided first):

* a cycle of at most SMALL_CYCLE robots: every re-route of one robot around one endpoint of
  another robot of the cycle is tried, the cheapest is taken;
* a larger one (or a small one where that fails): an order of its robots is chosen greedily,
  each next robot one whose path can avoid the starts of the robots still waiting and the goals
  of the robots gone before (it is re-routed if need be), so that the edges inside the cycle all
  follow the order.

Re-routes keep off the starts of the cycle's descendants and the goals of its ancestors where
they can, so that they close no new cycle. One repair per cycle per round, at most
`repair_rounds` rounds (fewer once STALE_ROUNDS rounds in a row fail to cut the robots on cycles
by PROGRESS of the fewest so far: where nearly every robot is on one cycle, as in a dense room, a
round wins back a robot or two and costs half a second; one such round when more than half of
the robots are on cycles: on the shared maps such cycles broke in the first round or never); the
paths of the round with the fewest robots on cycles are kept.
"""

from __future__ import annotations

import numpy as np
import shapely

from ..planners.precedence import PrecedenceGraph, endpoint_precedence_edges
from .grid import Endpoints, path_length

# Cycles of up to this many robots are first repaired one contact at a time (every candidate
# re-route tried, the cheapest taken); larger ones, and small ones where that fails, by choosing
# an order of their robots and re-routing the robots whose paths disagree with it.
SMALL_CYCLE = 4
# Candidate robots re-planned per step of the order repair before settling for the best so far.
ORDER_TRIALS = 16
# Stop repairing after this many rounds in a row that do not cut the robots on cycles by at
# least PROGRESS of the fewest so far (and by one robot); after one while more than half of the
# robots are on cycles.
STALE_ROUNDS = 3
PROGRESS = 0.05
START, GOAL = 0, 1


class RepairState:
    """Current paths and, for every robot, the endpoints its path touches."""

    def __init__(self, planner, starts, goals, radii) -> None:
        self.planner = planner
        self.starts, self.goals, self.radii = starts, goals, radii
        self.n = len(starts)
        self.endpoints = Endpoints.build(planner.free.size, starts, goals, radii)
        self.cells: list[np.ndarray] = [np.zeros(0, np.int64)] * self.n
        self.points: list[np.ndarray] = [np.zeros((0, 2))] * self.n
        self.lengths = np.zeros(self.n)
        self.touch: list[list[tuple[int, int]]] = [[] for _ in range(self.n)]
        self.forbid: list[set[int]] = [set() for _ in range(self.n)]
        centre = (planner.xy(np.concatenate([starts, goals])) + 0.5) * planner.cell
        self._ep_points = shapely.points(centre)  # starts, then goals
        self._ep_radius = np.concatenate([radii, radii])
        self._ep_tree = shapely.STRtree(self._ep_points)

    def set_path(self, a: int, cells: np.ndarray) -> None:
        self.set_paths({a: cells})

    def set_paths(self, paths: dict[int, np.ndarray]) -> None:
        """New paths for some robots, their endpoint contacts found in one spatial query."""
        robots = sorted(paths)
        for a in robots:
            self.cells[a] = paths[a]
            self.points[a] = self.planner.points(paths[a])
            self.lengths[a] = path_length(self.planner.xy(paths[a]), self.planner.cell)
        found = self._contacts(robots, [self.points[a] for a in robots])
        for a in robots:
            self.touch[a] = found[a]

    def snapshot(self):
        return (list(self.cells), list(self.points), self.lengths.copy(), list(self.touch))

    def restore(self, snap) -> None:
        cells, points, lengths, touch = snap
        self.cells, self.points = list(cells), list(points)
        self.lengths, self.touch = lengths.copy(), list(touch)

    def touches(self, a: int, points: np.ndarray) -> list[tuple[int, int]]:
        """(owner, START|GOAL) of every other robot's endpoint that the path comes closer to
        than the two radii (the geometry of `endpoint_precedence_edges`)."""
        return self._contacts([a], [points])[a]

    def _contacts(self, robots: list[int], points: list[np.ndarray]) -> dict:
        """`touches` of several robots' polylines at once (one query of the endpoint tree)."""
        found: dict[int, list[tuple[int, int]]] = {a: [] for a in robots}
        if not robots:
            return found
        lines = np.array([shapely.LineString(p) for p in points])
        radii = self.radii[robots]
        which, near = self._ep_tree.query(
            lines, predicate="dwithin", distance=radii + self.radii.max()
        )
        close = shapely.distance(self._ep_points[near], lines[which])
        keep = close < self._ep_radius[near] + radii[which]
        for k, e in zip(which[keep].tolist(), near[keep].tolist(), strict=True):
            a, owner, kind = robots[k], e % self.n, e // self.n
            if owner != a:
                found[a].append((owner, kind))
        return {a: sorted(found[a]) for a in robots}

    def successors(self) -> list[set[int]]:
        """Successor sets of the precedence graph of the current paths (from the touches)."""
        succ: list[set[int]] = [set() for _ in range(self.n)]
        for j in range(self.n):
            for o, k in self.touch[j]:
                if k == START:
                    succ[o].add(j)  # j's path over o's start: o leaves first
                else:
                    succ[j].add(o)  # j's path over o's goal: j passes first
        return succ

    def replan(self, a: int, tier: np.ndarray) -> tuple[np.ndarray, int, int]:
        cells, heavy, contacts, _ = self.planner.search(
            self.starts[a], self.goals[a], a, self.radii[a], self.endpoints, tier
        )
        return cells, heavy, contacts

    def unavoidable(self, a: int, owner: int, kind: int) -> bool:
        """The endpoint lies in robot a's own start or goal cell: no route avoids it."""
        cell = (self.starts if kind == START else self.goals)[owner]
        return cell == self.starts[a] or cell == self.goals[a]


def _reach(succ: list[set[int]], sources: list[int]) -> np.ndarray:
    """Robots reachable from `sources` (included)."""
    seen = np.zeros(len(succ), dtype=bool)
    stack = list(sources)
    seen[stack] = True
    while stack:
        for w in succ[stack.pop()]:
            if not seen[w]:
                seen[w] = True
                stack.append(w)
    return seen


def _strong_components(succ: list[set[int]]) -> list[list[int]]:
    """The robots on cycles of the graph of successor sets `succ` (PrecedenceGraph.cycles)."""
    edges = np.array([(u, v) for u in range(len(succ)) for v in succ[u]], dtype=np.int64)
    return PrecedenceGraph.from_edges(len(succ), edges).cycles()


def repair_cycles(state: RepairState, max_rounds: int) -> tuple[int, list[list[int]]]:
    """Break the cycles of the precedence graph by re-routing robots of each cycle, for at most
    `max_rounds` rounds (fewer when STALE_ROUNDS rounds in a row do not cut the number of robots
    on cycles by PROGRESS of the fewest so far, or one such round while more than half of the
    robots are on cycles); keeps the paths of the round with the fewest robots on cycles.
    Returns the rounds used and the components still on cycles."""
    best, best_count, stale, rounds = None, None, 0, 0
    while True:
        comps = cycle_components(state.points, state.radii, state.cells, state.planner.cell)
        count = sum(len(c) for c in comps)
        cut = best_count is None or count <= best_count - max(1.0, PROGRESS * best_count)
        stale = 0 if cut else stale + 1
        if best_count is None or count < best_count:
            best, best_count = (state.snapshot(), comps), count
        patience = 1 if 2 * best_count > state.n else STALE_ROUNDS
        if not comps or rounds >= max_rounds or stale >= patience:
            break
        rounds += 1
        todo = [c[0] for c in comps]
        while todo:
            head = todo.pop(0)
            succ = state.successors()
            current = [c for c in _strong_components(succ) if head in c]
            if not current:
                continue  # already broken by an earlier re-route of this round
            comp = current[0]
            todo = [h for h in todo if h not in comp]
            pred: list[set[int]] = [set() for _ in range(state.n)]
            for u, vs in enumerate(succ):
                for v in vs:
                    pred[v].add(u)
            inside = np.zeros(state.n, dtype=bool)
            inside[comp] = True
            desc = _reach(succ, comp) & ~inside
            anc = _reach(pred, comp) & ~inside
            # Contacts outside the component that would close a new cycle: the start of a
            # descendant (it would have to leave first) or the goal of an ancestor.
            tier = np.zeros(2 * state.n, dtype=np.int8)
            tier[state.endpoints.entry[desc, START]] = 1
            tier[state.endpoints.entry[anc, GOAL]] = 1
            if len(comp) <= SMALL_CYCLE and _reroute_one(state, comp, tier):
                continue
            _order_repair(state, comp, tier)
    assert best is not None  # the first round always records one
    state.restore(best[0])  # the current paths when they are the best
    return rounds, best[1]


def _reroute_one(state: RepairState, comp: list[int], outside_tier: np.ndarray) -> bool:
    """Re-route one robot of the component around one start or goal of another robot of the
    component that its path touches (that endpoint becomes forbidden for it): every such
    re-route is tried, the one with the fewest contacts that close new cycles, then the fewest
    contacts, then the least added length is taken. False if none exists."""
    members = set(comp)
    best = None
    for robot in comp:
        for owner, kind in state.touch[robot]:
            if owner not in members or state.unavoidable(robot, owner, kind):
                continue
            k = int(state.endpoints.entry[owner, kind])
            tier = outside_tier.copy()
            tier[list(state.forbid[robot] | {k})] = 2
            cells, heavy, contacts = state.replan(robot, tier)
            if len(cells) == 0:
                continue
            extra = path_length(state.planner.xy(cells), state.planner.cell) - state.lengths[robot]
            key = (heavy, contacts, round(extra, 9), robot, owner, kind)
            if best is None or key < best[0]:
                best = (key, robot, k, cells)
    if best is None:
        return False
    _, robot, k, cells = best
    state.forbid[robot].add(k)
    state.set_path(robot, cells)
    return True


def _order_repair(state: RepairState, comp: list[int], outside_tier: np.ndarray) -> None:
    """Choose an order of the component's robots and re-route those whose paths disagree with
    it: greedily, the next robot is one whose path touches no start of a robot of the
    component still waiting and no goal of one gone before (re-routed around them if need be),
    nor an endpoint outside that would close a new cycle (`outside_tier`); robots whose start
    is in the way of many waiting robots and whose goal is in the way of few go first. When no
    robot can go that way, the one with the fewest such contacts goes."""
    entry = state.endpoints.entry
    waiting = list(comp)
    gone: set[int] = set()
    members = set(comp)
    heavy_outside = outside_tier[entry] == 1  # (n, 2): [robot, START|GOAL]

    def heavy(j: int) -> int:
        count = 0
        for o, k in state.touch[j]:
            if o in members:
                count += (k == START and o not in gone) or (k == GOAL and o in gone)
            else:
                count += bool(heavy_outside[o, k])
        return count

    while waiting:
        touched_start: dict[int, int] = {}
        touched_goal: dict[int, int] = {}
        for r in waiting:
            for o, k in state.touch[r]:
                d = touched_start if k == START else touched_goal
                d[o] = d.get(o, 0) + 1
        order = sorted(waiting, key=lambda j: (touched_goal.get(j, 0) - touched_start.get(j, 0), j))
        tier = outside_tier.copy()
        tier[entry[waiting, START]] = 1
        if gone:
            tier[entry[sorted(gone), GOAL]] = 1
        # (heavy contacts left, rank, robot, new cells or None)
        best: tuple[int, int, int, np.ndarray | None] | None = None
        trials = 0
        for rank, j in enumerate(order):
            h = heavy(j)
            candidate: tuple[int, int, int, np.ndarray | None] = (h, rank, j, None)
            if h > 0 and trials < ORDER_TRIALS:
                trials += 1
                trial, h_new, _ = state.replan(j, tier)
                if len(trial) and h_new < h:
                    candidate = (h_new, rank, j, trial)
            if best is None or candidate[:2] < best[:2]:
                best = candidate
            if best[0] == 0:
                break
        assert best is not None  # `order` is never empty here
        _, _, chosen, cells = best
        if cells is not None:
            state.set_path(chosen, cells)
            state.forbid[chosen].clear()
        gone.add(chosen)
        waiting.remove(chosen)


def cycle_components(
    points: list[np.ndarray],
    radii: np.ndarray,
    cells: list[np.ndarray] | None = None,
    cell: float = 1.0,
) -> list[list[int]]:
    """Strongly connected components with more than one robot (sorted lists, sorted by their
    first robot): the robots on a cycle of the precedence graph. With the paths' `cells` on a
    grid of robots no wider than `grid_endpoint_edges` allows, the edges come from the cells."""
    n = len(points)
    if cells is not None and 2.0 * float(np.max(radii)) < cell * np.sqrt(0.5):
        edges = grid_endpoint_edges(cells)
    else:
        edges = endpoint_precedence_edges(points, radii)
    return PrecedenceGraph.from_edges(n, edges).cycles()


def grid_endpoint_edges(cells: list[np.ndarray]) -> np.ndarray:
    """`endpoint_precedence_edges` of paths between grid cell centres (flat cells), for robots
    with r_i + r_j < cell / sqrt 2: such a path comes within r_i + r_j of a cell's centre only
    by passing through it (any other centre is at least cell / sqrt 2 from it), so i -> j when
    path j visits i's start cell and j -> i when it visits i's goal cell. One pass over the
    cells instead of a spatial query (10,000 robots on a warehouse: 8 s)."""
    n = len(cells)
    owner = np.repeat(np.arange(n), [len(c) for c in cells])
    visited = np.concatenate(cells)
    parts = []
    for kind, first in (("start", True), ("goal", False)):
        robot_at = np.full(int(visited.max()) + 1, -1, dtype=np.int64)
        ends = np.array([c[0] if first else c[-1] for c in cells], dtype=np.int64)
        robot_at[ends[ends <= visited.max()]] = np.flatnonzero(ends <= visited.max())
        hit = robot_at[visited]  # whose start (goal) each visited cell is
        keep = (hit >= 0) & (hit != owner)
        me, other = hit[keep], owner[keep]
        parts.append(np.column_stack([me, other] if kind == "start" else [other, me]))
    edges = np.concatenate(parts).astype(np.int64)
    return np.unique(edges, axis=0) if len(edges) else edges.reshape(0, 2)


def cycle_agents(
    points: list[np.ndarray],
    radii: np.ndarray,
    cells: list[np.ndarray] | None = None,
    cell: float = 1.0,
) -> list[int]:
    return sorted(a for comp in cycle_components(points, radii, cells, cell) for a in comp)

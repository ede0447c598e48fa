"""The priority assignment policy (paper §V): initial ordering, evolution, Lemma-1 stopping."""

from __future__ import annotations

import enum
from collections.abc import Sequence

import numpy as np

from ..planners.base import Termination
from ..planners.precedence import PrecedenceGraph
from ..planners.problem import Problem


class EvolutionHalt(enum.StrEnum):
    """Why the ordering evolution itself ended (the paper's halting properties, and repairs
    that fail); the search then converged."""

    ORDERING_EXHAUSTED = "H(B_max) empty"  # the paper's halting property (i)
    ORDERING_REPEATED = "ordering repeated"  # halting property (ii)
    REPAIR_FAILED = "repair failed"
    INITIAL_UNSCHEDULABLE = "initial ordering unschedulable"
    EVOLUTION_ENDED = "evolution ended"

    @property
    def termination(self) -> Termination:
        return Termination.CONVERGED


def default_iteration_cap(n: int) -> int:
    """Orderings `stsf-n` tries at most on n robots (its iteration limit when none is given)."""
    return 10 * n + 10


def estimated_travel_times(problem: Problem) -> np.ndarray:
    """Eqs. (4)-(6): static time D/V + V/A plus, per conflict zone, the time the other robot
    needs to cross its side of the zone at full speed."""
    inst, m = problem.instance, problem.conflicts
    vmax = np.array([r.vmax for r in inst.robots])
    static = np.array([r.length / r.vmax + r.tau for r in inst.robots])
    if m.n_boxes == 0:
        return static
    n_zones = int(m.conflict.max()) + 1
    waits = np.zeros(inst.n)
    for side in (0, 1):  # robot of `side` waits while the other one crosses its side
        other = 1 - side
        lo = np.full(n_zones, np.inf)
        hi = np.full(n_zones, -np.inf)
        np.minimum.at(lo, m.conflict, m.lo[:, other])
        np.maximum.at(hi, m.conflict, m.hi[:, other])
        robot = np.zeros(n_zones, dtype=np.int64)
        partner = np.zeros(n_zones, dtype=np.int64)
        robot[m.conflict] = m.robot[:, side]
        partner[m.conflict] = m.robot[:, other]
        np.add.at(waits, robot, (hi - lo) / vmax[partner])
    return static + waits


def initial_order(problem: Problem) -> list[int]:
    """Robots by descending estimated travel time, constrained to a topological order of the
    precedence graph (of its condensation when the graph has cycles)."""
    key = -estimated_travel_times(problem)
    graph = problem.precedence
    order = graph.topological_order(priority=key)
    return order if order is not None else graph.condensation_order(key.tolist())


class Ancestors:
    """Transitive predecessors in the precedence graph, computed on demand and cached."""

    def __init__(self, graph: PrecedenceGraph) -> None:
        self.graph = graph
        self._cache: dict[int, np.ndarray] = {}

    def __call__(self, r: int) -> np.ndarray:
        found = self._cache.get(r)
        if found is None:
            seen = set()
            stack = list(self.graph.predecessors[r])
            while stack:
                v = stack.pop()
                if v not in seen:
                    seen.add(v)
                    stack.extend(self.graph.predecessors[v])
            found = self._cache[r] = np.fromiter(seen, dtype=np.int64, count=len(seen))
        return found


def evolve(
    order: list[int], b_max: int, partners: np.ndarray, ancestors: np.ndarray | None = None
) -> list[int] | None:
    """Raise B_max to the highest priority among H(B_max), the higher-priority robots sharing
    boxes with it; the robots from there down to B_max's old place move down by one.

    With `ancestors` (B_max's transitive predecessors in the precedence graph) the ancestors in
    that range move up together with B_max, just above it and in their order, so a topological
    order stays topological; without, the ordering may break the graph and PTS repairs it.
    Returns None when H(B_max) is empty (halting property (i)).
    """
    pos = np.empty(len(order), dtype=np.int64)
    pos[np.asarray(order)] = np.arange(len(order))
    here = pos[b_max]
    higher = pos[partners][pos[partners] < here]
    if ancestors is not None and len(ancestors):
        # an H member that is itself an ancestor cannot be passed: B_max would have to
        # precede it. Only the ones below every ancestor-in-range... keep it simple: drop them
        higher = np.setdiff1d(higher, pos[ancestors])
    if len(higher) == 0:
        return None
    target = int(higher.min())
    moving = [b_max]
    if ancestors is not None and len(ancestors):
        lifted = pos[ancestors][(pos[ancestors] >= target) & (pos[ancestors] < here)]
        moving = [order[k] for k in np.sort(lifted)] + [b_max]
    moved = set(moving)
    rest = [r for r in order[target:] if r not in moved]
    return order[:target] + moving + rest


def repair(order: list[int], robot: int, blockers: Sequence[int]) -> list[int] | None:
    """Move a robot that cannot be scheduled above the planned robots that block it (those
    whose boxes hold its start or their own goal: the precedence graph wants it first)."""
    if not blockers:
        return None
    pos = {r: k for k, r in enumerate(order)}
    target = min(pos[b] for b in blockers)
    if target >= pos[robot]:
        return None
    new = list(order)
    new.pop(pos[robot])
    new.insert(target, robot)
    return new

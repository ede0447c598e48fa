"""The precedence graph and sequential feasibility (DESIGN §7).

A box holding robot i's start forces i to leave before j enters: edge i -> j. A box holding i's
goal forces j to pass before i parks: edge j -> i. If the graph is acyclic the instance is
sequentially feasible: robots can move one at a time in a topological order, each waiting at its
start until all earlier robots are parked, and prioritized planning in any topological order
always succeeds because waiting at the start is always possible.
"""

from __future__ import annotations

import heapq
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .conflicts import ConflictModel
from .geometry import point_segment_distance, segment_pairs_within


@dataclass(frozen=True, eq=False)
class PrecedenceGraph:
    n: int
    successors: tuple[tuple[int, ...], ...]
    predecessors: tuple[tuple[int, ...], ...]

    @classmethod
    def from_edges(cls, n: int, edges: np.ndarray) -> PrecedenceGraph:
        succ: list[set[int]] = [set() for _ in range(n)]
        pred: list[set[int]] = [set() for _ in range(n)]
        for u, v in np.asarray(edges, dtype=np.int64).reshape(-1, 2):
            if u != v:
                succ[u].add(int(v))
                pred[v].add(int(u))
        return cls(n, tuple(tuple(sorted(s)) for s in succ), tuple(tuple(sorted(p)) for p in pred))

    @classmethod
    def from_conflicts(cls, model: ConflictModel) -> PrecedenceGraph:
        return cls.from_edges(model.n_robots, precedence_edges(model))

    @property
    def n_edges(self) -> int:
        return sum(len(s) for s in self.successors)

    def topological_order(self, priority: Sequence[float] | None = None) -> list[int] | None:
        """A topological order, or None if there is a cycle.

        Among robots whose predecessors are all placed, the one with the smallest `priority`
        value comes first (ties and `priority=None`: the smallest index).
        """
        key = list(range(self.n)) if priority is None else list(priority)
        indeg = [len(p) for p in self.predecessors]
        heap = [(key[v], v) for v in range(self.n) if indeg[v] == 0]
        heapq.heapify(heap)
        order = []
        while heap:
            _, v = heapq.heappop(heap)
            order.append(v)
            for w in self.successors[v]:
                indeg[w] -= 1
                if indeg[w] == 0:
                    heapq.heappush(heap, (key[w], w))
        return order if len(order) == self.n else None

    def component_labels(self) -> np.ndarray:
        """The strongly connected component of every robot (scipy's labels)."""
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        u = np.array([a for a in range(self.n) for _ in self.successors[a]], dtype=np.int64)
        v = np.array([b for a in range(self.n) for b in self.successors[a]], dtype=np.int64)
        adjacency = coo_matrix((np.ones(len(u), dtype=np.int8), (u, v)), shape=(self.n, self.n))
        return connected_components(adjacency, directed=True, connection="strong")[1]

    def cycles(self) -> list[list[int]]:
        """The robots on cycles: strongly connected components of more than one robot (sorted
        lists, sorted by their first robot)."""
        if self.n_edges == 0:
            return []
        labels = self.component_labels()
        sizes = np.bincount(labels)
        components: dict[int, list[int]] = {}
        for a in np.flatnonzero(sizes[labels] > 1):
            components.setdefault(int(labels[a]), []).append(int(a))
        return sorted(components.values(), key=lambda c: c[0])

    def condensation_order(self, priority: Sequence[float]) -> list[int]:
        """`topological_order` of the strongly connected components (a cycle's robots together)
        by their smallest `priority`, and by `priority` inside each (ties: the smaller index)."""
        if self.n_edges == 0:
            return sorted(range(self.n), key=lambda r: priority[r])
        labels = self.component_labels()
        edges = [(labels[a], labels[b]) for a in range(self.n) for b in self.successors[a]]
        components = PrecedenceGraph.from_edges(int(labels.max()) + 1, np.array(edges))
        lowest = np.full(components.n, np.inf)
        np.minimum.at(lowest, labels, np.asarray(priority, dtype=float))
        rank = np.empty(components.n, dtype=np.int64)
        rank[np.asarray(components.topological_order(priority=lowest.tolist()))] = np.arange(
            components.n
        )
        return np.lexsort((np.asarray(priority, dtype=float), rank[labels])).tolist()

    def find_cycle(self) -> list[int] | None:
        """Robots of one directed cycle (first robot repeated at the end), or None."""
        colour = [0] * self.n  # 0 new, 1 on stack, 2 done
        parent = [-1] * self.n
        for root in range(self.n):
            if colour[root]:
                continue
            stack = [(root, iter(self.successors[root]))]
            colour[root] = 1
            while stack:
                v, it = stack[-1]
                w = next(it, None)
                if w is None:
                    colour[v] = 2
                    stack.pop()
                elif colour[w] == 0:
                    colour[w] = 1
                    parent[w] = v
                    stack.append((w, iter(self.successors[w])))
                elif colour[w] == 1:
                    cycle = [w]
                    u = v
                    while u != w:
                        cycle.append(u)
                        u = parent[u]
                    cycle.append(w)
                    return cycle[::-1]
        return None


def precedence_edges(model: ConflictModel) -> np.ndarray:
    """Edges (u, v), u must go first, read off the start/goal flags of every box."""
    i, j = model.robot[:, 0], model.robot[:, 1]
    parts = [
        np.column_stack([i, j])[model.start[:, 0]],  # i's start in the box: i leaves first
        np.column_stack([j, i])[model.start[:, 1]],
        np.column_stack([j, i])[model.goal[:, 0]],  # i's goal in the box: j passes first
        np.column_stack([i, j])[model.goal[:, 1]],
    ]
    edges = np.concatenate(parts) if parts else np.zeros((0, 2), dtype=np.int64)
    return np.unique(edges, axis=0) if len(edges) else edges.reshape(0, 2)


def endpoint_precedence_edges(
    paths: Sequence[np.ndarray], radii: Sequence[float] | np.ndarray
) -> np.ndarray:
    """The edges of `precedence_edges` read off the geometry alone, without a conflict model.

    A box holds robot i's start exactly when the start lies within r_i + r_j of path j (the box
    cover is exact at the ends, DESIGN §5), and likewise for goals. So i -> j when path j passes
    closer than r_i + r_j to i's start, and j -> i when it passes that close to i's goal. Path
    planners use this to find and break cycles cheaply (one STRtree query). `paths` are (k, 2)
    or (k, 3) polylines, all of one dimension, `radii` the robots' radii (plain data: no
    Instance needed).
    """
    import shapely

    n = len(paths)
    if n < 2:
        return np.zeros((0, 2), dtype=np.int64)
    radius = np.asarray(radii, dtype=float)
    if np.shape(paths[0])[-1] != 2:
        return _endpoint_edges_any_dim([np.asarray(p, dtype=float) for p in paths], radius)
    # one tree over the segments, not the polylines: a long path's box covers most of a map,
    # and every endpoint would be measured against all of it (maze-128-128-2 at 400 agents:
    # 1.8 s a query); a point is near a polyline exactly when it is near one of its segments
    sizes = np.array([len(p) - 1 for p in paths])
    seg_owner = np.repeat(np.arange(n), sizes)
    p0 = np.concatenate([np.asarray(p, dtype=float)[:-1] for p in paths])
    p1 = np.concatenate([np.asarray(p, dtype=float)[1:] for p in paths])
    segments = shapely.linestrings(np.stack([p0, p1], axis=1))
    tree = shapely.STRtree(segments)
    parts = []
    for kind, points in (
        ("start", shapely.points([p[0] for p in paths])),
        ("goal", shapely.points([p[-1] for p in paths])),
    ):
        owner, seg = tree.query(points, predicate="dwithin", distance=radius + radius.max())
        other = seg_owner[seg]
        keep = owner != other
        owner, other, seg = owner[keep], other[keep], seg[keep]
        close = shapely.distance(points[owner], segments[seg]) < radius[owner] + radius[other]
        owner, other = owner[close], other[close]
        pair = (owner, other) if kind == "start" else (other, owner)
        parts.append(np.column_stack(pair))
    edges = np.concatenate(parts).astype(np.int64)
    return np.unique(edges, axis=0) if len(edges) else edges.reshape(0, 2)


def _endpoint_edges_any_dim(paths: Sequence[np.ndarray], radii: np.ndarray) -> np.ndarray:
    """`endpoint_precedence_edges` for paths of any dimension, from `endpoint_contacts`."""
    me, is_start, other, _ = endpoint_contacts(paths, radii)
    edges = np.concatenate(
        [
            np.column_stack([me[is_start], other[is_start]]),  # i's start near j: i first
            np.column_stack([other[~is_start], me[~is_start]]),  # i's goal near j: j first
        ]
    ).astype(np.int64)
    return np.unique(edges, axis=0) if len(edges) else edges.reshape(0, 2)


def endpoint_contacts(
    paths: Sequence[np.ndarray], radii: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Every start or goal that another robot's path passes closer than r_i + r_j, as arrays
    (robot i of the endpoint, whether it is i's start, robot j, the index of j's segment among
    its path's segments): the starts and goals join the path segments as zero-length segments
    in one `segment_pairs_within` query, and each (endpoint, other robot's segment) pair is
    decided by the exact point-to-segment distance."""
    n = len(paths)
    radii = np.asarray(radii, dtype=float)
    sizes = np.array([len(p) - 1 for p in paths])
    p0 = np.concatenate([p[:-1] for p in paths])
    p1 = np.concatenate([p[1:] for p in paths])
    starts = np.array([p[0] for p in paths])
    goals = np.array([p[-1] for p in paths])
    owner = np.concatenate([np.repeat(np.arange(n), sizes), np.arange(n), np.arange(n)])
    kind = np.concatenate([np.zeros(len(p0), int), np.ones(n, int), np.full(n, 2)])  # seg/s/g
    local = np.concatenate([np.arange(len(p0)) - np.repeat(np.cumsum(sizes) - sizes, sizes)])
    q0 = np.concatenate([p0, starts, goals])
    q1 = np.concatenate([p1, starts, goals])
    a, b = segment_pairs_within(q0, q1, radii[owner], owner=owner)
    # orient every pair as (endpoint, segment); pairs of two segments or two endpoints go
    swap = kind[a] == 0
    point, seg = np.where(swap, b, a), np.where(swap, a, b)
    keep = (kind[point] != 0) & (kind[seg] == 0)
    point, seg = point[keep], seg[keep]
    me, other = owner[point], owner[seg]
    close = point_segment_distance(q0[point], q0[seg], q1[seg]) < radii[me] + radii[other]
    point, seg, me, other = point[close], seg[close], me[close], other[close]
    return me, kind[point] == 1, other, local[seg]

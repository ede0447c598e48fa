"""Cycles and orders of the precedence graph (planners/precedence.py): one place for both."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from stsf.planners.precedence import PrecedenceGraph


@st.composite
def graphs(draw):
    n = draw(st.integers(1, 9))
    edges = draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)), max_size=20))
    key = draw(st.lists(st.floats(-5, 5), min_size=n, max_size=n))
    return PrecedenceGraph.from_edges(n, np.array(edges, dtype=np.int64).reshape(-1, 2)), key


def _reaches(graph: PrecedenceGraph, a: int, b: int) -> bool:
    seen, stack = {a}, [a]
    while stack:
        for w in graph.successors[stack.pop()]:
            if w == b:
                return True
            if w not in seen:
                seen.add(w)
                stack.append(w)
    return False


@settings(max_examples=200, deadline=None)
@given(graphs())
def test_cycles_are_the_robots_that_reach_each_other(case):
    graph, _ = case
    on_cycle = {r for comp in graph.cycles() for r in comp}
    for comp in graph.cycles():
        assert all(_reaches(graph, a, b) for a in comp for b in comp if a != b)
    for r in range(graph.n):
        assert (r in on_cycle) == any(
            _reaches(graph, r, q) and _reaches(graph, q, r) for q in range(graph.n) if q != r
        )
    assert (graph.find_cycle() is None) == (not on_cycle) == (graph.topological_order() is not None)


@settings(max_examples=200, deadline=None)
@given(graphs())
def test_the_condensation_order_keeps_every_edge_between_components(case):
    graph, key = case
    order = graph.condensation_order(key)
    assert sorted(order) == list(range(graph.n))
    position = {r: k for k, r in enumerate(order)}
    labels = graph.component_labels()
    for u in range(graph.n):
        for v in graph.successors[u]:
            if labels[u] != labels[v]:
                assert position[u] < position[v]
    if graph.topological_order() is not None and not graph.cycles():
        assert graph.topological_order(priority=key) is not None

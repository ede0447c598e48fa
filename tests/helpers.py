"""Test helpers: tiny hand-made instances and hypothesis strategies for random ones."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from stsf.heuristics.pts import PTS
from stsf.planners.instance import Instance, Robot
from stsf.planners.problem import Problem


def robot(rid: str, path, radius=0.3, vmax=0.15, amax=0.15) -> Robot:
    return Robot(rid, radius, vmax, amax, np.asarray(path, dtype=float))


def instance(*robots: Robot, name: str = "test") -> Instance:
    return Instance(name=name, robots=tuple(robots), meta={})


coords = st.floats(min_value=0.0, max_value=10.0, allow_nan=False, allow_infinity=False)
points = st.tuples(coords, coords)


@st.composite
def polylines(draw, min_points=2, max_points=4):
    pts = draw(st.lists(points, min_size=min_points, max_size=max_points))
    path = np.array(pts, dtype=float)
    seg = np.hypot(*np.diff(path, axis=0).T)
    if np.any(seg < 0.05):
        from hypothesis import reject

        reject()
    return path


@st.composite
def robot_pairs(draw):
    """Two robots with random polylines, radii and speeds (no start/goal validity required)."""
    pa, pb = draw(polylines()), draw(polylines())
    ra = draw(st.floats(0.1, 1.0))
    rb = draw(st.floats(0.1, 1.0))
    va, vb = draw(st.floats(0.05, 0.5)), draw(st.floats(0.05, 0.5))
    aa, ab = draw(st.floats(0.05, 0.5)), draw(st.floats(0.05, 0.5))
    return instance(robot("a", pa, ra, va, aa), robot("b", pb, rb, vb, ab))


def run_matches_fresh_pts(pts: PTS, problem: Problem, order: list[int]) -> bool:
    """Runs `pts` (which may keep state from earlier orderings) on `order` and asserts that it
    ends as a fresh PTS on `order` does; whether the ordering schedules every robot."""
    outcome = pts.run(order)
    fresh = PTS(problem)
    expected = fresh.run(order)
    assert outcome.ok == expected.ok
    if outcome.ok:
        assert outcome.actuation_time == expected.actuation_time
        for a, b in zip(pts.schedules(), fresh.schedules(), strict=True):
            assert np.array_equal(a, b)
    return outcome.ok


def search_state(planner, **fields):
    """A `SearchState` of stsf-lns's phases for a phase test: no routing, no early plan, no
    operators but what `fields` give."""
    from stsf.heuristics.lns.state import SearchState

    defaults = dict(
        problem=None,
        clock=None,
        policy=planner.policy,
        routed_anew=False,
        rerouting=False,
        early=None,
        stats={},
        pts=None,
        evolution=None,
    )
    return SearchState(**{**defaults, **fields})

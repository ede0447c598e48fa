"""The verifier's space-time broad phase against the check it replaces: every pair whose paths
come within r_i + r_j, measured exactly over its whole motion (small random plans, 2-D and 3-D,
valid and with planted collisions); and its compiled grid against brute force."""

from __future__ import annotations

import importlib
from itertools import combinations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stsf.planners import proximity
from stsf.planners.geometry import segment_distance
from stsf.planners.instance import Instance, Robot
from stsf.planners.timing import realize
from stsf.planners.trajectory import Trajectory
from stsf.planners.verify import DEFAULT_TOL, min_separation, verify

# `stsf.planners` re-exports the function `verify` under the module's own name
V = importlib.import_module("stsf.planners.verify")


# ----------------------------------------------------------------------------- the old check


def paths_within(inst: Instance, i: int, j: int, tol: float = DEFAULT_TOL) -> bool:
    a, b = inst.robots[i], inst.robots[j]
    gap = segment_distance(a.path[:-1, None], a.path[1:, None], b.path[None, :-1], b.path[None, 1:])
    return bool(gap.min() <= a.radius + b.radius + tol)


def whole_motion_minimum(inst: Instance, trajectories, i: int, j: int) -> tuple[float, float]:
    """(distance, t): the exact closest approach of robots i and j from t = 0 to the later
    arrival, cut at every knot and path vertex of either (the all-pairs check's pieces)."""
    motion = V._Motion(inst, list(trajectories))
    cuts = [np.zeros(1)]
    for r in (i, j):
        robot = inst.robots[r]
        cuts.append(trajectories[r].knots[:, 0])
        inner = robot.cumulative_length[1:-1]
        zero = np.zeros(len(inner))
        cuts.append(motion.time_to_travel(np.full(len(inner), r), zero, zero, inner))
    end = max(trajectories[i].arrival, trajectories[j].arrival)
    t = np.unique(np.clip(np.concatenate(cuts), 0.0, end))
    t0, t1 = t[:-1], t[1:]
    mid, half = 0.5 * (t0 + t1), 0.5 * (t1 - t0)
    sa = motion.state(np.full(len(mid), i), mid)
    sb = motion.state(np.full(len(mid), j), mid)
    rel, vel, acc = sa.pos - sb.pos, sa.vel - sb.vel, 0.5 * (sa.acc - sb.acc)
    best = (np.inf, 0.0)
    for k in range(len(mid)):  # the roots of the cubic derivative of the squared distance
        x, v, a = rel[k], vel[k], acc[k]
        cubic = [4 * a @ a, 6 * v @ a, 2 * (v @ v + 2 * x @ a), 2 * x @ v]
        roots = np.roots(np.trim_zeros(cubic, "f")) if np.any(cubic) else []
        s = [-half[k], half[k], *(r.real for r in roots if abs(r.imag) < 1e-12)]
        s = np.clip(s, -half[k], half[k])
        dist = np.linalg.norm(x + np.outer(s, v) + np.outer(s * s, a), axis=1)
        j = int(np.argmin(dist))
        best = min(best, (float(dist[j]), float(mid[k] + s[j])))
    return best


def old_check(inst: Instance, trajectories, tol: float = DEFAULT_TOL):
    """(colliding pairs, min separation or None, pairs checked) of the all-pairs check."""
    near = [(i, j) for i, j in combinations(range(inst.n), 2) if paths_within(inst, i, j)]
    if not near:
        return set(), None, 0, {}
    closest = {}
    for i, j in combinations(range(inst.n), 2):
        dist, _ = whole_motion_minimum(inst, trajectories, i, j)
        closest[(i, j)] = dist / (inst.robots[i].radius + inst.robots[j].radius)
    reach = {(i, j): inst.robots[i].radius + inst.robots[j].radius for i, j in closest}
    hits = {p for p in near if closest[p] * reach[p] < reach[p] - tol}
    return hits, min(closest.values()), len(near), {p: closest[p] * reach[p] for p in closest}


# ----------------------------------------------------------------------------- random plans


@st.composite
def random_plans(draw, dim: int):
    """2 to 6 robots on random polylines in a small box (so that paths cross), each waiting
    at random checkpoints; with `planted`, one more robot rides a copy of robot 0's motion
    shifted by less than the safety distance (a collision all along)."""
    n = draw(st.integers(2, 6))
    coord = st.floats(0.0, 8.0, allow_nan=False, allow_infinity=False)
    robots, trajectories = [], []
    for k in range(n):
        points = draw(st.lists(st.tuples(*[coord] * dim), min_size=2, max_size=4))
        path = np.array(points, dtype=float)
        if np.any(np.linalg.norm(np.diff(path, axis=0), axis=1) < 0.05):
            path = np.vstack([path[0], path[0] + np.eye(dim)[0] * 3.0])
        radius = draw(st.floats(0.1, 0.8))
        vmax, amax = draw(st.floats(0.2, 1.0)), draw(st.floats(0.2, 1.0))
        robots.append(Robot(f"r{k}", radius, vmax, amax, path))
    if draw(st.booleans()):
        shift = np.array(draw(st.lists(st.floats(-1, 1), min_size=dim, max_size=dim)))
        shift *= draw(st.floats(0.0, 0.95)) * 2 * robots[0].radius / max(np.linalg.norm(shift), 1)
        r0 = robots[0]
        robots.append(Robot("twin", r0.radius, r0.vmax, r0.amax, r0.path + shift))
    for robot in robots:
        c = robot.cumulative_length
        c = np.unique(np.concatenate([c, np.linspace(0, c[-1], draw(st.integers(2, 5)))]))
        travel = np.diff(c) / robot.vmax
        waits = draw(st.lists(st.floats(0, 15), min_size=len(travel), max_size=len(travel)))
        departures = np.cumsum(np.array(waits) + np.concatenate([[0.0], travel[:-1]]))
        knots = realize(c, departures, robot.vmax, robot.vmax / robot.amax)
        trajectories.append(Trajectory(robot.id, knots))
    if robots[-1].id == "twin":
        trajectories[-1] = Trajectory("twin", trajectories[0].knots.copy())
    return Instance("random", tuple(robots)), trajectories


def _agrees_with_the_old_check(inst: Instance, trajectories) -> None:
    report = verify(inst, trajectories)
    hits, separation, checked, distance = old_check(inst, trajectories)
    assert report.pairs_checked == checked
    index = {r.id: k for k, r in enumerate(inst.robots)}
    found = {tuple(sorted((index[c.robot_i], index[c.robot_j]))) for c in report.collisions}
    # every collision the old check finds (deeper than the tolerance by more than rounding)
    reach = {p: inst.robots[p[0]].radius + inst.robots[p[1]].radius for p in distance}
    deep = {p for p in hits if distance[p] < reach[p] - DEFAULT_TOL - 1e-9}
    if len(found) < V.MAX_ERRORS:
        assert deep <= found
    else:  # the report lists the first MAX_ERRORS colliding pairs and no more
        assert len(found) == V.MAX_ERRORS and len(hits) >= V.MAX_ERRORS
    for p in found:  # and none it does not
        assert distance[p] < reach[p] - DEFAULT_TOL + 1e-9
    assert report.valid == (not found)
    if separation is None:
        assert report.min_separation is None
        assert min_separation(inst, trajectories) == np.inf
    else:
        assert report.min_separation == pytest.approx(separation, abs=1e-9)
        assert min_separation(inst, trajectories) == pytest.approx(separation, abs=1e-9)
        i, j, t = report.closest
        pair = tuple(sorted((index[i], index[j])))
        assert distance[pair] / reach[pair] == pytest.approx(separation, abs=1e-9)


@settings(max_examples=150, deadline=None)
@given(random_plans(dim=2))
def test_the_broad_phase_finds_what_the_all_pairs_check_finds_in_the_plane(case):
    _agrees_with_the_old_check(*case)


@settings(max_examples=100, deadline=None)
@given(random_plans(dim=3))
def test_the_broad_phase_finds_what_the_all_pairs_check_finds_in_space(case):
    _agrees_with_the_old_check(*case)


@settings(max_examples=25, deadline=None)
@given(random_plans(dim=2))
def test_small_chunks_change_nothing(case):
    """The same report when the grid's output comes in tiny chunks."""
    inst, trajectories = case
    whole = verify(inst, trajectories)
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(proximity, "PAIRS_PER_CHUNK", 2)
        chunked = verify(inst, trajectories)
    assert chunked.errors == whole.errors
    assert chunked.min_separation == whole.min_separation
    assert chunked.pairs_checked == whole.pairs_checked


def test_robots_on_lanes_get_their_minimum_beyond_the_first_windows():
    """Robots side by side on parallel lanes two safety distances apart (beyond the first
    windows' reach); a crossing robot passes every lane after the lane robots have arrived.
    Its path meets every lane's (six pairs checked), and the minimum over all pairs is found
    by widening the windows: neighbouring lanes, 2.0, not the crossings."""
    radius, spacing = 0.3, 1.2
    lane = [[0.0, 0.0], [20.0, 0.0]]
    robots = [Robot(f"l{k}", radius, 1.0, 1.0, np.array(lane) + [0, k * spacing]) for k in range(6)]
    robots.append(Robot("x", radius, 1.0, 1.0, np.array([[10.0, -5.0], [10.0, 10.0]])))
    inst = Instance("lanes", tuple(robots))
    knots = [realize(np.array([0.0, 20.0]), np.array([0.0]), 1.0, 1.0) for _ in range(6)]
    knots.append(realize(np.array([0.0, 15.0]), np.array([40.0]), 1.0, 1.0))
    trajectories = [Trajectory(r.id, k) for r, k in zip(robots, knots, strict=True)]
    assert spacing / (2 * radius) > V.FIRST_REACH
    report = verify(inst, trajectories)
    assert report.valid, report.errors
    assert report.pairs_checked == 6
    assert report.min_separation == pytest.approx(spacing / (2 * radius), abs=1e-9)
    assert report.closest[0].startswith("l") and report.closest[1].startswith("l")
    assert min_separation(inst, trajectories) == pytest.approx(report.min_separation, abs=1e-12)


# ----------------------------------------------------------------------------- the grid


boxes = st.integers(2, 40).flatmap(
    lambda n: st.tuples(
        st.lists(st.integers(0, 6), min_size=n, max_size=n),
        st.lists(st.tuples(*[st.floats(0, 10)] * 4), min_size=n, max_size=n),
        st.lists(st.tuples(*[st.floats(0, 3)] * 4), min_size=n, max_size=n),
        st.integers(1, 50),
    )
)


@settings(max_examples=100, deadline=None)
@given(boxes)
def test_box_pairs_are_the_overlapping_boxes_of_different_owners(case):
    owners, corners, sizes, cap = case
    order = np.argsort(owners, kind="stable")
    owner = np.asarray(owners)[order]
    lo = np.asarray(corners, dtype=float)[order]
    hi = lo + np.asarray(sizes, dtype=float)[order]
    found = [
        (int(p), int(q))
        for a, b in proximity.box_pairs(lo, hi, owner, cap)
        for p, q in zip(a, b, strict=True)
    ]
    assert len(found) == len(set(found))
    expected = {
        (p, q)
        for p in range(len(lo))
        for q in range(len(lo))
        if owner[p] < owner[q] and np.all(lo[p] <= hi[q]) and np.all(lo[q] <= hi[p])
    }
    assert set(found) == expected


@settings(max_examples=100, deadline=None)
@given(
    st.integers(2, 3).flatmap(
        lambda dim: st.lists(
            st.tuples(
                st.lists(st.tuples(*[st.floats(0, 20)] * dim), min_size=2, max_size=5),
                st.floats(0.05, 2.0),
            ),
            min_size=2,
            max_size=12,
        )
    ),
    st.integers(1, 20),
)
def test_polyline_pairs_within_are_the_paths_within_reach(robots, cap):
    paths = [np.array(points, dtype=float) for points, _ in robots]
    reach = np.array([r for _, r in robots])
    found = [
        (int(i), int(j))
        for a, b in proximity.polyline_pairs_within(paths, reach, cap)
        for i, j in zip(a, b, strict=True)
    ]
    assert len(found) == len(set(found))
    for i, j in combinations(range(len(paths)), 2):
        p, q = paths[i], paths[j]
        gap = segment_distance(p[:-1, None], p[1:, None], q[None, :-1], q[None, 1:]).min()
        if gap <= reach[i] + reach[j] - 1e-9:
            assert (i, j) in found
        if gap > reach[i] + reach[j] + 1e-6:
            assert (i, j) not in found


def test_the_report_lists_the_first_colliding_pairs_up_to_its_limit():
    """Seven robots on one motion: 21 colliding pairs, of which the report lists MAX_ERRORS
    (found by hypothesis: the limit, not a missed pair)."""
    path = np.array([[0.0, 0.0], [3.0, 0.0]])
    knots = np.array([[0, 0, 0], [1, 0.5, 1], [3, 2.5, 1], [4, 3, 0]], dtype=float)
    robots = tuple(Robot(f"r{k}", 0.5, 1.0, 1.0, path) for k in range(7))
    report = verify(Instance("same", robots), [Trajectory(r.id, knots.copy()) for r in robots])
    assert not report.valid
    assert report.pairs_checked == 21
    assert len(report.collisions) == V.MAX_ERRORS
    assert len({(c.robot_i, c.robot_j) for c in report.collisions}) == V.MAX_ERRORS


@settings(max_examples=60, deadline=None)
@given(random_plans(dim=2))
def test_keeps_apart_decides_what_min_separation_measures(case):
    """The decision (windows within the reach alone) agrees with the exact minimum."""
    inst, trajectories = case
    assert V.keeps_apart(inst, trajectories) == (min_separation(inst, trajectories) >= 1.0)

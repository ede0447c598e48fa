"""3-D instances (drone shows): spheres on paths in space, through the same hub as in 2-D."""

from __future__ import annotations

import json

import numpy as np
import pytest
import shapely
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from stsf.benchmarks.instances.generate import generate
from stsf.planners.conflicts import build_conflict_model
from stsf.planners.geometry import (
    path_lines,
    point_at,
    point_segment_distance,
    segment_distance,
    segment_pairs_within,
    stadium_interval,
)
from stsf.planners.instance import InputError, Instance, Robot, rest_to_rest_time
from stsf.planners.obstacles import clearance_violations
from stsf.planners.precedence import endpoint_precedence_edges, precedence_edges
from stsf.planners.problem import Problem
from stsf.planners.registry import make_planner
from stsf.planners.trajectory import Trajectory
from stsf.planners.verify import verify

from .helpers import instance, robot

coords = st.floats(min_value=0.0, max_value=10.0, allow_nan=False, allow_infinity=False)
points3 = st.tuples(coords, coords, coords)


def unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def lifted(inst: Instance, z: float) -> Instance:
    """The same instance in space, every path at height z."""
    robots = tuple(
        Robot(r.id, r.radius, r.vmax, r.amax, np.column_stack([r.path, np.full(len(r.path), z)]))
        for r in inst.robots
    )
    return Instance(inst.name + "-3d", robots, dict(inst.meta))


# ----------------------------------------------------------------------------- geometry


@settings(max_examples=300, deadline=None)
@given(
    points3,
    st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)),
    points3,
    points3,
    st.floats(0.05, 3.0),
    st.booleans(),
)
def test_capsule_interval_matches_sampling(p0, direction, q0, q1, radius, along_segment):
    p0, q0, q1 = (np.array(x, dtype=float) for x in (p0, q0, q1))
    assume(np.linalg.norm(q1 - q0) > 1e-3)
    # lines parallel to the segment are the delicate case of the cylinder: draw them too
    direction = q1 - q0 if along_segment else np.array(direction)
    assume(np.linalg.norm(direction) > 1e-3)
    u = unit(direction)
    lo, hi = stadium_interval(p0, u, q0, q1, np.array(radius))
    s = np.linspace(-20, 20, 4001)
    dist = point_segment_distance(p0 + s[:, None] * u, q0, q1)
    inside = (s > lo) & (s < hi)
    assert np.all(inside[dist < radius - 1e-7])
    assert not np.any(inside[dist > radius + 1e-7])


@settings(max_examples=200, deadline=None)
@given(points3, points3, points3, points3)
@example((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.192092896e-07), (4.0, 0.0, 0.0))  # nearly
def test_segment_distance_is_the_sampled_minimum(p0, p1, q0, q1):  # parallel: an endpoint's
    p0, p1, q0, q1 = (np.array(x, dtype=float) for x in (p0, p1, q0, q1))
    ours = float(segment_distance(p0, p1, q0, q1))
    s = np.linspace(0, 1, 201)
    a = p0 + s[:, None] * (p1 - p0)
    b = q0 + s[:, None] * (q1 - q0)
    sampled = np.linalg.norm(a[:, None] - b[None], axis=-1).min()
    # the sampled minimum is attained by real points (an upper bound) and is at most half a
    # sample step from the true one on each segment
    step = 0.5 * (np.linalg.norm(p1 - p0) + np.linalg.norm(q1 - q0)) / 200
    assert sampled - step - 1e-9 <= ours <= sampled + 1e-9


def test_segment_distance_in_the_plane_matches_shapely():
    rng = np.random.default_rng(3)
    seg = rng.uniform(0, 5, (2000, 4, 2))
    seg[:200, 1] = seg[:200, 0]  # points
    seg[200:400, 3] = seg[200:400, 2] + 0.5 * (seg[200:400, 1] - seg[200:400, 0])  # parallel
    ours = segment_distance(seg[:, 0], seg[:, 1], seg[:, 2], seg[:, 3])
    theirs = shapely.distance(shapely.linestrings(seg[:, :2]), shapely.linestrings(seg[:, 2:]))
    assert np.abs(ours - theirs).max() < 1e-9


def test_broad_phase_finds_exactly_the_close_pairs():
    rng = np.random.default_rng(7)
    p0 = rng.uniform(0, 20, (300, 3))
    p1 = p0 + rng.normal(0, 3, (300, 3))
    p1[:30, :2] = p0[:30, :2]  # vertical segments: a point in the x-y index
    p1[30:40] = p0[30:40]  # zero length
    reach = rng.uniform(0.2, 1.0, 300)
    owner = rng.integers(0, 150, 300)
    a, b = segment_pairs_within(p0, p1, reach, owner=owner)
    i, j = np.triu_indices(300, 1)
    d = segment_distance(p0[i], p1[i], p0[j], p1[j])
    want = (d <= reach[i] + reach[j]) & (owner[i] != owner[j])
    flip = owner[i] > owner[j]
    i, j = np.where(flip, j, i), np.where(flip, i, j)
    expected = set(zip(i[want].tolist(), j[want].tolist(), strict=True))
    assert set(zip(a.tolist(), b.tolist(), strict=True)) == expected
    assert np.all(owner[a] < owner[b])
    assert np.all(np.diff(a * 300 + b) > 0)  # sorted, distinct


def test_planar_only_helpers_refuse_3d_paths():
    with pytest.raises(ValueError, match="planar"):
        path_lines([np.zeros((2, 3))])
    square = shapely.box(0, 0, 1, 1)
    with pytest.raises(ValueError, match="2-D"):
        clearance_violations([np.array([[2.0, 0, 0], [3, 0, 0]])], [0.3], (square,))


# ----------------------------------------------------------------------------- conflict model


def canonical_boxes(model):
    """Boxes in a canonical order (the broad phases of 2-D and 3-D list pairs differently),
    keyed on ends rounded to 1e-7 m so that rounding noise does not reorder them."""
    lo, hi = np.round(model.lo, 7), np.round(model.hi, 7)
    order = np.lexsort(
        (hi[:, 1], lo[:, 1], hi[:, 0], lo[:, 0], model.robot[:, 1], model.robot[:, 0])
    )
    return {name: getattr(model, name)[order] for name in ("robot", "lo", "hi", "start", "goal")}


def pieces(model):
    """Per convex piece (the boxes of one segment pair): robots, the union of its boxes' ranges,
    its flags and its box count, in a canonical order."""
    k = model.conflict
    n = k.max() + 1
    lo = np.full((n, 2), np.inf)
    hi = np.full((n, 2), -np.inf)
    np.minimum.at(lo, k, model.lo)
    np.maximum.at(hi, k, model.hi)
    robot = np.zeros((n, 2), dtype=np.int64)
    robot[k] = model.robot
    start, goal = np.zeros((n, 2), dtype=bool), np.zeros((n, 2), dtype=bool)
    np.logical_or.at(start, k, model.start)
    np.logical_or.at(goal, k, model.goal)
    count = np.bincount(k, minlength=n)
    rlo = np.round(lo, 7)
    order = np.lexsort((rlo[:, 1], rlo[:, 0], robot[:, 1], robot[:, 0]))
    return robot[order], lo[order], hi[order], start[order], goal[order], count[order]


GENERATED = [("paper", 40, 1), ("crossing", 16, 2), ("corridor", 20, 3)]


@pytest.mark.parametrize("family, n, seed", GENERATED)
def test_constant_height_gives_the_planar_conflict_model(family, n, seed):
    """One box per piece: the same boxes, flags and checkpoints as the planar model (up to
    rounding: the capsule's cylinder and the stadium's strip round differently)."""
    flat = generate(family, n, seed)
    high = lifted(flat, 12.5)
    m2 = build_conflict_model(flat, slice_factor=None)
    m3 = build_conflict_model(high, slice_factor=None)
    assert m3.n_boxes == m2.n_boxes > 0
    b2, b3 = canonical_boxes(m2), canonical_boxes(m3)
    assert np.array_equal(b2["robot"], b3["robot"])
    assert np.array_equal(b2["start"], b3["start"]) and np.array_equal(b2["goal"], b3["goal"])
    assert np.abs(b2["lo"] - b3["lo"]).max() < 1e-9
    assert np.abs(b2["hi"] - b3["hi"]).max() < 1e-9
    for c2, c3 in zip(m2.checkpoints, m3.checkpoints, strict=True):
        assert len(c2) == len(c3) and np.abs(c2 - c3).max() < 1e-9
    edges = precedence_edges(m3)
    assert np.array_equal(edges, precedence_edges(m2))
    assert np.array_equal(
        endpoint_precedence_edges([r.path for r in high.robots], [r.radius for r in high.robots]),
        edges,
    )


@pytest.mark.parametrize("family, n, seed", GENERATED)
def test_constant_height_slices_the_same_pieces(family, n, seed):
    """Sliced: every piece has the same extent, flags and number of boxes. (Which side a piece
    is sliced along is decided by comparing its two ranges, and a straight crossing has two
    ranges of equal length: there rounding may pick the other side, so the slices themselves
    are not compared.)"""
    flat = generate(family, n, seed)
    m2 = build_conflict_model(flat)
    m3 = build_conflict_model(lifted(flat, -4.0))
    assert m3.n_boxes == m2.n_boxes
    p2, p3 = pieces(m2), pieces(m3)
    for name, x2, x3 in zip(("robot", "lo", "hi", "start", "goal", "count"), p2, p3, strict=True):
        if x2.dtype == float:
            assert np.abs(x2 - x3).max() < 1e-9, name
        else:
            assert np.array_equal(x2, x3), name


def test_spheres_conflict_in_height():
    # the x-y projections cross, the heights differ by 0.5 < 0.6 (conflict) and 0.7 (none)
    near = instance(robot("a", [[0, 5, 0], [10, 5, 0]]), robot("b", [[5, 0, 0.5], [5, 10, 0.5]]))
    far = instance(robot("a", [[0, 5, 0], [10, 5, 0]]), robot("b", [[5, 0, 0.7], [5, 10, 0.7]]))
    model = build_conflict_model(near, slice_factor=None)
    assert model.n_boxes == 1
    half = np.sqrt(0.6**2 - 0.5**2)  # the section of the capsule at height 0.5
    assert np.allclose(model.lo[0], [5 - half, 5 - half]) and np.allclose(
        model.hi[0], [5 + half, 5 + half]
    )
    assert build_conflict_model(far).n_boxes == 0


def test_climbing_paths_get_exact_start_and_goal_flags():
    # b rises vertically right next to a's start; a climbs diagonally over b's goal
    inst = instance(
        robot("a", [[0, 0, 0], [8, 0, 6]]),
        robot("b", [[0.5, 0, -3], [0.5, 0, 0.2], [4, 0, 3.6]]),
    )
    model = build_conflict_model(inst)
    a, b = inst.robots
    reach = a.radius + b.radius
    for side, (me, other) in enumerate([(a, b), (b, a)]):
        segments = (other.path[:-1], other.path[1:])
        d_start = point_segment_distance(me.start, *segments).min()
        d_goal = point_segment_distance(me.goal, *segments).min()
        assert bool(model.start[:, side].any()) == (d_start < reach)
        assert bool(model.goal[:, side].any()) == (d_goal < reach)
    assert model.start[:, 0].any()  # b passes a's start


# ----------------------------------------------------------------------------- verifier


def crossing_in_height(dz: float, lag: float) -> tuple[Instance, list[Trajectory]]:
    """a along x at z = 0, b along y at height dz, both through the origin at 1 m/s (cruising
    there: tau = 1 s), b `lag` seconds behind."""
    inst = instance(
        robot("a", [[-5, 0, 0], [5, 0, 0]], vmax=1.0, amax=1.0),
        robot("b", [[0, -5, dz], [0, 5, dz]], vmax=1.0, amax=1.0),
    )
    problem = Problem.build(inst)
    plan = [problem.timing.no_wait(0, 0.0), problem.timing.no_wait(1, lag)]
    return inst, problem.realize(plan)


@pytest.mark.parametrize("margin", [1e-4, -1e-3])
def test_verifier_certifies_a_near_miss_and_catches_a_collision_in_space(margin):
    # Relative to the crossing, a is at (t, 0, 0) and b at (0, t - lag, dz): the closest
    # approach is sqrt(lag^2 / 2 + dz^2), which the lag sets to 0.6 + margin.
    dz, reach = 0.3, 0.6
    lag = np.sqrt(2 * ((reach + margin) ** 2 - dz**2))
    inst, trajectories = crossing_in_height(dz, lag)
    t = np.linspace(0, 20, 400001)
    a, b = inst.robots
    pa = point_at(a.path, a.cumulative_length, trajectories[0].distance(t))
    pb = point_at(b.path, b.cumulative_length, trajectories[1].distance(t))
    assert np.linalg.norm(pa - pb, axis=1).min() - reach == pytest.approx(margin, abs=1e-6)
    report = verify(inst, trajectories)
    assert report.pairs_checked == 1
    if margin > 0:
        assert report.valid, report.errors
    else:
        assert not report.valid
        # reported where the sampling first finds it: deeper than tol, never deeper than true
        assert 1e-6 < report.collisions[0].penetration <= -margin + 1e-9


def test_verifier_uses_the_height():
    # the x-y projections cross at the same instant; 0.55 apart in z collides, 0.65 does not
    # (and is not even a candidate pair)
    inst, trajectories = crossing_in_height(0.55, 0.0)
    hit = verify(inst, trajectories)
    assert not hit.valid and 1e-6 < hit.collisions[0].penetration <= 0.05 + 1e-9
    inst, trajectories = crossing_in_height(0.65, 0.0)
    report = verify(inst, trajectories)
    assert report.valid and report.pairs_checked == 0


def test_verifier_refuses_a_planar_path_for_a_3d_robot():
    inst = instance(robot("a", [[0, 0, 0], [3, 0, 1]]))
    problem = Problem.build(inst)
    (t,) = problem.realize([problem.timing.no_wait(0, 0.0)])
    report = verify(inst, [Trajectory("a", t.knots, np.array([[0.0, 0], [3, 0]]))])
    assert not report.valid and "2 coordinates" in report.errors[0]


# ----------------------------------------------------------------------------- input


GOOD = {"id": "r0", "radius": 0.3, "vmax": 1.0, "amax": 1.0, "path": [[0, 0, 0], [5, 0, 2]]}


def doc(*robots, **extra):
    data = {"format": "stsf-instance/1", "name": "t", "robots": list(robots)}
    data.update(extra)
    return data


def other(**changes):
    r = {"id": "r1", "radius": 0.3, "vmax": 1.0, "amax": 1.0, "path": [[0, 5, 1], [5, 5, 1]]}
    r.update(changes)
    return r


@pytest.mark.parametrize(
    "data, fragment",
    [
        (doc(GOOD, other(path=[[0, 5], [5, 5]])), "robots[1] (id 'r1'): its path is 2-D"),
        (doc(other(path=[[0, 5], [5, 5]]), GOOD), "robots[1] (id 'r0'): its path is 3-D"),
        (doc(GOOD, other(path=[[0, 5, 1], [5, 5]])), "robots[1] (id 'r1'): path[1] has 2"),
        (doc(GOOD, other(path=[[0, 5, 1, 2], [5, 5, 1, 2]])), "[x, y] or [x, y, z]"),
        (doc(GOOD, other(path=[[0, 5, "z"], [5, 5, 1]])), "path[0]"),
        (
            doc(GOOD, other(), obstacles=[[[[8, 8], [9, 8], [9, 9]]]]),
            "field 'obstacles': obstacles are 2-D polygons; a 3-D instance cannot have them",
        ),
        (doc(GOOD, other(), grid={"cell": 1.0, "rows": ["...."]}), "field 'grid'"),
        (doc(GOOD, other(path=[[0.2, 0, 0.3], [5, 5, 3]])), "overlap at their starts"),
    ],
)
def test_bad_3d_instances_name_the_robot_or_field(data, fragment):
    with pytest.raises(InputError) as err:
        Instance.from_dict(data, "show.json")
    assert str(err.value).startswith("show.json: ")
    assert fragment in str(err.value)


def test_mixed_dimensions_are_refused_when_built_in_code_too():
    with pytest.raises(InputError, match="robots\\[1\\]"):
        instance(robot("a", [[0, 0, 0], [1, 0, 0]]), robot("b", [[0, 3], [1, 3]]))
    inst = instance(robot("a", [[0, 0, 0], [1, 0, 0]]), robot("b", [[0, 3, 0], [1, 3, 0]]))
    with pytest.raises(InputError, match="2-D"):
        inst.with_paths({1: np.array([[0.0, 3], [1, 3]])})


def test_3d_instance_file_round_trip(tmp_path):
    data = doc(GOOD, other(path=[[0, 5, 1], [2, 5, 3.5], [5, 5, 1]]), meta={"family": "show"})
    inst = Instance.from_dict(data)
    assert inst.dim == 3 and all(r.dim == 3 for r in inst.robots)
    assert inst.robots[0].length == pytest.approx(np.sqrt(29))
    straight = [rest_to_rest_time(np.sqrt(29), 1.0, 1.0), rest_to_rest_time(5.0, 1.0, 1.0)]
    assert inst.straight_line_bound() == pytest.approx(max(straight))
    inst.save(tmp_path / "show.json")
    written = json.loads((tmp_path / "show.json").read_text())
    assert all(len(p) == 3 for r in written["robots"] for p in r["path"])
    again = Instance.load(tmp_path / "show.json")
    assert again.to_dict() == inst.to_dict() == written
    assert generate("paper", 3, 1).dim == 2


# ----------------------------------------------------------------------------- planners


def drone_crossing(n: int = 12) -> Instance:
    """n drones from a circle of radius 8 to (nearly) antipodal points, at heights that step by
    0.5 m (less than the 1 m of a pair): every path passes close to the centre, and
    neighbours in height conflict there."""
    robots = []
    for k in range(n):
        angle = 2 * np.pi * k / n
        z = 10.0 + 0.5 * (k % 4)
        start = [8 * np.cos(angle), 8 * np.sin(angle), z]
        goal = [8 * np.cos(angle + np.pi + 0.2), 8 * np.sin(angle + np.pi + 0.2), z + 0.3]
        robots.append(Robot(f"d{k}", 0.5, 2.0, 1.0, np.array([start, goal])))
    return Instance(f"drone-crossing-{n}", tuple(robots), {"family": "drone-crossing"})


@pytest.fixture(scope="module")
def crossing12():
    inst = drone_crossing(12)
    assert Problem.build(inst).conflicts.n_boxes > 100
    return inst


def valid_plan(inst: Instance, name: str, **options) -> float:
    result = make_planner(name, **options).plan(inst)
    assert result.status.has_plan, result.message
    solution = result.to_solution(inst, name)
    report = verify(inst, solution)
    assert report.valid, report.errors
    assert report.pairs_checked > 0
    assert result.actuation_time >= inst.static_bound() - 1e-9
    round_trip = Instance.from_dict(json.loads(json.dumps(inst.to_dict())))
    assert verify(round_trip, solution).valid
    return result.actuation_time


@pytest.mark.parametrize(
    "name, options",
    [
        ("sequential", {}),
        ("stsf-1", {}),
        ("stsf-n", {}),
        ("stsf-lns", {"time_limit": 5.0}),
        ("stsf-lns", {"whole_decisions": 0, "stop": "limit", "max_moves": 6}),
    ],
)
def test_heuristic_planners_plan_3d_instances_and_every_plan_verifies(crossing12, name, options):
    valid_plan(crossing12, name, **options)


def test_exact_planners_agree_on_a_3d_instance_and_their_plans_verify():
    inst = drone_crossing(8)  # 12 drones take HiGHS about 10 s to prove
    cpsat = valid_plan(inst, "cpsat", time_limit=20.0)
    milp = valid_plan(inst, "milp", time_limit=20.0)
    assert cpsat == pytest.approx(milp, abs=0.01)  # CP-SAT rounds to 1 ms ticks
    assert valid_plan(inst, "stsf-n") >= milp - 0.01

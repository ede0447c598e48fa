"""The box cover (DESIGN §5): open cover, exact ends, flags, slicing, checkpoints."""

from __future__ import annotations

import numpy as np
import shapely
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from stsf.benchmarks.instances.generate import generate
from stsf.planners.conflicts import build_conflict_model, update_conflict_model
from stsf.planners.geometry import point_at

from .helpers import instance, polylines, robot, robot_pairs


def covered(model, x: np.ndarray, y: np.ndarray, lengths) -> np.ndarray:
    """Is each (d_i, d_j) in the open part of some box (flags make the start/goal ends closed)?"""
    lo, hi, start, goal = model.lo, model.hi, model.start, model.goal

    def inside(v, side, length):
        v = v[:, None]
        lower = (v > lo[None, :, side]) | (start[None, :, side] & (v == 0.0))
        upper = (v < hi[None, :, side]) | (goal[None, :, side] & (v == length))
        return lower & upper

    return np.any(inside(x, 0, lengths[0]) & inside(y, 1, lengths[1]), axis=1)


def obstacle_points(inst, model, n=4000, seed=0):
    """Random and boundary samples (d_i, d_j) and their clearance."""
    a, b = inst.robots
    rng = np.random.default_rng(seed)
    x = rng.uniform(0, a.length, n)
    y = rng.uniform(0, b.length, n)
    # path ends, vertices and every box end (a robot may wait exactly there), each paired with
    # random values of the other coordinate
    ends_a = np.concatenate([[0.0, a.length], a.cumulative_length, model.lo[:, 0], model.hi[:, 0]])
    ends_b = np.concatenate([[0.0, b.length], b.cumulative_length, model.lo[:, 1], model.hi[:, 1]])
    x = np.concatenate([x, np.repeat(ends_a, 200), rng.uniform(0, a.length, 200 * len(ends_b))])
    y = np.concatenate([y, rng.uniform(0, b.length, 200 * len(ends_a)), np.repeat(ends_b, 200)])
    pa = point_at(a.path, a.cumulative_length, x)
    pb = point_at(b.path, b.cumulative_length, y)
    return x, y, np.hypot(*(pa - pb).T) - (a.radius + b.radius)


@settings(max_examples=150, deadline=None)
@given(robot_pairs(), st.sampled_from([1.0, 0.5, None]))
def test_box_cover_contains_obstacle_points_in_interior(inst, slice_factor):
    model = build_conflict_model(inst, slice_factor=slice_factor)
    x, y, clearance = obstacle_points(inst, model)
    lengths = (inst.robots[0].length, inst.robots[1].length)
    inside_obstacle = clearance < -1e-9
    assert np.all(covered(model, x[inside_obstacle], y[inside_obstacle], lengths))


@settings(max_examples=200, deadline=None)
@given(robot_pairs())
def test_start_and_goal_flags_appear_exactly_when_geometry_says(inst):
    model = build_conflict_model(inst)
    a, b = inst.robots
    reach = a.radius + b.radius
    lines = [shapely.LineString(r.path) for r in inst.robots]
    for side, (me, other) in enumerate([(0, 1), (1, 0)]):
        r = inst.robots[me]
        d_start = shapely.distance(shapely.Point(r.start), lines[other])
        d_goal = shapely.distance(shapely.Point(r.goal), lines[other])
        assume(abs(d_start - reach) > 1e-9 and abs(d_goal - reach) > 1e-9)
        assert bool(model.start[:, side].any()) == (d_start < reach)
        assert bool(model.goal[:, side].any()) == (d_goal < reach)
        # a side reaches a path end only if that end really is within reach (exact ends, no
        # inflation); flagged sides always reach it
        assert np.all(model.lo[model.start[:, side], side] == 0.0)
        assert np.all(model.hi[model.goal[:, side], side] == r.length)
        if (model.lo[:, side] == 0.0).any():
            assert d_start < reach
        if (model.hi[:, side] == r.length).any():
            assert d_goal < reach


def test_crossing_box_is_exact():
    # a at y=5 along x, b at x=5 along y, radii 0.3: conflict is |d_a - 5| < 0.6 etc.
    inst = instance(robot("a", [[0, 5], [10, 5]]), robot("b", [[5, 0], [5, 10]]))
    model = build_conflict_model(inst, slice_factor=None)
    assert model.n_boxes == 1
    assert np.allclose(model.lo[0], [4.4, 4.4]) and np.allclose(model.hi[0], [5.6, 5.6])
    assert not model.start.any() and not model.goal.any()


def test_slices_overlap_and_stay_short():
    inst = instance(robot("a", [[0, 0], [20, 0]]), robot("b", [[0, 0.5], [20, 0.5]]))
    model = build_conflict_model(inst, slice_factor=1.0)
    order = np.argsort(model.lo[:, 0])
    lo, hi = model.lo[order, 0], model.hi[order, 0]
    assert model.n_boxes >= 30
    assert np.all(hi - lo <= 0.6 + 2 * model.eps + 1e-12)
    assert np.all(lo[1:] < hi[:-1])  # neighbours overlap (eps), not merely touch
    assert np.all(model.conflict == model.conflict[0])
    # b starts within 0.6 of a's path and a starts within 0.6 of b's: both start flags exist
    assert model.start[:, 0].any() and model.start[:, 1].any()


def test_polyline_vertex_is_covered_by_widened_boxes():
    # b's path turns right next to a's path; the vertex joint must not leave a gap
    inst = instance(robot("a", [[0, 0], [10, 0]]), robot("b", [[5, -5], [5, 0.2], [9, 0.2]]))
    model = build_conflict_model(inst)
    x, y, clearance = obstacle_points(inst, model, n=20000)
    lengths = (inst.robots[0].length, inst.robots[1].length)
    assert np.all(covered(model, x[clearance < 0], y[clearance < 0], lengths))


def test_checkpoints_index_the_box_ends():
    inst = generate("paper", 30, 2)
    model = build_conflict_model(inst)
    for side in (0, 1):
        for box in range(0, model.n_boxes, 7):
            r = model.robot[box, side]
            c = model.checkpoints[r]
            assert c[model.k_lo[box, side]] == model.lo[box, side]
            assert c[model.k_hi[box, side]] == model.hi[box, side]
    for r, c in enumerate(model.checkpoints):
        assert c[0] == 0.0 and c[-1] == inst.robots[r].length
        assert np.all(np.diff(c) > 0)
    boxes, sides = model.boxes_of(3)
    assert np.all(model.robot[boxes, sides] == 3)
    assert set(boxes) == set(np.flatnonzero((model.robot == 3).any(axis=1)))


def box_rows(model, checkpoints: bool = True) -> np.ndarray:
    """Every box as one row (robots, ends, flags, and unless not `checkpoints` their
    checkpoint indices), sorted: the model up to box order."""
    columns = [model.robot, model.lo, model.hi, model.start, model.goal]
    if checkpoints:
        columns += [model.k_lo, model.k_hi]
    rows = np.column_stack(columns).astype(float)
    return rows[np.lexsort(rows.T[::-1])]


def same_pieces(a, b) -> bool:
    """Whether two models group their boxes into the same convex pieces (box rows as keys)."""

    def pieces(model):
        rows = np.column_stack([model.robot, model.lo, model.hi]).round(12)
        groups: dict[int, set] = {}
        for k, c in enumerate(model.conflict):
            groups.setdefault(int(c), set()).add(tuple(rows[k]))
        return sorted(sorted(g) for g in groups.values())

    return pieces(a) == pieces(b)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(polylines(), min_size=3, max_size=6),
    st.lists(polylines(), min_size=1, max_size=6),
    st.data(),
    st.sampled_from([1.0, 0.5, None]),
)
def test_updated_model_is_the_full_model_of_the_new_paths(paths, new_paths, data, slice_factor):
    # a re-routing move: some robots get new paths, twice in a row
    inst = instance(*(robot(f"r{k}", p) for k, p in enumerate(paths)))
    model = build_conflict_model(inst, slice_factor=slice_factor)
    for round_ in range(2):
        changed = data.draw(
            st.lists(st.integers(0, inst.n - 1), min_size=1, max_size=inst.n, unique=True)
        )
        inst = inst.with_paths(
            {r: new_paths[(k + round_) % len(new_paths)] for k, r in enumerate(changed)}
        )
        model = update_conflict_model(model, inst, changed)
        full = build_conflict_model(inst, slice_factor=slice_factor)
        np.testing.assert_array_equal(box_rows(model), box_rows(full))
        for r in range(inst.n):
            np.testing.assert_array_equal(model.checkpoints[r], full.checkpoints[r])
        assert same_pieces(model, full)
        assert model.slice_factor == full.slice_factor


@settings(max_examples=60, deadline=None)
@given(
    st.lists(polylines(), min_size=2, max_size=6),
    st.data(),
    st.sampled_from([1.0, 0.5, None]),
)
def test_boxes_only_are_the_models_boxes_and_robot_pairs_keep_their_own(paths, data, factor):
    """`boxes_only` (grid broad phase, no checkpoints) gives the model's boxes in another
    order; `robot_pairs` keeps exactly the boxes of the pairs it names."""
    inst = instance(*(robot(f"r{k}", p) for k, p in enumerate(paths)))
    full = build_conflict_model(inst, slice_factor=factor)
    boxes = build_conflict_model(inst, slice_factor=factor, boxes_only=True)
    np.testing.assert_array_equal(box_rows(boxes, False), box_rows(full, False))
    assert boxes.checkpoints == () and boxes.k_lo.shape == (0, 2)
    assert same_pieces(boxes, full)
    pairs = [(i, j) for i in range(inst.n) for j in range(i + 1, inst.n)]
    chosen = data.draw(st.lists(st.sampled_from(pairs), unique=True, max_size=len(pairs)))
    some = build_conflict_model(
        inst, slice_factor=factor, robot_pairs=np.array(chosen, dtype=np.int64).reshape(-1, 2)
    )
    mine = np.isin(
        full.robot[:, 0] * inst.n + full.robot[:, 1], [i * inst.n + j for i, j in chosen]
    )
    np.testing.assert_array_equal(box_rows(some, False), box_rows(_Subset(full, mine), False))


class _Subset:
    """The boxes of `model` where `mask` holds, as the rows `box_rows` reads."""

    def __init__(self, model, mask):
        for name in ("robot", "lo", "hi", "start", "goal"):
            setattr(self, name, getattr(model, name)[mask])


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000), st.integers(3, 12), st.sampled_from([1.0, 0.5, 0.25]))
def test_updated_3d_model_is_the_full_model_of_the_new_paths(seed, n, slice_factor):
    """In 3-D the re-routed robots' pairs come from a grid that sees the others as one owner
    (never paired among themselves): the same boxes, checkpoints and pieces as a rebuild."""
    from stsf.planners.conflicts import _candidate_segment_pairs, _Segments

    rng = np.random.default_rng(seed)

    def paths(count):
        return [
            rng.uniform([0, 0, 0], [12, 12, 6], size=(int(rng.integers(2, 4)), 3))
            for _ in range(count)
        ]

    inst = instance(*(robot(f"r{k}", p, radius=2.0) for k, p in enumerate(paths(n))))
    model = build_conflict_model(inst, slice_factor=slice_factor)
    changed = sorted(rng.choice(n, size=int(rng.integers(1, n)), replace=False).tolist())
    inst = inst.with_paths(dict(zip(changed, paths(len(changed)), strict=True)))
    model = update_conflict_model(model, inst, changed)
    full = build_conflict_model(inst, slice_factor=slice_factor)
    assert full.n_boxes > 0
    np.testing.assert_array_equal(box_rows(model), box_rows(full))
    for r in range(inst.n):
        np.testing.assert_array_equal(model.checkpoints[r], full.checkpoints[r])
    assert same_pieces(model, full)
    # the pairs themselves: those of the whole query that hold a re-routed robot, in its order
    seg = _Segments(inst)
    moved = np.isin(np.arange(n), changed)
    a, b = _candidate_segment_pairs(seg, inst)
    mine = moved[seg.robot[a]] | moved[seg.robot[b]]
    got = _candidate_segment_pairs(seg, inst, only=moved)
    assert a[mine].tolist() == got[0].tolist() and b[mine].tolist() == got[1].tolist()

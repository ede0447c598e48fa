"""Dependency graphs, the executor and the delay simulator (execution/, DESIGN §16)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stsf.benchmarks.cli import main
from stsf.benchmarks.instances.generate import generate
from stsf.benchmarks.instances.mapfplan import execute_plan, import_mapf_plan
from stsf.benchmarks.instances.movingai import vendored_map
from stsf.execution.delays import (
    DelaySpecError,
    Hold,
    check_holds,
    hold_bound,
    parse_delays,
    random_holds,
)
from stsf.execution.dependencies import (
    CyclicGraph,
    DependencyGraph,
    acyclic,
    build_dependencies,
    graph_of,
    implied_through_one_robot,
    pareto_front,
    read_passings,
    transitive_redundant,
)
from stsf.execution.executor import Executor
from stsf.execution.simulate import simulate
from stsf.planners.instance import InputError
from stsf.planners.registry import build_planner
from stsf.planners.trajectory import leave_times, reach_times
from stsf.planners.verify import verify

from .helpers import instance as make_instance
from .helpers import robot as make_robot
from .test_mapfplan import DATA

PLANS: dict = {}


def planned(family: str, n: int, seed: int, planner: str = "stsf-1", **params):
    """A small instance and a plan of it (cached: the property tests draw from a few)."""
    key = (family, n, seed, planner, tuple(sorted(params.items())))
    if key not in PLANS:
        instance = generate(family, n, seed, **params)
        result = build_planner(planner).plan(instance)
        PLANS[key] = (instance, list(result.trajectories))
    return PLANS[key]


def lacam_plan():
    if "lacam" not in PLANS:
        imported = import_mapf_plan(
            vendored_map("empty-16-16"),
            DATA / "empty-16-16-random-1-n50.txt",
            vendored_map("empty-16-16-random-1.scen"),
        )
        PLANS["lacam"] = (imported.instance, list(execute_plan(imported).trajectories))
    return PLANS["lacam"]


def assert_safe(instance, execution, followed):
    report = verify(instance, execution.trajectories)
    assert report.valid, report.errors[:3]
    assert check_holds(followed, execution.trajectories, execution.delays) == []


holds_strategy = st.lists(
    st.tuples(st.integers(0, 5), st.floats(0.0, 1.0), st.floats(0.0, 20.0)), max_size=4
)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(1, 3),
    drawn=holds_strategy,
    slower=st.lists(st.floats(0.3, 1.0), min_size=6, max_size=6),
)
def test_any_execution_keeping_the_dependencies_is_collision_free(seed, drawn, slower):
    """Random holds, and robots slower than their limits (any speed within vmax and amax):
    every execution that keeps the plan's dependencies is collision-free, and ends."""
    instance, plan = planned("paper", 6, seed)
    passings = read_passings(instance, plan)
    holds = sorted(
        {
            (r, round(f * instance.robots[r].length, 6)): Hold(r, f * instance.robots[r].length, d)
            for r, f, d in drawn
        }.values(),
        key=lambda h: (h.robot, h.arc),
    )
    for policy in ("dependencies", "reorder"):
        execution = simulate(instance, plan, holds, policy, passings=passings)
        assert_safe(instance, execution, passings.instance)
    slow = dataclasses.replace(
        passings.instance,
        robots=tuple(
            dataclasses.replace(r, vmax=r.vmax * f, amax=r.amax * f * f)
            for r, f in zip(passings.instance.robots, slower, strict=True)
        ),
    )
    executor = Executor(graph_of(passings), slow)
    execution = simulate(
        instance, plan, holds, "dependencies", passings=passings, executor=executor
    )
    assert_safe(instance, execution, passings.instance)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 1000), rate=st.sampled_from([1, 3, 8]))
def test_a_lockstep_mapf_plan_survives_random_delays(seed, rate):
    """LaCAM3's plan executed in lockstep (robots following one cell behind, never a box
    schedule): its graph keeps every executed motion apart (MAPF-POST)."""
    instance, plan = lacam_plan()
    passings = read_passings(instance, plan)
    holds = random_holds(passings.instance, 0.0, 1.0, 10.0, seed=seed, count=rate)
    for policy in ("dependencies", "reorder"):
        assert_safe(
            instance, simulate(instance, plan, holds, policy, passings=passings), passings.instance
        )


def test_a_3d_show_survives_delays():
    instance, plan = planned("show", 30, 1, "stsf-lns", **{"from": "sphere", "to": "text"})
    passings = read_passings(instance, plan)
    holds = random_holds(passings.instance, 0.0, 1.0, 5.0, seed=2, count=3)
    for policy in ("dependencies", "reorder"):
        assert_safe(
            instance, simulate(instance, plan, holds, policy, passings=passings), passings.instance
        )


def test_reorder_lets_a_robot_through_two_held_crossings_at_once():
    """j crosses the paths of i1 and i2 so close together that i2's box begins inside i1's on
    j's path; both pass first in the plan, both are held short of j's path. `reorder` switches
    both groups at once (neither alone would free j's way) and j goes first; the others are
    no later, and both executions verify."""
    cross = make_instance(
        make_robot("j", [[-6, 5], [12, 5]], 0.5, 1.0, 1.0),
        make_robot("i1", [[5, 0], [5, 10]], 0.5, 1.0, 1.0),
        make_robot("i2", [[6.2, 0], [6.2, 10]], 0.5, 1.0, 1.0),
    )
    plan = list(build_planner("stsf-1").plan(cross).trajectories)
    passings = read_passings(cross, plan)
    assert set(passings.robot[passings.first == 1, 0]) == {0}  # the i's first
    holds = parse_delays("i1@2.5:20,i2@2.5:20", cross)
    waited = simulate(cross, plan, holds, "dependencies", passings=passings)
    switched = simulate(cross, plan, holds, "reorder", passings=passings)
    for execution in (waited, switched):
        assert_safe(cross, execution, passings.instance)
    assert switched.stats["switched_groups"] == 2
    before, after = ([t.arrival for t in e.trajectories] for e in (waited, switched))
    assert after[0] < before[0] - 10
    assert after[1:] == pytest.approx(before[1:])


def test_the_plan_keeps_its_own_dependencies_and_the_reduction_keeps_what_they_imply():
    """One dependency per box; the graph keeps fewer, and implies every one of them (with the
    robots' chains): dropping a dependency never lets a robot into a box early."""
    instance, plan = planned("crossing", 10, 1)
    passings = read_passings(instance, plan)
    reduced = graph_of(passings)
    boxes = passings.arcs()
    assert reduced.stats["pairwise"] < passings.n_boxes
    assert reduced.n_dependencies < reduced.stats["pairwise"]
    implied = _reachable_gates(reduced)
    for s, hh, d, gg in zip(*boxes, strict=True):
        # robot d leaves gg only after robot s has reached hh, in the plan itself
        assert leave_times(plan[d].knots, [gg])[0] >= reach_times(plan[s].knots, [hh])[0] - 1e-6
        assert implied(int(s), hh, int(d), gg)


def _reachable_gates(graph: DependencyGraph):
    """Whether "robot d passes gg" requires "robot s reached hh" in `graph` (with chains)."""
    src, h, dst, g = graph.gate_arcs()

    def implied(s, hh, d, gg):
        need = {d: gg + 1e-9}  # robot -> the arc it must reach (d: just beyond its gate)
        frontier = [d]
        while frontier:
            q = frontier.pop()
            for e in np.flatnonzero((dst == q) & (g < need[q])):
                a, arc = int(src[e]), h[e]
                if a == s and arc >= hh:
                    return True
                if arc > need.get(a, -1.0):
                    need[a] = arc
                    frontier.append(a)
        return False

    return implied


@st.composite
def timed_dependency_graphs(draw):
    """Robots with chains of actions timed as a plan would (each starts when the one before
    ends or later) and dependencies that such a plan keeps (the source ends before the
    target starts)."""
    n = draw(st.integers(2, 5))
    sizes = [draw(st.integers(1, 6)) for _ in range(n)]
    finish, start = [], []
    for size in sizes:
        times = np.cumsum(draw(st.lists(st.integers(0, 3), min_size=2 * size, max_size=2 * size)))
        start.append(times[0::2].astype(float))
        finish.append(times[1::2].astype(float) + 0.5)  # an action takes time
    nodes = [(r, k) for r in range(n) for k in range(sizes[r])]
    pairs = [
        (a, b)
        for a in nodes
        for b in nodes
        if a[0] != b[0] and finish[a[0]][a[1]] <= start[b[0]][b[1]]
    ]
    chosen = draw(st.lists(st.sampled_from(pairs), unique=True, max_size=25)) if pairs else []
    bounds = tuple(np.arange(size + 1, dtype=float) for size in sizes)
    before = np.array([a for a, _ in chosen], dtype=np.int64).reshape(-1, 2)
    after = np.array([b for _, b in chosen], dtype=np.int64).reshape(-1, 2)
    return bounds, before, after, np.concatenate(finish), np.concatenate(start)


def _redundant_by_closure(bounds, before, after) -> np.ndarray:
    """Brute force: dependency e is redundant iff its target is reachable from its source
    over the chains and the other dependencies."""
    offset = np.concatenate([[0], np.cumsum([len(b) - 1 for b in bounds])])
    u = offset[before[:, 0]] + before[:, 1]
    v = offset[after[:, 0]] + after[:, 1]
    chain = [(x, x + 1) for r in range(len(bounds)) for x in range(offset[r], offset[r + 1] - 1)]
    out = np.zeros(len(u), dtype=bool)
    for e in range(len(u)):
        edges = chain + [(int(u[f]), int(v[f])) for f in range(len(u)) if f != e]
        seen, frontier = {int(u[e])}, [int(u[e])]
        while frontier:
            y = frontier.pop()
            for a, b in edges:
                if a == y and b not in seen:
                    seen.add(b)
                    frontier.append(b)
        out[e] = int(v[e]) in seen
    return out


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 6), st.integers(1, 90))
def test_the_pairwise_front_keeps_what_no_other_dependency_of_its_pair_implies(seed, keys, rows):
    """`pareto_front` is np.lexsort((-h, g, key))'s front: per group, a row goes iff another
    waits at no later gate for no less (h2 >= h1 and g2 <= g1; of equal rows the first in
    input order stays); groups above the insertion sort's 32 rows included."""
    rng = np.random.default_rng(seed)
    key = rng.integers(0, keys, rows) * 7
    h, g = (rng.integers(0, 6, rows).astype(float) for _ in range(2))  # many ties
    order = np.lexsort((-h, g, key))
    want = np.zeros(rows, dtype=bool)
    for k in np.unique(key):
        best = -np.inf
        for p in order[key[order] == k]:
            if h[p] > best:
                want[p], best = True, h[p]
    got = pareto_front(key, h, g)
    assert np.array_equal(got, want)
    for p in np.flatnonzero(~got):  # every row dropped is implied by a kept one
        same = got & (key == key[p])
        assert np.any(same & (h >= h[p]) & (g <= g[p]))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(2, 5), st.integers(1, 120))
def test_the_boxes_front_is_the_pairwise_front_of_their_arcs(seed, n, rows):
    """`graph_of`'s one pass over the boxes (`_box_front`) keeps what `pareto_front` keeps of
    `Passings.arcs()`, in box order; groups above the insertion sort's 32 rows included."""
    from stsf.execution.dependencies import _box_front

    rng = np.random.default_rng(seed)
    robot = np.array([rng.choice(n, 2, replace=False) for _ in range(rows)], dtype=np.int64)
    lo, hi = (rng.integers(0, 6, (rows, 2)).astype(float) for _ in range(2))  # many ties
    first = rng.integers(0, 2, rows).astype(np.int64)
    b = np.arange(rows)
    src, h, dst, g = robot[b, first], hi[b, first], robot[b, 1 - first], lo[b, 1 - first]
    want = pareto_front(src * n + dst, h, g)
    keep, *kept, by_pair = _box_front(robot, lo, hi, first, n)
    assert np.array_equal(keep, want)
    for got, column in zip(kept, (src, h, dst, g), strict=True):
        assert np.array_equal(got, column[want])
    # by_pair: the kept ones by (source, target) robot, each pair's by g, and so by h
    ks, kh, kd, kg = (column[want] for column in (src, h, dst, g))
    assert np.array_equal(np.sort(by_pair), np.arange(len(ks)))
    assert np.array_equal(by_pair, np.lexsort((kg, kd, ks)))
    same = (ks[by_pair][1:] == ks[by_pair][:-1]) & (kd[by_pair][1:] == kd[by_pair][:-1])
    assert np.all(np.diff(kh[by_pair])[same] > 0)


@settings(max_examples=150, deadline=None)
@given(timed_dependency_graphs())
def test_the_reduction_drops_exactly_the_dependencies_the_others_imply(drawn):
    """The search from both ends, pruned by the plan's times and the interval labels, finds
    the transitive reduction: what brute-force reachability finds, no more, no less."""
    bounds, before, after, finish, start = drawn
    got = transitive_redundant(bounds, before, after, finish, start=start)
    assert np.array_equal(got, _redundant_by_closure(bounds, before, after))
    # without the start times (finish times prune alone) and with tiny searches: never more
    assert np.array_equal(
        transitive_redundant(bounds, before, after, finish),
        _redundant_by_closure(bounds, before, after),
    )
    capped = transitive_redundant(bounds, before, after, finish, cap=2, start=start)
    assert not np.any(capped & ~got)


def _implied_by_one_robot(before, after) -> np.ndarray:
    """Brute force: A's a -> B's b is implied through one third robot C when C has a
    dependency from A's a' >= a to its c1 and one from its c2 >= c1 to B's b' <= b."""
    out = np.zeros(len(before), dtype=bool)
    for e, ((ra, a), (rb, b)) in enumerate(zip(before.tolist(), after.tolist(), strict=True)):
        for (ra1, a1), (rc, c1) in zip(before.tolist(), after.tolist(), strict=True):
            if ra1 != ra or a1 < a or rc in (ra, rb):
                continue
            for (rc2, c2), (rb2, b2) in zip(before.tolist(), after.tolist(), strict=True):
                if rc2 == rc and c2 >= c1 and rb2 == rb and b2 <= b:
                    out[e] = True
    return out


@settings(max_examples=150, deadline=None)
@given(timed_dependency_graphs(), st.booleans())
def test_the_two_hop_filter_finds_the_paths_through_one_robot_and_no_more(drawn, front):
    """`implied_through_one_robot` marks only dependencies that a path through one third robot
    implies (any graph), and every such one where each pair's dependencies form a pairwise
    front (both actions grow, as `graph_of` gives it): then the search never runs for them."""
    bounds, before, after, _, _ = drawn
    if front and len(before):
        n = len(bounds)
        keep = pareto_front(
            before[:, 0] * n + after[:, 0], before[:, 1].astype(float), after[:, 1].astype(float)
        )
        before, after = before[keep], after[keep]
    got = implied_through_one_robot(len(bounds), before, after)
    want = _implied_by_one_robot(before, after)
    assert not np.any(got & ~want)
    # handed an order by pair (any order within a pair): the same where it sorts them itself
    by_pair = np.lexsort((after[:, 1], after[:, 0], before[:, 0])) if len(before) else None
    given = implied_through_one_robot(len(bounds), before, after, by_pair)
    assert not np.any(given & ~want)
    if front:
        assert np.array_equal(given, got)
    assert not np.any(got & ~_redundant_by_closure(bounds, before, after))
    if front:
        assert np.array_equal(got, want)


def test_the_two_hop_filter_sorts_long_pairs_too():
    """A pair of more than 32 dependencies, given shuffled, is sorted as a short one is: the
    filter still finds every dependency implied through the third robot."""
    rng = np.random.default_rng(7)
    ab = [([0, k], [1, k + 20]) for k in range(40)]  # A -> B, growing in both
    via = [([0, 2 * j], [2, j]) for j in range(10)]  # A -> C
    via += [([2, j], [1, 2 * j + 5]) for j in range(10)]  # C -> B: implies A's k <= 18
    rows = [ab[k] for k in rng.permutation(len(ab))] + via
    before = np.array([x for x, _ in rows], dtype=np.int64)
    after = np.array([y for _, y in rows], dtype=np.int64)
    got = implied_through_one_robot(3, before, after)
    want = _implied_by_one_robot(before, after)
    assert want[:40].sum() == 19 and np.array_equal(got, want)


def test_actions_cover_the_paths_and_the_file_round_trips(tmp_path):
    instance, plan = planned("paper", 6, 1)
    graph = build_dependencies(instance, plan, planner="stsf-1")
    for r, robot in enumerate(instance.robots):
        actions = graph.actions(r)
        assert actions[0, 0] == 0.0 and actions[-1, 1] == pytest.approx(robot.length)
        assert np.all(actions[1:, 0] == actions[:-1, 1])
    target = tmp_path / "adg.json"
    graph.save(target)
    again = DependencyGraph.load(target, instance)
    assert again.n_dependencies == graph.n_dependencies
    assert np.array_equal(again.before, graph.before) and np.array_equal(again.after, graph.after)
    assert acyclic(again.bounds, again.before, again.after)


@pytest.mark.parametrize(
    "edit, field",
    [
        (lambda d: d.update(instance="other"), "'instance'"),
        (lambda d: d["robots"].pop(), "'robots'"),
        (lambda d: d["robots"][0]["actions"].pop(), "'actions'"),
        (
            lambda d: d["dependencies"].append({"before": ["r0", 99], "after": ["r1", 0]}),
            "dependencies[",
        ),
        (
            lambda d: d["dependencies"].append({"before": ["r0", 0], "after": ["r0", 0]}),
            "same robot",
        ),
    ],
)
def test_a_dependency_file_of_another_instance_is_refused(edit, field):
    instance, plan = planned("paper", 6, 1)
    data = build_dependencies(instance, plan).to_dict()
    edit(data)
    with pytest.raises(InputError) as exc:
        DependencyGraph.from_dict(data, instance, "adg.json")
    assert str(exc.value).startswith("adg.json: ") and field in str(exc.value)


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(2, 5), st.integers(0, 12))
def test_the_reduction_refuses_exactly_the_graphs_with_a_cycle(seed, n, edges):
    """Any dependencies (no plan's times): the reduction's first traversal finds a cycle
    exactly when `acyclic` (Kahn's algorithm) does, and on the others it is the closure's."""
    rng = np.random.default_rng(seed)
    sizes = rng.integers(1, 4, n)
    bounds = tuple(np.arange(size + 1, dtype=float) for size in sizes)
    rows = []
    for _ in range(edges):
        a, b = rng.choice(n, 2, replace=False)
        rows.append(([a, rng.integers(sizes[a])], [b, rng.integers(sizes[b])]))
    rows = list({(tuple(x), tuple(y)): None for x, y in rows})  # no two alike
    before = np.array([x for x, _ in rows], dtype=np.int64).reshape(-1, 2)
    after = np.array([y for _, y in rows], dtype=np.int64).reshape(-1, 2)
    untimed = np.zeros(int(sizes.sum()))  # prunes nothing
    if acyclic(bounds, before, after):
        got = transitive_redundant(bounds, before, after, untimed)
        assert np.array_equal(got, _redundant_by_closure(bounds, before, after))
    else:
        with pytest.raises(CyclicGraph):
            transitive_redundant(bounds, before, after, untimed)


def test_a_cycle_of_dependencies_is_refused():
    instance, plan = planned("paper", 6, 1)
    data = build_dependencies(instance, plan).to_dict()
    dep = data["dependencies"][0]
    a, b = dep["before"][0], dep["after"][0]
    last_b = len(next(r for r in data["robots"] if r["id"] == b)["actions"]) - 1
    data["dependencies"].append({"before": [b, last_b], "after": [a, 0]})
    with pytest.raises(InputError, match="cycle"):
        DependencyGraph.from_dict(data, instance, "adg.json")


def test_the_executor_releases_a_robot_once_the_other_is_through(crossing_pair):
    """Two robots crossing: the second may move up to its gate, and on once the first has
    reported the end of the box."""
    result = build_planner("stsf-1").plan(crossing_pair)
    graph = build_dependencies(crossing_pair, result.trajectories)
    executor = Executor(graph, crossing_pair)
    (dep,) = graph.before.tolist()
    first, second = crossing_pair.robots[dep[0]].id, crossing_pair.robots[graph.after[0, 0]].id
    held = executor.permission(second)
    assert held.until < crossing_pair.robots[graph.after[0, 0]].length
    src, h, dst, g = graph.gate_arcs()
    assert executor.report(first, float(h[0]) - 0.01, 3.0) == []
    released = executor.report(first, float(h[0]), 3.5)
    assert [p.robot for p in released] == [second]
    assert released[0].until == pytest.approx(crossing_pair.robots[dst[0]].length)


def test_clock_keeps_the_plan_and_shifts_a_robot_held_at_its_start():
    instance, plan = planned("paper", 6, 1)
    same = simulate(instance, plan, [], "clock")
    assert all(
        np.array_equal(a.knots, b.knots) for a, b in zip(same.trajectories, plan, strict=True)
    )
    held = simulate(instance, plan, [Hold(2, 0.0, 3.0)], "clock")
    assert held.delays == [
        {"robot": instance.robots[2].id, "arc": 0.0, "start": 0.0, "duration": 3.0}
    ]
    t = np.linspace(0.0, plan[2].arrival + 5.0, 500)
    late = held.trajectories[2]
    # never before its planned time, never more than the hold behind it
    assert np.all(late.distance(t) <= plan[2].distance(t) + 1e-9)
    assert np.all(late.distance(t) >= plan[2].distance(t - 3.0) - 1e-9)
    assert check_holds(instance, held.trajectories, held.delays) == []


def test_a_clock_hold_midway_brakes_within_amax_and_rests_for_the_hold():
    instance, plan = planned("paper", 6, 1)
    arc = 0.4 * instance.robots[1].length
    held = simulate(instance, plan, [Hold(1, arc, 5.0)], "clock")
    report = verify(instance, held.trajectories)
    assert not any("robot 'r1'" in e and "accel" in e for e in report.errors)
    assert check_holds(instance, held.trajectories, held.delays) == []
    assert held.delays[0]["arc"] == arc


def test_delay_specs():
    instance, _ = planned("paper", 6, 1)
    holds = parse_delays("r1@2.5:4,random:k=2,min=1,max=2", instance, seed=3)
    assert Hold(1, 2.5, 4.0) in holds and len(holds) == 3
    assert parse_delays("random:k=2,min=1,max=2", instance, 3) == parse_delays(
        "random:k=2,min=1,max=2", instance, 3
    )
    assert len(parse_delays("random:p=1", instance)) == 6
    for bad, fragment in [
        ("nobody@1:2", "no robot"),
        ("r1@1:-2", "negative"),
        ("r1@1e9:2", "on the robot's path"),
        ("random:p=2", "p must"),
        ("random:min=1", "needs p=P"),
        ("r1@1:2,r1@1:3", "twice"),
        ("r1", "expected"),
    ]:
        with pytest.raises(DelaySpecError, match=fragment):
            parse_delays(bad, instance)
    bound = hold_bound(instance, [Hold(0, 0.0, 100.0)])
    assert bound == pytest.approx(100.0 + instance.robots[0].min_travel_time())


@pytest.fixture
def plan_files(tmp_path):
    instance, plan = planned("paper", 6, 1)
    from stsf.planners.base import PlanResult, Status, Termination

    inst_file, sol_file = tmp_path / "i.json", tmp_path / "s.json"
    instance.save(inst_file)
    PlanResult(Status.FEASIBLE, Termination.CONVERGED, plan).to_solution(instance, "stsf-1").save(
        sol_file
    )
    return tmp_path, inst_file, sol_file


def test_simulate_writes_a_solution_that_verify_checks_with_its_holds(plan_files, capsys):
    tmp, inst, sol = plan_files
    out = tmp / "ex.json"
    for policy in ("clock", "dependencies", "reorder"):
        code = main(
            [
                "simulate",
                str(inst),
                str(sol),
                "--delays",
                "r1@2:3,random:k=2",
                "--policy",
                policy,
                "--seed",
                "4",
                "-o",
                str(out),
            ]
        )
        assert code == 0
        data = json.loads(out.read_text())
        assert data["format"] == "stsf-solution/1" and data["policy"] == policy
        assert {d["robot"] for d in data["delays"]} >= {"r1"}
        assert main(["verify", str(inst), str(out)]) in (0, 1)
    assert main(["verify", str(inst), str(out)]) == 0  # reorder: collision-free
    data["delays"][0]["start"] += 50.0  # a hold the trajectory does not have
    out.write_text(json.dumps(data))
    capsys.readouterr()
    assert main(["verify", str(inst), str(out)]) == 1
    assert "not at rest" in capsys.readouterr().out


def test_export_dependencies(plan_files):
    tmp, inst, sol = plan_files
    out = tmp / "adg.json"
    assert main(["export", "dependencies", str(inst), str(sol), "-o", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["format"] == "stsf-adg/1" and len(data["robots"]) == 6
    ex = tmp / "ex.json"
    args = [
        "simulate",
        str(inst),
        str(sol),
        "--delays",
        "r2@1:2",
        "--graph",
        str(out),
        "-o",
        str(ex),
    ]
    assert main(args) == 0


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["--delays", "ghost@1:2"], "--delays: item 'ghost@1:2': no robot 'ghost'"),
        (["--delays", "r1@1:-3"], "negative"),
        (["--delays", "r1@1:3", "--policy", "fast"], "--policy"),
    ],
)
def test_simulate_bad_input_is_one_line_exit_2(plan_files, capsys, args, fragment):
    tmp, inst, sol = plan_files
    out = tmp / "ex.json"
    capsys.readouterr()
    assert main(["simulate", str(inst), str(sol), *args, "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert fragment in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_a_solution_of_another_instance_is_refused(plan_files, capsys):
    tmp, inst, sol = plan_files
    other = tmp / "other.json"
    generate("paper", 6, 2).save(other)
    out = tmp / "ex.json"
    for argv in (
        ["simulate", str(other), str(sol), "--delays", "r1@1:1", "-o", str(out)],
        ["export", "dependencies", str(other), str(sol), "-o", str(out)],
    ):
        capsys.readouterr()
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert str(sol) in err and "'trajectories'" in err and len(err.splitlines()) == 1
        assert not out.exists()
    graph_file = tmp / "adg.json"
    build_dependencies(generate("paper", 6, 2), planned("paper", 6, 2)[1]).save(graph_file)
    capsys.readouterr()
    argv = [
        "simulate",
        str(inst),
        str(sol),
        "--delays",
        "r1@1:1",
        "--graph",
        str(graph_file),
        "-o",
        str(out),
    ]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert str(graph_file) in err and "'instance'" in err and not out.exists()


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), count=st.sampled_from([3, 10]))
def test_no_robot_reports_an_arc_before_its_real_robot_is_there(seed, count):
    """Every dependency is met no earlier than its source's executed motion reaches its arc
    (a report event made stale by a later one must not fire: under reorder a robot's own
    report may let it go on, which schedules its next report twice)."""
    from stsf.execution import simulate as simulation

    instance, plan = lacam_plan()
    passings = read_passings(instance, plan)
    holds = random_holds(passings.instance, 0.0, 1.0, 10.0, seed=seed, count=count)
    executor = Executor.reordering(graph_of(passings, reduce=False), passings)
    run = simulation._Run(executor, passings.instance, holds)
    run.run()
    st = executor.state
    knots = [t.knots for t in run.trajectories(plan)]
    met = np.flatnonzero(st.met)
    reached = np.array([reach_times(knots[st.src[e]], [st.h[e]])[0] for e in met])
    assert np.all(st.met_time[met] >= reached - 1e-6)


def test_a_plan_on_re_routed_paths_round_trips_and_survives_delays(tmp_path):
    """A plan whose robots follow other paths than the instance's (allowed where the instance
    has a grid): the graph is built on the paths the robots follow and carries them."""
    from stsf.benchmarks.instances.mapimport import import_movingai
    from stsf.planners.trajectory import Trajectory

    map_file, scen = vendored_map("empty-16-16"), vendored_map("empty-16-16-random-1.scen")
    instance = import_movingai(map_file, scen, agents=8).instance
    other = import_movingai(map_file, scen, agents=8, paths="shortest").instance
    moved = [
        r for r in range(8) if not np.array_equal(instance.robots[r].path, other.robots[r].path)
    ]
    assert moved
    result = build_planner("stsf-1").plan(other)
    plan = [
        Trajectory(t.id, t.knots, other.robots[r].path) for r, t in enumerate(result.trajectories)
    ]
    graph = build_dependencies(instance, plan)
    assert all(graph.paths[r] is not None for r in moved)
    graph.save(tmp_path / "adg.json")
    again = DependencyGraph.load(tmp_path / "adg.json", instance)
    assert again.n_dependencies == graph.n_dependencies
    holds = random_holds(other, 0.0, 1.0, 5.0, seed=1, count=3)
    for policy in ("dependencies", "reorder"):
        executed = simulate(instance, plan, holds, policy)
        assert verify(instance, executed.trajectories).valid
        assert all(
            np.array_equal(t.path, other.robots[r].path)
            for r, t in enumerate(executed.trajectories)
        )


def test_shared_boxes_of_robots_that_fly_leg_by_leg_are_refined_per_segment():
    """A detour's legs have their own speed limits (`leg_vmax`); a piece of one segment is
    geometry alone (a 100-drone return home raised ValueError when its shared boxes were cut
    into pieces)."""
    from stsf.execution.dependencies import _BoxSet
    from stsf.planners.instance import Instance, Robot

    up_and_over = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 4.0], [8.0, 0.0, 4.0], [8.0, 0.0, 0.0]])
    across = np.array([[4.0, -4.0, 4.0], [4.0, 4.0, 4.0]])
    legs = np.array([2.0, 10.0, 2.0])
    instance = Instance(
        name="legs",
        robots=(
            Robot("a", 0.5, 10.0, 2.0, up_and_over, legs),
            Robot("b", 0.5, 10.0, 2.0, across),
        ),
        meta={},
    )
    boxes = _BoxSet.of_pieces(instance, np.array([[0, 1, 1, 0]]), 0.5, 1e-9)
    assert len(boxes.lo) > 0 and set(boxes.robot.ravel().tolist()) == {0, 1}


def test_a_plan_that_flies_leg_by_leg_is_refused_not_executed_wrongly():
    """The simulator moves a robot under one speed limit; a detour's legs (leg_vmax, at rest at
    every vertex) would come out breaking theirs: refused with the robots named."""
    from stsf.execution.simulate import LegsNotSimulated
    from stsf.planners.instance import Instance, Robot

    path = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 4.0], [8.0, 0.0, 4.0]])
    instance = Instance(
        name="legs", robots=(Robot("a", 0.5, 10.0, 2.0, path, np.array([2.0, 10.0])),), meta={}
    )
    plan = build_planner("stsf-1").plan(instance).trajectories
    assert verify(instance, plan).valid
    with pytest.raises(LegsNotSimulated, match="robots a fly"):
        simulate(instance, plan, [], "dependencies")

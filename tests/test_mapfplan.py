"""Discrete MAPF plans as input: parsing (LaCAM, EECBS with axis detection), the instance,
bad input, `--solution` (the plan executed in its own orders) and orders the box model refuses."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from stsf.benchmarks.cli import main
from stsf.benchmarks.instances.mapfplan import import_mapf_plan, read_plan
from stsf.benchmarks.instances.movingai import read_scenario, vendored_map
from stsf.milp.model import I_FIRST, DisjunctiveModel, earliest_schedule
from stsf.milp.orders import (
    FORBIDDEN,
    ORDERED,
    SPLIT,
    TOGETHER,
    order_cycle,
    orders_from_windows,
    passage_times,
)
from stsf.paths.mapf import plan_path
from stsf.planners.base import Solution
from stsf.planners.instance import InputError, Instance
from stsf.planners.problem import Problem
from stsf.planners.verify import verify

DATA = Path(__file__).parent / "data"
LACAM = DATA / "empty-16-16-random-1-n50.txt"
EECBS = DATA / "empty-16-16-random-1-n50.eecbs.txt"
MAP = vendored_map("empty-16-16")
SCEN = vendored_map("empty-16-16-random-1.scen")

# An L-shaped corridor: row 0, then column 6 down. Two robots follow each other one cell apart
# in lockstep (a0 ahead), round the corner: 0.71 m apart at the corner, never closer than 1 m
# elsewhere, but a box of the default cover holds the synchronised diagonal.
L_MAP = "type octile\nheight 7\nwidth 7\nmap\n.......\n" + "@@@@@@.\n" * 6
L_CELLS = [(x, 0) for x in range(7)] + [(6, y) for y in range(1, 7)]


def lacam_text(agents: list[list[tuple[int, int]]], header: str = "") -> str:
    steps = len(agents[0])
    rows = [
        f"{t}:" + "".join(f"({x},{y})," for x, y in (a[t] for a in agents)) for t in range(steps)
    ]
    return f"agents={len(agents)}\n{header}solution=\n" + "\n".join(rows) + "\n"


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


# ----------------------------------------------------------------------------- parsing


def test_lacam_plan_parses_with_its_header():
    plan = read_plan(LACAM)
    assert (plan.format, plan.axis, plan.n, plan.steps) == ("lacam", "xy", 50, 20)
    assert (plan.makespan, plan.soc) == (20, 510)  # the header's makespan= and soc=
    assert plan.solver == "planner"
    scen = read_scenario(SCEN)
    assert [tuple(c) for c in plan.cells[0]] == [a.start for a in scen.agents[:50]]
    assert [tuple(c) for c in plan.cells[-1]] == [a.goal for a in scen.agents[:50]]


def test_eecbs_axis_is_detected_from_the_scenario(tmp_path):
    lacam = read_plan(LACAM)
    scen = read_scenario(SCEN)
    rc = read_plan(EECBS, scen)  # written as (row, col), as EECBS writes it
    assert (rc.format, rc.axis) == ("eecbs", "row-col")
    assert np.array_equal(rc.cells, lacam.cells)  # agents that finished wait at their goals
    assert (rc.makespan, rc.soc) == (20, 510)
    assert read_plan(EECBS).axis == "row-col"  # without a scenario: EECBS's order
    xy_text = re.sub(r"\((\d+),(\d+)\)", r"(\2,\1)", EECBS.read_text())  # (x, y)
    xy = read_plan(write(tmp_path, "xy.txt", xy_text), scen)
    assert xy.axis == "xy" and np.array_equal(xy.cells, lacam.cells)
    wrong = EECBS.read_text().replace("Agent 3: (3,8)", "Agent 3: (3,9)", 1)
    assert wrong != EECBS.read_text()
    with pytest.raises(InputError, match=r"wrong\.txt:4: agent 3 starts at \(3,9\).*neither"):
        read_plan(write(tmp_path, "wrong.txt", wrong), scen)


def test_both_formats_give_the_same_instance():
    a = import_mapf_plan(MAP, LACAM, SCEN).instance.to_dict()
    b = import_mapf_plan(MAP, EECBS, SCEN).instance.to_dict()
    for key in ("plan", "plan_format", "plan_axis", "plan_sha256", "solver"):
        a["meta"].pop(key), b["meta"].pop(key)
    a.pop("name"), b.pop("name")
    assert a == b


def test_plan_path_drops_waits_merges_collinear_points_keeps_reversals():
    cells = np.array([(0, 0), (0, 0), (1, 0), (2, 0), (2, 0), (2, 1), (2, 0), (3, 1)])
    points, arc = plan_path(cells, 2.0)
    assert points.tolist() == [[1, 1], [5, 1], [5, 3], [5, 1], [7, 3]]
    assert np.allclose(arc, [0, 0, 2, 4, 4, 6, 8, 8 + 2 * np.sqrt(2)])


# ----------------------------------------------------------------------------- the instance


def test_written_instance_round_trips_and_is_the_plan(tmp_path, capsys):
    mp = write(tmp_path, "tiny.map", "type octile\nheight 3\nwidth 4\nmap\n....\n.@..\n....\n")
    plan = write(
        tmp_path,
        "tiny-plan.txt",
        lacam_text(
            [[(0, 0), (1, 0), (2, 0), (2, 0), (3, 0)], [(0, 2), (0, 1), (0, 0), (0, 0), (0, 0)]],
            header="solver=hand\nmakespan=4\nsoc=6\n",
        ),
    )
    out = tmp_path / "tiny.json"
    code, _, err = run(capsys, "import", "mapf-plan", mp, plan, "-o", out, "--cell", 2)
    assert code == 0, err
    assert "tiny-plan, 2 robots, 1 obstacles, lacam plan makespan 4 steps (soc 6)" in err
    data = json.loads(out.read_text())
    assert Instance.load(out).to_dict() == data
    assert data == {
        "format": "stsf-instance/1",
        "name": "tiny-plan",
        "robots": [
            {"id": "a0", "radius": 0.3, "vmax": 1.0, "amax": 1.0, "path": [[1.0, 1.0], [7.0, 1.0]]},
            {"id": "a1", "radius": 0.3, "vmax": 1.0, "amax": 1.0, "path": [[1.0, 5.0], [1.0, 1.0]]},
        ],
        "obstacles": [[[[4.0, 2.0], [4.0, 4.0], [2.0, 4.0], [2.0, 2.0], [4.0, 2.0]]]],
        "grid": {"cell": 2.0, "rows": ["....", ".@..", "...."]},
        "meta": {
            "family": "mapf-plan",
            "map": "tiny.map",
            "plan": "tiny-plan.txt",
            "plan_format": "lacam",
            "plan_axis": "xy",
            "plan_sha256": data["meta"]["plan_sha256"],
            "scenario": None,
            "solver": "hand",
            "agents": 2,
            "makespan": 4,
            "soc": 6,
            "steps": 4,
            "moves": {"orthogonal": 5, "diagonal": 0, "waits": 3},
            "cell": 2.0,
            "radius": 0.3,
            "vmax": 1.0,
            "amax": 1.0,
            "seed": 1,
            "map_size": [4, 3],
            "y_axis": "down",
        },
    }
    assert len(data["meta"]["plan_sha256"]) == 16


def test_lacam_import_with_scenario_round_trips(tmp_path, capsys):
    out = tmp_path / "e.json"
    code, _, err = run(capsys, "import", "mapf-plan", MAP, LACAM, "--scen", SCEN, "-o", out)
    assert code == 0, err
    data = json.loads(out.read_text())
    assert Instance.load(out).to_dict() == data
    meta = data["meta"]
    assert (meta["scenario"], meta["makespan"], meta["soc"], meta["agents"]) == (
        "empty-16-16-random-1.scen",
        20,
        510,
        50,
    )
    assert data["name"] == "empty-16-16-random-1-n50" and len(data["robots"]) == 50


# ----------------------------------------------------------------------------- bad input


def _lacam_lines() -> list[str]:
    return LACAM.read_text().splitlines()


def _edit(line_no: int, old: str, new: str):
    def apply(lines: list[str]) -> list[str]:
        assert old in lines[line_no - 1], (line_no, old)
        lines[line_no - 1] = lines[line_no - 1].replace(old, new, 1)
        return lines

    return apply


BAD_LACAM = [
    (
        "no-solution",
        lambda ls: [x for x in ls if x != "solution="],
        r":21: a timestep before 'solution='",
    ),
    ("wrong-count", _edit(22, "(8,13),", ""), r":22: timestep 0 has 49 positions, expected 50"),
    ("non-integer", _edit(23, "(8,12)", "(8.5,12)"), r":23: position '\(8.5,12\)'"),
    ("outside", _edit(24, "(8,11)", "(16,11)"), r":24: agent 0 at timestep 2: cell .* outside"),
    ("jump", _edit(24, "(8,11)", "(8,10)"), r":24: agent 0 at timestep 2: moves .* more than"),
    ("timestep", _edit(25, "3:", "4:"), r":25: expected timestep 3, got 4"),
    ("makespan", _edit(7, "makespan=20", "makespan=21"), r":7: makespan=21, but the plan's"),
    ("starts", _edit(19, "(8,13)", "(8,14)"), r":19: starts= gives agent 0"),
]


@pytest.mark.parametrize(("label", "edit", "message"), BAD_LACAM, ids=[b[0] for b in BAD_LACAM])
def test_bad_lacam_plans_exit_2_naming_file_and_line(tmp_path, capsys, label, edit, message):
    plan = write(tmp_path, f"{label}.txt", "\n".join(edit(_lacam_lines())) + "\n")
    out, sol = tmp_path / "out.json", tmp_path / "sol.json"
    code, stdout, err = run(
        capsys, "import", "mapf-plan", MAP, plan, "--scen", SCEN, "-o", out, "--solution", sol
    )
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert err.startswith(f"stsf: {plan}:")
    assert re.search(message, err), err
    assert not out.exists() and not sol.exists() and stdout == ""


def test_bad_plans_against_map_and_scenario(tmp_path, capsys):
    mp = write(tmp_path, "m.map", "type octile\nheight 2\nwidth 3\nmap\n...\n.@.\n")
    scen = write(tmp_path, "m.scen", "2\n0 0 2 0\n0 1 1 0\n")

    def check(name, agents, message, scen_file=scen):
        plan = write(tmp_path, name, lacam_text(agents))
        out = tmp_path / f"{name}.json"
        args = ["import", "mapf-plan", mp, plan, "-o", out]
        code, _, err = run(capsys, *args, *(["--scen", scen_file] if scen_file else []))
        assert code == 2, err
        assert err.startswith(f"stsf: {plan}:") and message in err, err
        assert not out.exists()

    check("blocked.txt", [[(0, 0), (1, 0), (2, 0)], [(0, 1), (1, 1), (1, 0)]], "blocked cell")
    check(
        "corner.txt",
        [[(0, 0), (1, 0), (2, 0)], [(0, 1), (0, 1), (1, 0)]],
        "cuts the corner of the blocked cell (x, y) = (1, 1)",
    )
    check("goal.txt", [[(0, 0), (1, 0), (2, 0)], [(0, 1), (0, 0), (0, 0)]], "its goal in m.scen")
    check("still.txt", [[(0, 0), (1, 0), (2, 0)], [(0, 1), (0, 1), (0, 1)]], "never leaves")
    three = [[(0, 0), (1, 0)], [(0, 1), (0, 0)], [(2, 0), (2, 1)]]
    check("three.txt", three, "the plan has 3 agents, the scenario m.scen only 2")
    check("same.txt", [[(0, 0), (1, 0)], [(2, 0), (1, 0)]], "have the same goal", scen_file=None)
    eecbs = write(tmp_path, "e.txt", "Agent 0: (0,0)->(0,1)->\nAgent 2: (1,0)->(0,0)->\n")
    code, _, err = run(capsys, "import", "mapf-plan", mp, eecbs)
    assert code == 2 and f"{eecbs}:2: expected 'Agent 1:', got 'Agent 2:'" in err


def test_usage_errors(tmp_path, capsys):
    code, _, err = run(capsys, "import", "mapf-plan", MAP, LACAM, "--radius", "0.6")
    assert code == 2 and "--radius: 0.6 m does not fit" in err
    code, _, err = run(capsys, "import", "mapf-plan", MAP, LACAM, "--solution", "-")
    assert code == 2 and "both cannot go to stdout" in err


# ----------------------------------------------------------------------------- execution


def test_solution_executes_the_plan_in_lockstep_by_default(tmp_path, capsys):
    out, sol = tmp_path / "e.json", tmp_path / "e.sol.json"
    args = ["import", "mapf-plan", MAP, LACAM, "--scen", SCEN, "-o", out, "--solution", sol]
    code, _, err = run(capsys, *args)  # the default cover refuses its orders (test below)
    assert code == 0, err
    assert "lacam plan makespan 20 steps (soc 510), executed (lockstep) R_A 21 s" in err
    solution, instance = Solution.load(sol), Instance.load(out)
    # the plan's 20 steps at 1 cell/s, plus the 1 s of acceleration (tau) every robot pays
    assert solution.actuation_time == pytest.approx(21.0)
    assert solution.stats["execution"] == "lockstep" and not solution.stats["stretched"]
    assert verify(instance, solution).valid
    assert run(capsys, "verify", out, sol)[0] == 0


def test_lockstep_at_a_longer_tau_takes_longer_timesteps(tmp_path, capsys):
    """At amax 0.25 m/s^2 (tau 4 s) the lockstep motion at 1 s a timestep lets robots that
    start and stop at different times come closer than 2 r; at a timestep of tau it keeps
    them apart again, and `auto` takes it or the box model's execution, whichever is earlier."""
    out, sol = tmp_path / "e.json", tmp_path / "e.sol.json"
    args = ["import", "mapf-plan", MAP, LACAM, "--scen", SCEN, "-o", out, "--solution", sol]
    code, _, err = run(capsys, *args, "--amax", 0.25, "--execution", "lockstep")
    assert code == 0, err
    solution = Solution.load(sol)
    assert solution.stats["stretched"] and solution.stats["step_seconds"] == pytest.approx(4.0)
    # the last move starts at step 19, takes 1 s at 1 m/s, then tau
    assert solution.actuation_time == pytest.approx(19 * 4.0 + 1.0 + 4.0)
    assert verify(Instance.load(out), solution).valid


def test_solution_executes_the_plan_in_its_orders(tmp_path, capsys):
    out, sol = tmp_path / "e.json", tmp_path / "e.sol.json"
    args = ["import", "mapf-plan", MAP, LACAM, "--scen", SCEN, "-o", out, "--solution", sol]
    code, _, err = run(capsys, *args, "--slice-factor", 0.25, "--execution", "orders")
    assert code == 0, err
    assert "lacam plan makespan 20 steps (soc 510), executed (orders kept) R_A" in err
    solution = Solution.load(sol)
    instance = Instance.load(out)
    assert solution.planner == "mapf-plan" and solution.status.value == "feasible"
    assert solution.instance == instance.name
    report = verify(instance, solution)
    assert report.valid, report.errors
    # the plan's 20 steps at 1 cell/s, plus acceleration: never faster than the static bound
    assert instance.static_bound() <= solution.actuation_time < 30
    stats = solution.stats
    assert stats["refused_pairs"] == 0 and stats["plan_makespan"] == 20
    assert stats["boxes"] == stats["ordered_boxes"] > 0 and stats["slice_factor"] == 0.25
    assert solution.computation_time > 0
    assert run(capsys, "verify", out, sol)[0] == 0


@pytest.mark.parametrize(
    "stem",
    ["empty-16-16-random-1-n50", "room-32-32-4-random-1-n50"],
)
def test_stsf_lns_from_an_executed_plan_never_ends_later(tmp_path, capsys, stem):
    """The executed plan as a hint is what `stsf-lns` improves: it may end earlier, never later
    (a compacted hint once lost its orders to a horizon and its run to a discrete plan of
    its own: room-32-32-4, 53 s executed, 68.5 s and then 56.2 s after `stsf-lns`)."""
    map_name = stem.rsplit("-random-", 1)[0]
    scen = vendored_map(stem.rsplit("-n", 1)[0] + ".scen")
    out, sol, lns = tmp_path / "i.json", tmp_path / "e.json", tmp_path / "l.json"
    args = ["import", "mapf-plan", vendored_map(map_name), DATA / f"{stem}.txt", "--scen", scen]
    code, _, err = run(capsys, *args, "-o", out, "--solution", sol, "--slice-factor", 0.25)
    assert code == 0, err
    solve = ["solve", out, "--planner", "stsf-lns", "--hint", sol, "-o", lns]
    code, _, err = run(capsys, *solve, "--option", "slice_factor=0.25")
    assert code == 0, err
    executed, improved = Solution.load(sol), Solution.load(lns)
    assert improved.actuation_time <= executed.actuation_time + 1e-6
    assert verify(Instance.load(out), improved).valid


def test_a_coarse_cover_refuses_lockstep_following(tmp_path, capsys):
    out, sol = tmp_path / "e.json", tmp_path / "e.sol.json"
    args = ["import", "mapf-plan", MAP, LACAM, "--scen", SCEN, "-o", out, "--solution", sol]
    code, _, err = run(capsys, *args, "--execution", "orders", "--slice-factor", "1")
    assert code == 3
    lines = err.strip().splitlines()
    assert len(lines) == 2  # the refusal, then the summary
    assert "cannot keep the plan's order for 48 robot pairs" in lines[0]
    assert "a0-a46 (both inside one box at steps 1.40-1.60)" in lines[0]
    assert out.exists() and not sol.exists()  # the instance is written anyway


def test_lockstep_round_a_corner_is_refused_and_finer_slices_keep_it(tmp_path, capsys):
    mp = write(tmp_path, "l.map", L_MAP)
    plan = write(tmp_path, "l.txt", lacam_text([L_CELLS[1:], L_CELLS[:-1]]))
    out, sol = tmp_path / "l.json", tmp_path / "l.sol.json"
    args = ["import", "mapf-plan", mp, plan, "-o", out, "--solution", sol, "--execution", "orders"]
    for factor in (1.0, 0.5):  # 0.5: only the corner's box still covers the diagonal
        code, _, err = run(capsys, *args, "--slice-factor", factor)
        assert code == 3, err
        assert "for 1 robot pairs" in err and "a0-a1 (both inside one box" in err
        assert out.exists() and not sol.exists()
    code, _, err = run(capsys, *args, "--slice-factor", 0.25)
    assert code == 0, err
    solution = Solution.load(sol)
    # under the padded windows the follower trails by 2r + slice + vmax tau = 0.6 + 0.15 + 1 m
    # instead of 1 m: it arrives about 0.75 s after a0 (12 s: 11 m at 1 m/s plus 1 s to
    # accelerate); both at full speed, the cruise bounds let it keep the plan's 1 m, round the
    # corner too: with one cell less to go it arrives with a0
    arrivals = [t.arrival for t in solution.trajectories]
    assert arrivals[0] == pytest.approx(12.0)
    assert 12.6 < solution.stats["compaction"]["R_A_before"] < 13.1
    assert arrivals[1] == pytest.approx(12.0, abs=0.01)
    assert verify(Instance.load(out), solution).valid
    # in lockstep the follower keeps the plan's one cell behind, round the corner too
    code, _, err = run(capsys, *args[:-2], "--solution", sol)
    assert code == 0 and "executed (lockstep) R_A 12 s" in err


def test_execution_out_of_memory_keeps_the_instance(tmp_path, capsys, monkeypatch):
    from stsf.benchmarks.commands import imports

    def no_memory(*args, **kwargs):
        raise MemoryError

    monkeypatch.setattr(imports, "execute_plan", no_memory)
    out, sol = tmp_path / "e.json", tmp_path / "e.sol.json"
    code, _, err = run(capsys, "import", "mapf-plan", MAP, LACAM, "-o", out, "--solution", sol)
    assert code == 3 and "out of memory executing the plan" in err and "Traceback" not in err
    assert out.exists() and not sol.exists()


# ----------------------------------------------------------------------------- milp.orders


def _l_model(tmp_path, factor=1.0):
    mp = write(tmp_path, "l.map", L_MAP)
    plan = write(tmp_path, "l.txt", lacam_text([L_CELLS[1:], L_CELLS[:-1]]))
    imported = import_mapf_plan(mp, plan)
    problem = Problem.build(imported.instance, slice_factor=factor)
    model = DisjunctiveModel.build(problem)
    times = [imported.times()] * imported.instance.n
    return imported, problem, model, passage_times(problem.conflicts, times, imported.arcs)


def test_passage_times_conventions(tmp_path):
    _, problem, _, (entry, exit_) = _l_model(tmp_path)
    c = problem.conflicts
    assert np.all(entry[c.start] == -np.inf) and np.all(exit_[c.goal] == np.inf)
    free = ~c.start & ~c.goal
    # both robots move 1 m/s from t = 0 without waiting: times are arc lengths
    assert np.allclose(entry[free], c.lo[free]) and np.allclose(exit_[free], c.hi[free])


def test_orders_reasons_and_ties(tmp_path):
    _, problem, model, (entry, exit_) = _l_model(tmp_path, 0.25)
    orders = orders_from_windows(model, entry, exit_)
    assert orders.realisable and np.all(orders.direction == I_FIRST)  # a0 leads everywhere
    group = model.group
    free = model.allowed.all(axis=1)  # boxes without flags
    tied = [g for g in np.unique(group[free]) if np.sum(free & (group == g)) > 1]
    b0, b1 = np.flatnonzero(free & (group == tied[0]))[:2]
    flipped_entry, flipped_exit = entry.copy(), exit_.copy()
    flipped_entry[b1] = [100.0, -5.0]  # box b1 alone: a1 first
    flipped_exit[b1] = [101.0, -4.0]
    orders = orders_from_windows(model, flipped_entry, flipped_exit)
    assert orders.refused[b0] == orders.refused[b1] == SPLIT
    in_group = group == group[b0]
    assert np.all(orders.refused[in_group] == SPLIT)  # the whole group, not only b0 and b1
    assert np.all(orders.refused[~in_group] == ORDERED)
    assert orders.refused_pairs(problem.conflicts)[0][:2] == (0, 1)
    c = problem.conflicts
    start_box = int(np.flatnonzero(c.start[:, 0])[0])  # a0 starts inside: a1 cannot go first
    forced_entry, forced_exit = entry.copy(), exit_.copy()
    forced_entry[start_box] = [0.0, -5.0]
    forced_exit[start_box] = [1.0, -4.0]
    orders = orders_from_windows(model, forced_entry, forced_exit)
    assert orders.refused[start_box] == FORBIDDEN
    assert orders.counts()["forbidden"] == 1


def test_default_cover_puts_the_corner_lockstep_inside_a_box(tmp_path):
    _, problem, model, (entry, exit_) = _l_model(tmp_path, 1.0)
    orders = orders_from_windows(model, entry, exit_)
    together = np.flatnonzero(orders.refused == TOGETHER)
    assert len(together)
    c = problem.conflicts
    # the lockstep motion d_a0 = d_a1 (both 1 m/s from t = 0) passes through every such box
    for b in together:
        assert max(c.lo[b]) < min(c.hi[b])


def test_order_cycle_names_a_rotation(tmp_path):
    mp = write(tmp_path, "r.map", "type octile\nheight 2\nwidth 2\nmap\n..\n..\n")
    ring = [(0, 0), (1, 0), (1, 1), (0, 1)]
    plan = write(tmp_path, "r.txt", lacam_text([[ring[k], ring[(k + 1) % 4]] for k in range(4)]))
    imported = import_mapf_plan(mp, plan)
    model = DisjunctiveModel.build(Problem.build(imported.instance))
    # each robot starts where the one behind it parks: the flags alone force a cycle of orders
    assert np.all(model.direction != -1)
    boxes = order_cycle(model, model.direction)
    assert len(boxes) == model.n_boxes == 4
    pairs = {tuple(int(r) for r in model.problem.conflicts.robot[b]) for b in boxes}
    assert pairs == {(0, 1), (1, 2), (2, 3), (0, 3)}
    assert earliest_schedule(model, model.direction) is None
    # the rotation read off the plan: both robots inside each box at once
    times = [imported.times()] * 4
    entry, exit_ = passage_times(model.problem.conflicts, times, imported.arcs)
    assert np.all(orders_from_windows(model, entry, exit_).refused == TOGETHER)

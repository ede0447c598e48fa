"""MovingAI maps as input: parsing, `stsf import movingai`, bad input, cycles, `stsf bench-import`."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import shapely

from stsf.benchmarks.cli import main
from stsf.benchmarks.instances.mapimport import crowded_mode, import_movingai
from stsf.benchmarks.instances.movingai import (
    VENDORED_DIR,
    read_map,
    read_scenario,
    vendored_map,
)
from stsf.planners.instance import Instance
from stsf.planners.precedence import PrecedenceGraph, endpoint_precedence_edges

CYCLE_MAP = "type octile\nheight 3\nwidth 10\nmap\n..........\n..@@@@@@..\n..........\n"
# a0 runs along the top row over a1's start, a1 back over a0's start: a two-robot cycle with
# shortest paths; the bottom row is a detour for a0.
CYCLE_SCEN = "2\n1 0 8 0\n6 0 0 0\n"


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


# ----------------------------------------------------------------------------- parsing


def test_every_vendored_file_parses():
    maps = sorted(VENDORED_DIR.glob("*.map"))
    scens = sorted(VENDORED_DIR.glob("*.scen"))
    assert {p.stem for p in maps} == {
        "empty-16-16",
        "random-32-32-10",
        "room-32-32-4",
        "warehouse-10-20-10-2-1",
    }
    assert len(scens) == 16
    for path in maps:
        grid = read_map(path)
        head = path.read_text().splitlines()
        assert f"height {grid.height}" in head and f"width {grid.width}" in head
        assert 0 < grid.free.sum() <= grid.free.size
    for path in scens:
        scen = read_scenario(path)
        grid = read_map(VENDORED_DIR / (path.stem.rsplit("-random-", 1)[0] + ".map"))
        assert len(scen) >= 128
        assert scen.format == ("official" if "random-32-32-10" in path.name else "plain")
        for agent in scen.agents:
            for x, y in (agent.start, agent.goal):
                assert grid.is_free(x, y)
    readme = (VENDORED_DIR / "README.md").read_text()
    for text in ("Sturtevant", "Stern", "SoCS 2019", "unmodified"):
        assert text in readme


def test_vendored_map_helper():
    assert vendored_map("empty-16-16") == VENDORED_DIR / "empty-16-16.map"
    assert vendored_map("room-32-32-4-random-2.scen").is_file()
    with pytest.raises(FileNotFoundError):
        vendored_map("no-such-map")


def test_map_reader_details(tmp_path):
    path = write(
        tmp_path, "m.map", "type octile\r\nwidth 3\r\nheight 2\r\nmap\r\n.GS\r\n@OT\r\n\r\n"
    )
    grid = read_map(path)
    assert grid.free.tolist() == [[True, True, True], [False, False, False]]
    assert grid.first_row_line == 5
    path = write(tmp_path, "o.scen", "version 1\n0\tm.map\t3\t2\t0\t0\t2\t0\t2\n")
    (agent,) = read_scenario(path).agents
    assert (agent.start, agent.goal, agent.map_size, agent.optimal) == ((0, 0), (2, 0), (3, 2), 2.0)


# ----------------------------------------------------------------------------- import


def test_import_writes_an_instance_to_stdout(capsys):
    code, out, err = run(
        capsys,
        "import",
        "movingai",
        vendored_map("room-32-32-4"),
        "--scen",
        vendored_map("room-32-32-4-random-1.scen"),
        "--agents",
        20,
    )
    assert code == 0, err
    data = json.loads(out)
    assert data["format"] == "stsf-instance/1"
    assert data["name"] == "room-32-32-4-random-1-a20"
    assert [r["id"] for r in data["robots"]] == [f"a{k}" for k in range(20)]
    scen = read_scenario(vendored_map("room-32-32-4-random-1.scen"))
    for robot, agent in zip(data["robots"], scen.agents[:20], strict=True):
        assert robot["path"][0] == [agent.start[0] + 0.5, agent.start[1] + 0.5]
        assert robot["path"][-1] == [agent.goal[0] + 0.5, agent.goal[1] + 0.5]
        assert (robot["radius"], robot["vmax"], robot["amax"]) == (0.3, 1.0, 1.0)
    meta = data["meta"]
    assert meta["family"] == "movingai"
    assert meta["map"] == "room-32-32-4.map"
    assert meta["scenario"] == "room-32-32-4-random-1.scen"
    assert meta["agents"] == 20 and meta["seed"] == 1 and meta["paths"] == "congestion"
    assert meta["path_rounds"] >= 1 and 1 <= meta["path_round_kept"] <= meta["path_rounds"]
    assert sorted(data["priority"]) == sorted(r["id"] for r in data["robots"])
    assert data["routing"] == "congestion" and "priority" not in meta
    assert meta["cell"] == 1.0 and meta["y_axis"] == "down"
    assert meta["cycle_robots"] == [] and isinstance(meta["repair_rounds"], int)
    assert (meta["radius"], meta["vmax"], meta["amax"]) == (0.3, 1.0, 1.0)
    # obstacles: exactly the blocked cells
    polygons = [shapely.Polygon(rings[0], rings[1:]) for rings in data["obstacles"]]
    grid = read_map(vendored_map("room-32-32-4"))
    assert sum(p.area for p in polygons) == pytest.approx((~grid.free).sum())
    assert "room-32-32-4-random-1-a20" in err and "acyclic" in err


def test_imported_file_loads_and_solves(tmp_path, capsys):
    out = tmp_path / "w.json"
    code, _, err = run(
        capsys,
        "import",
        "movingai",
        vendored_map("warehouse-10-20-10-2-1"),
        "--scen",
        vendored_map("warehouse-10-20-10-2-1-random-1.scen"),
        "--agents",
        50,
        "-o",
        out,
    )
    assert code == 0, err
    instance = Instance.load(out)
    assert instance.n == 50 and instance.obstacles
    instance.check_obstacles(str(out))
    assert PrecedenceGraph.from_edges(
        50,
        endpoint_precedence_edges(
            [r.path for r in instance.robots], [r.radius for r in instance.robots]
        ),
    ).topological_order()
    code, text, err = run(capsys, "solve", out, "--planner", "stsf-n", "-o", tmp_path / "s.json")
    assert code == 0, text + err
    code, text, _ = run(capsys, "verify", out, tmp_path / "s.json")
    assert code == 0, text


def test_cell_size_ranges_and_determinism(capsys):
    argv = [
        "import",
        "movingai",
        vendored_map("random-32-32-10"),
        "--scen",
        vendored_map("random-32-32-10-random-1.scen"),
        "--agents",
        30,
        "--cell",
        2,
        "--radius",
        "0.2:0.9",
        "--vmax",
        "0.5:1",
        "--seed",
        3,
    ]
    code, out, err = run(capsys, *argv)
    assert code == 0, err
    data = json.loads(out)
    assert data["name"] == "random-32-32-10-random-1-a30-s3"
    radii = [r["radius"] for r in data["robots"]]
    assert all(0.2 <= r <= 0.9 for r in radii) and len(set(radii)) == 30
    assert all(0.5 <= r["vmax"] <= 1.0 and r["amax"] == 1.0 for r in data["robots"])
    assert data["meta"]["radius"] == [0.2, 0.9] and data["meta"]["cell"] == 2.0
    agent = read_scenario(vendored_map("random-32-32-10-random-1.scen")).agents[0]
    assert data["robots"][0]["path"][0] == [2 * agent.start[0] + 1, 2 * agent.start[1] + 1]
    assert run(capsys, *argv)[1] == out  # same arguments, same file


def test_random_pairs_and_shuffle():
    grid = read_map(vendored_map("room-32-32-4"))
    one = import_movingai(vendored_map("room-32-32-4"), agents=40, seed=1)
    two = import_movingai(vendored_map("room-32-32-4"), agents=40, seed=2)
    assert one.instance.name == "room-32-32-4-pairs-a40-s1"
    assert one.instance.meta["scenario"] is None
    cells = set()
    for robot in one.instance.robots:
        for x, y in (robot.start, robot.goal):
            assert grid.is_free(int(x), int(y))
            cells.add((x, y))
    assert len(cells) == 80  # all starts and goals distinct
    assert [r.start.tolist() for r in one.instance.robots] != [
        r.start.tolist() for r in two.instance.robots
    ]
    scen = vendored_map("room-32-32-4-random-1.scen")
    first = import_movingai(vendored_map("room-32-32-4"), scen, agents=10)
    shuffled = import_movingai(vendored_map("room-32-32-4"), scen, agents=10, shuffle=True, seed=4)
    assert shuffled.instance.name == "room-32-32-4-random-1-a10-s4"
    assert shuffled.instance.meta["shuffle"] is True
    starts = {tuple(a.start) for a in read_scenario(scen).agents}
    picked = [tuple((r.start - 0.5).astype(int)) for r in shuffled.instance.robots]
    assert set(picked) <= starts
    assert picked != [tuple((r.start - 0.5).astype(int)) for r in first.instance.robots]


def test_python_api_result():
    result = import_movingai(
        vendored_map("warehouse-10-20-10-2-1"),
        vendored_map("warehouse-10-20-10-2-1-random-2.scen"),
        agents=60,
        radius=(0.2, 0.4),
    )
    assert result.instance.n == 60
    assert isinstance(result.path_lengths, np.ndarray) and result.path_lengths.shape == (60,)
    assert np.all(result.path_lengths >= result.shortest_lengths - 1e-9)
    lengths = np.array([r.length for r in result.instance.robots])
    np.testing.assert_allclose(result.path_lengths, lengths)
    assert result.seconds > 0 and isinstance(result.repair_rounds, int)
    assert result.cycle_robots == [] and result.acyclic
    short = import_movingai(
        vendored_map("warehouse-10-20-10-2-1"),
        vendored_map("warehouse-10-20-10-2-1-random-2.scen"),
        agents=60,
        radius=(0.2, 0.4),
        paths="shortest",
    )
    np.testing.assert_allclose(short.path_lengths, short.shortest_lengths)
    np.testing.assert_allclose(short.shortest_lengths, result.shortest_lengths)
    assert short.instance.name.endswith("-shortest") and short.cycle_robots


def test_repair_breaks_a_cycle_that_avoiding_leaves():
    args = (vendored_map("room-32-32-4"), vendored_map("room-32-32-4-random-2.scen"))
    plain = import_movingai(*args, agents=50, repair_rounds=0, paths="avoid-endpoints")
    assert plain.cycle_robots and plain.instance.meta["sequentially_feasible"] is False
    repaired = import_movingai(*args, agents=50, paths="avoid-endpoints")
    assert repaired.cycle_robots == [] and repaired.repair_rounds >= 1
    assert repaired.instance.meta["rerouted_robots"]
    robots = repaired.instance.robots
    edges = endpoint_precedence_edges(
        [r.path for r in robots], np.array([r.radius for r in robots])
    )
    assert PrecedenceGraph.from_edges(len(robots), edges).topological_order() is not None


# ----------------------------------------------------------------------------- the cycle map


def import_cycle_map(tmp_path, capsys, paths: str) -> tuple[int, str, str, Path]:
    """`stsf import movingai` of the cycle map's two agents with the given path mode."""
    m = write(tmp_path, "cyc.map", CYCLE_MAP)
    s = write(tmp_path, "cyc.scen", CYCLE_SCEN)
    out_file = tmp_path / f"{paths}.json"
    args = ("import", "movingai", m, "--scen", s, "--agents", 2, "--paths", paths, "-o", out_file)
    code, out, err = run(capsys, *args)
    return code, out, err, out_file


def test_shortest_paths_leave_the_cycle_avoid_endpoints_removes_it(tmp_path, capsys):
    code, out, err, short = import_cycle_map(tmp_path, capsys, "shortest")
    assert code == 0 and out == ""
    assert "warning" in err and "cycle" in err and "a0, a1" in err
    data = json.loads(short.read_text())
    assert data["meta"]["cycle_robots"] == ["a0", "a1"]
    assert data["robots"][0]["path"] == [[1.5, 0.5], [8.5, 0.5]]  # straight over a1's start

    code, out, err, avoid = import_cycle_map(tmp_path, capsys, "avoid-endpoints")
    assert code == 0 and "warning" not in err
    data = json.loads(avoid.read_text())
    assert data["meta"]["cycle_robots"] == []
    assert data["robots"][0]["path"] == [[1.5, 0.5], [1.5, 2.5], [8.5, 2.5], [8.5, 0.5]]


def test_planners_on_the_cycle_map(tmp_path, capsys):
    short = import_cycle_map(tmp_path, capsys, "shortest")[3]
    avoid = import_cycle_map(tmp_path, capsys, "avoid-endpoints")[3]
    code, out, _ = run(capsys, "solve", short, "--planner", "sequential")
    assert code == 3 and "the precedence graph has a cycle: a0 -> a1 -> a0" in out
    code, out, _ = run(capsys, "solve", short, "--planner", "stsf-n")
    assert code == 3 and "no_solution" in out and "'a0'" in out and "'a1'" in out
    for planner in ("sequential", "stsf-1", "stsf-n"):
        sol = tmp_path / f"{planner}.json"
        code, out, err = run(capsys, "solve", avoid, "--planner", planner, "-o", sol)
        assert code == 0, out + err
        code, out, _ = run(capsys, "verify", avoid, sol)
        assert code == 0, out


# ----------------------------------------------------------------------------- bad input

GOOD_MAP = "type octile\nheight 4\nwidth 5\nmap\n.....\n.@@@.\n.....\n....@\n"
BAD_MAPS = {
    "wrong type": ("type hex\nheight 1\nwidth 1\nmap\n.\n", "m.map:1:"),
    "missing height": ("type octile\nwidth 2\nmap\n..\n", "m.map:3:"),
    "bad width": ("type octile\nheight 1\nwidth two\nmap\n..\n", "m.map:3:"),
    "no map line": ("type octile\nheight 1\nwidth 2\n..\n", "m.map:4:"),
    "short row": ("type octile\nheight 2\nwidth 3\nmap\n...\n..\n", "m.map:6:"),
    "long row": ("type octile\nheight 2\nwidth 3\nmap\n....\n...\n", "m.map:5:"),
    "missing rows": ("type octile\nheight 3\nwidth 2\nmap\n..\n..\n", "m.map:7:"),
    "extra rows": ("type octile\nheight 1\nwidth 2\nmap\n..\n..\n", "m.map:6:"),
    "unknown char": ("type octile\nheight 2\nwidth 3\nmap\n...\n.x.\n", "m.map:6:"),
    "empty file": ("", "m.map:1:"),
}
BAD_SCENS = {
    "outside the map": ("2\n0 0 4 0\n5 0 0 2\n", "s.scen:3:", 2),
    "on a blocked cell": ("2\n0 0 4 0\n1 1 0 2\n", "s.scen:3:", 2),
    "unreachable goal": ("1\n0 0 4 3\n", "s.scen:2:", 1),
    "duplicate start": ("2\n0 0 4 0\n0 0 0 2\n", "s.scen:3:", 2),
    "duplicate goal": ("3\n0 0 4 0\n0 2 3 3\n1 0 4 0\n", "s.scen:4:", 3),
    "start is goal": ("1\n2 2 2 2\n", "s.scen:2:", 1),
    "too few agents": ("2\n0 0 4 0\n0 2 3 3\n", "s.scen:1:", 3),
    "count mismatch": ("3\n0 0 4 0\n0 2 3 3\n", "s.scen:1:", 2),
    "three fields": ("2\n0 0 4 0\n0 2 3\n", "s.scen:3:", 2),
    "not an integer": ("1\n0 0 4 x\n", "s.scen:2:", 1),
    "bad header": ("agents 2\n0 0 4 0\n", "s.scen:1:", 1),
    "official field count": ("version 1\n0\tm.map\t5\t4\t0\t0\t4\t0\n", "s.scen:2:", 1),
    "official map size": ("version 1\n0\tm.map\t6\t4\t0\t0\t4\t0\t4\n", "s.scen:2:", 1),
    "official optimal": ("version 1\n0\tm.map\t5\t4\t0\t0\t4\t0\tnan\n", "s.scen:2:", 1),
}


def _assert_bad(capsys, tmp_path, argv, where):
    out_file = tmp_path / "out.json"
    code, out, err = run(capsys, *argv, "-o", out_file)
    assert code == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("stsf"), err
    assert where in lines[0], lines[0]
    assert "Traceback" not in err
    assert not out_file.exists() and not (tmp_path / "out.json.tmp").exists()


@pytest.mark.parametrize("case", sorted(BAD_MAPS))
def test_bad_map_exits_2_naming_file_and_line(case, tmp_path, capsys):
    text, where = BAD_MAPS[case]
    m = write(tmp_path, "m.map", text)
    _assert_bad(capsys, tmp_path, ["import", "movingai", m, "--agents", 1], where)


@pytest.mark.parametrize("case", sorted(BAD_SCENS))
def test_bad_scenario_exits_2_naming_file_and_line(case, tmp_path, capsys):
    text, where, n = BAD_SCENS[case]
    m = write(tmp_path, "m.map", GOOD_MAP)
    s = write(tmp_path, "s.scen", text)
    _assert_bad(capsys, tmp_path, ["import", "movingai", m, "--scen", s, "--agents", n], where)


def test_other_bad_input_exits_2(tmp_path, capsys):
    m = write(tmp_path, "m.map", GOOD_MAP)
    _assert_bad(
        capsys, tmp_path, ["import", "movingai", m, "--agents", 9], "m.map"
    )  # 16 free cells
    _assert_bad(
        capsys, tmp_path, ["import", "movingai", tmp_path / "nope.map", "--agents", 1], "nope.map"
    )
    _assert_bad(
        capsys, tmp_path, ["import", "movingai", m, "--agents", 1, "--radius", 0.51], "--radius"
    )
    _assert_bad(
        capsys,
        tmp_path,
        ["import", "movingai", m, "--agents", 1, "--radius", "0.4:0.2"],
        "--radius",
    )
    _assert_bad(capsys, tmp_path, ["import", "movingai", m, "--agents", 0], "--agents")
    _assert_bad(
        capsys, tmp_path, ["import", "movingai", m, "--agents", 1, "--paths", "any"], "--paths"
    )
    _assert_bad(
        capsys, tmp_path, ["import", "movingai", m, "--agents", 1, "--repair-rounds", -1], "repair"
    )


def test_largest_radius_that_fits(tmp_path, capsys):
    code, out, err = run(
        capsys,
        "import",
        "movingai",
        vendored_map("room-32-32-4"),
        "--agents",
        30,
        "--radius",
        0.5,
    )
    assert code == 0, err
    assert all(r["radius"] == 0.5 for r in json.loads(out)["robots"])


# ----------------------------------------------------------------------------- bench-import


def vendored_dir(tmp_path, names):
    """A folder of copies of vendored map files."""
    maps = tmp_path / "maps"
    maps.mkdir()
    for name in names:
        shutil.copy(vendored_map(name), maps / name)
    return maps


def run_bench_import(capsys, maps, rows_file, *options):
    return run(capsys, "bench-import", "--maps", maps, "--csv", rows_file, *options)


def test_bench_import(tmp_path, capsys):
    maps = vendored_dir(
        tmp_path, ("empty-16-16.map", "empty-16-16-random-1.scen", "empty-16-16-random-2.scen")
    )
    write(maps, "tiny.map", "type octile\nheight 6\nwidth 6\nmap\n" + "......\n" * 6)
    rows_file = tmp_path / "rows.csv"
    code, out, err = run_bench_import(
        capsys, maps, rows_file, "--robots", "5,10,20", "--scenarios", "1-2"
    )
    assert code == 0, err
    assert "acyclic avoid" in out and "empty-16-16" in out and "tiny" in out and "overall:" in out
    with rows_file.open() as fh:
        rows = list(csv.DictReader(fh))
    # empty-16-16: 2 scenarios x 3 N; tiny (36 cells, no scenario): seeds 1-2 x N in 5, 10
    # (20 pairs do not fit); each in both modes
    assert len(rows) == (2 * 3 + 2 * 2) * 2
    assert {r["paths"] for r in rows} == {"avoid-endpoints", "shortest"}
    assert all(float(r["ratio_median"]) >= 1.0 for r in rows)


def test_bench_import_solve(tmp_path, capsys):
    maps = vendored_dir(tmp_path, ("empty-16-16.map", "empty-16-16-random-1.scen"))
    rows_file = tmp_path / "rows.csv"
    code, out, err = run_bench_import(
        capsys, maps, rows_file, "--robots", "10", "--solve", "stsf-1"
    )
    assert code == 0, err
    with rows_file.open() as fh:
        rows = [r for r in csv.DictReader(fh) if r["paths"] == "avoid-endpoints"]
    assert rows and all(
        r["valid"] == "True" and int(r["knots"]) > 0 and int(r["bytes"]) > 0 for r in rows
    )


# ----------------------------------------------------------------------------- performance


@pytest.mark.slow
def test_import_time_warehouse_200():
    import_movingai(vendored_map("empty-16-16"), agents=5)  # kernels compiled or loaded
    result = import_movingai(
        vendored_map("warehouse-10-20-10-2-1"),
        vendored_map("warehouse-10-20-10-2-1-random-1.scen"),
        agents=200,
    )
    assert result.acyclic and result.seconds < 5.0


@pytest.mark.slow
def test_import_time_paris_1000():
    paris = VENDORED_DIR.parents[2].parent / "shared" / "maps" / "Paris_1_256.map"
    if not paris.is_file():
        pytest.skip(f"{paris} is not vendored (256 x 256, 64 kB)")
    import_movingai(vendored_map("empty-16-16"), agents=5)
    result = import_movingai(paris, agents=1000, seed=1)
    assert result.instance.n == 1000 and result.seconds < 60.0


def test_large_crowded_fleets_get_shortest_paths_by_default():
    """Past 1,000 robots on more than 5 % of the free cells the default routing gives way to
    shortest paths (stsf-lns's large-fleet path); other modes and smaller fleets are kept."""
    assert crowded_mode("congestion", 3000, 28_178) == "shortest"  # den520d, 10.6 %
    assert crowded_mode("congestion", 3000, 100_000) == "congestion"  # 3 %
    assert crowded_mode("congestion", 1000, 2_000) == "congestion"  # small fleets: routed
    assert crowded_mode("avoid-endpoints", 3000, 28_178) == "avoid-endpoints"

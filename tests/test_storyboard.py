"""Whole shows (issue 29): storyboards, formations smaller than the fleet, `stsf show`."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

from stsf.benchmarks.cli import main
from stsf.benchmarks.instances.generate import GenerationError, generate
from stsf.benchmarks.instances.show import assign, transition_instance
from stsf.benchmarks.instances.skybrush import import_skybrush, read_show_zip
from stsf.benchmarks.instances.storyboard import plan_show, read_storyboard
from stsf.heuristics.lns import LNSPlanner
from stsf.planners.base import Solution
from stsf.planners.instance import InputError, Instance
from stsf.planners.verify import verify


def write_csv(path, points, colors=None, prefix="p"):
    lines = ["Name,x_m,y_m,z_m" + (",Red,Green,Blue" if colors is not None else "")]
    for k, p in enumerate(points):
        rgb = "" if colors is None else ",{},{},{}".format(*colors[k])
        lines.append(f"{prefix}{k},{p[0]},{p[1]},{p[2]}{rgb}")
    path.write_text("\n".join(lines) + "\n")
    return path


def row(n, z, spacing=5.0, y=0.0):
    return [[spacing * k, y, z] for k in range(n)]


STORYBOARD = """\
name = "small"
fps = 10
park_altitude = 4.0

[takeoff]
drones = 9
spacing = 6.0

[[scene]]
shape = "sphere"
hold = 2.0

[[scene]]
name = "line"
file = "line.csv"
hold = 1.5
idle = "park"

[[scene]]
shape = "cube"
points = 8
idle = "land"
hold = 1.0
assignment = "fixed"

[landing]
mode = "home"
"""


@pytest.fixture
def storyboard(tmp_path):
    write_csv(tmp_path / "line.csv", row(6, 15.0), colors=[[255, 0, 0]] * 6)
    path = tmp_path / "show.toml"
    path.write_text(STORYBOARD)
    return path


def test_assignment_picks_the_drones_that_take_part():
    starts = np.array(row(5, 0.0))
    targets = np.array(row(2, 10.0, y=0.0))[[0, 1]] + [[15.0, 0, 0], [20.0, 0, 0]]
    target = assign(starts, targets, "optimal")
    assert sorted(target.tolist()) == [-1, -1, -1, 0, 1]
    assert target[3] == 0 and target[4] == 1  # the two nearest
    assert assign(starts, targets, "fixed").tolist() == [0, 1, -1, -1, -1]
    with pytest.raises(ValueError, match="needs a drone per point"):
        assign(targets, starts, "optimal")


@pytest.mark.parametrize("idle", ["hold", "park", "land"])
def test_idle_drones_hold_park_or_land(idle):
    starts = np.array(row(4, 10.0))
    targets = np.array([[0.0, 0.0, 20.0], [5.0, 0.0, 20.0]])
    spots = starts.copy()
    spots[:, 2] = 3.0 if idle == "park" else 0.0
    inst, target = transition_instance(
        "t", [f"d{k}" for k in range(4)], starts, targets, idle=idle, idle_points=spots
    )
    idle_goals = np.array([r.goal for r, t in zip(inst.robots, target, strict=True) if t < 0])
    assert len(idle_goals) == 2 and inst.meta["show"]["idle"]["mode"] == idle
    want = {"hold": 10.0 + 1e-3, "park": 3.0, "land": 0.0}[idle]
    assert idle_goals[:, 2] == pytest.approx(want)
    result = LNSPlanner(time_limit=10).plan(inst)
    assert verify(inst, result.trajectories).valid


def test_import_skybrush_of_a_smaller_formation(tmp_path, capsys):
    big = write_csv(tmp_path / "big.csv", row(3, 10.0), prefix="a")
    small = write_csv(tmp_path / "small.csv", [[0.0, 0.0, 20.0], [10.0, 0.0, 20.0]])
    out = tmp_path / "t.json"
    assert main(["import", "skybrush", str(big), str(small), "--idle", "land", "-o", str(out)]) == 0
    inst = Instance.load(out)
    assert inst.meta["show"]["idle"] == {"mode": "land", "drones": ["a1"]}
    capsys.readouterr()
    assert main(["import", "skybrush", str(small), str(big), "-o", str(tmp_path / "x.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "3 points" in err[0] and "only 2 drones" in err[0]
    assert not (tmp_path / "x.json").exists()
    with pytest.raises(Exception, match="park_altitude"):
        import_skybrush(big, small, idle="park")


def test_generator_no_longer_refuses_a_cycle_in_an_airspace():
    params = {"from": "sphere", "to": "grid", "history": "grid", "assignment": "fixed"}
    params.update(spacing=3.0, grid_spacing=3.0)  # the return home passes low over spots
    inst = generate("show", 30, 1, **params)
    assert inst.airspace is not None and inst.meta["cycle_robots"]
    assert inst.meta["sequentially_feasible"] is False
    result = LNSPlanner(time_limit=10).plan(inst)
    assert result.status.has_plan and verify(inst, result.trajectories).valid
    with pytest.raises(GenerationError, match="precedence cycle"):
        generate("show", 30, 1, fixed_paths="true", **params)


def test_storyboard_plans_and_writes_the_whole_show(tmp_path, storyboard, capsys):
    out = tmp_path / "show.zip"
    code = main(
        ["show", str(storyboard), "-o", str(out), "--timeline", str(tmp_path / "whole")]
        + ["--plans", str(tmp_path / "plans"), "--summary", str(tmp_path / "s.csv")]
    )
    printed = capsys.readouterr()
    assert code == 0, printed.err
    assert printed.out.count("\n| ") == 4  # a row a transition: 3 scenes and the landing
    assert "read back: positions within" in printed.err
    tracks = read_show_zip(out)
    assert sorted(tracks) == [f"d{k}" for k in range(9)]
    colors = {tuple(c) for t in tracks.values() for c in t.colors.tolist()}
    assert (255, 0, 0) in colors and (0, 0, 0) in colors  # the line's red, idle drones dark
    with zipfile.ZipFile(out) as zf:  # Skybrush reads every entry as a drone
        assert all(name.endswith(".csv") for name in zf.namelist())
    whole = Instance.load(tmp_path / "whole.json")
    solution = Solution.load(tmp_path / "whole.sol.json")
    assert verify(whole, solution).valid
    for k in range(1, 5):
        step = Instance.load(tmp_path / "plans" / f"step-{k:02d}.json")
        assert verify(step, Solution.load(tmp_path / "plans" / f"step-{k:02d}.sol.json")).valid
    home = [r.goal for r in Instance.load(tmp_path / "plans" / "step-04.json").robots]
    takeoff = [r.start for r in Instance.load(tmp_path / "plans" / "step-01.json").robots]
    assert np.allclose(home, takeoff, atol=2e-3)  # a drone landed already hops 1 mm


def test_plan_show_library(storyboard):
    show = plan_show(read_storyboard(storyboard), LNSPlanner(time_limit=10))
    assert len(show.steps) == 4
    assert [int((s.target < 0).sum()) for s in show.steps] == [0, 3, 1, 0]
    assert all(s.min_separation is None or s.min_separation >= 1 - 1e-9 for s in show.steps)
    assert show.duration == pytest.approx(
        sum(s.actuation_time for s in show.steps) + 2.0 + 1.5 + 1.0
    )


@pytest.mark.parametrize(
    "change, message",
    [
        (("hold = 2.0", "hold = -1"), r"scene 1 \('sphere'\): field 'hold'"),
        (('file = "line.csv"', 'file = "nope.csv"'), r"scene 2 \('line'\): field 'file'.*nope"),
        (("points = 8", "points = 12"), r"scene 3 \('cube'\): field 'points': 12 points"),
        (('shape = "sphere"', 'shape = "sphere"\nspacing = 2.0'), r"scene 1.*'spacing' 2 m"),
        (("hold = 1.0", "hold = 1.0\ncolour = 3"), r"scene 3 \('cube'\): unknown field 'colour'"),
        (('mode = "home"', 'mode = "sideways"'), r"landing: field 'mode'"),
        (("drones = 9", "drones = 0"), r"takeoff: field 'drones'"),
        (("park_altitude = 4.0", ""), r"scene 2 \('line'\): field 'idle' is 'park'"),
    ],
)
def test_bad_storyboard_names_file_step_and_field(tmp_path, storyboard, capsys, change, message):
    text = storyboard.read_text()
    old, new = change
    assert old in text
    storyboard.write_text(text.replace(old, new, 1))
    with pytest.raises(InputError, match=message):
        read_storyboard(storyboard)
    out = tmp_path / "show.zip"
    assert main(["show", str(storyboard), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(storyboard) in err[0]
    assert not out.exists()


def test_a_zip_beyond_the_memory_limit_is_refused_and_nothing_written(tmp_path, storyboard, capsys):
    """The zipped-CSV show holds every drone's samples several times over: one that would not
    fit in --memory-limit is refused with one line naming the limit and a frame rate that fits,
    exit 2, no file written (not even the summary asked for beside it)."""
    out, summary = tmp_path / "show.zip", tmp_path / "summary.csv"
    args = ["show", str(storyboard), "-o", str(out), "--summary", str(summary)]
    assert main([*args, "--memory-limit", "64K"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "memory limit" in err[0] and "--fps" in err[0], err
    assert not out.exists() and not summary.exists()
    assert main([*args, "--memory-limit", "1G"]) == 0 and out.exists()


def test_a_formation_file_too_tight_is_named(tmp_path, storyboard):
    write_csv(tmp_path / "line.csv", row(6, 15.0, spacing=2.0))
    with pytest.raises(InputError, match=r"scene 2 \('line'\): field 'file': drones 'p\d' and"):
        read_storyboard(storyboard)


def test_the_example_storyboard_reads(tmp_path):
    from pathlib import Path

    example = Path(__file__).resolve().parents[1] / "examples" / "show" / "storyboard.toml"
    sb = read_storyboard(example)
    assert sb.n == 100 and len(sb.scenes) == 4 and sb.scenes[2].idle == "park"
    assert json.loads(json.dumps(sb.limits.airspace.to_dict())) == {
        "horizontal_speed": 10.0,
        "vertical_speed": 2.0,
    }

"""End to end through the command line: a vendored MovingAI map imported, planned by stsf-lns,
verified in continuous time; and a plan made to break the robots' speed limit is caught."""

from __future__ import annotations

import json

import pytest

from stsf.benchmarks.cli import main
from stsf.benchmarks.instances.movingai import VENDORED_DIR
from stsf.planners.base import Solution
from stsf.planners.instance import Instance

MAP = VENDORED_DIR / "random-32-32-10.map"
SCEN = VENDORED_DIR / "random-32-32-10-random-1.scen"
AGENTS = 30


@pytest.mark.parametrize("fixed_paths", [False, True])
def test_import_solve_verify_a_map_through_the_command_line(tmp_path, capsys, fixed_paths):
    instance_file, solution_file = tmp_path / "map.json", tmp_path / "map-lns.json"
    argv = ["import", "movingai", str(MAP), "--scen", str(SCEN), "--agents", str(AGENTS)]
    argv += ["--fixed-paths"] if fixed_paths else []
    assert main([*argv, "-o", str(instance_file)]) == 0
    instance = Instance.load(instance_file)
    assert instance.n == AGENTS and (instance.grid is None) == fixed_paths

    argv = ["solve", str(instance_file), "--planner", "stsf-lns", "--time-limit", "20"]
    assert main([*argv, "-o", str(solution_file)]) == 0
    solution = Solution.load(solution_file)
    assert solution.planner == "stsf-lns" and solution.status.has_plan
    assert len(solution.trajectories) == AGENTS
    # On fixed paths nothing beats the static bound. Where the paths may change (a free-space
    # grid) stsf-lns re-routes and may beat the static bound of the imported paths (room-32-32-4
    # at 30 agents: R_A 47.10 s, that bound 49.56 s): the straight-line bound holds whatever
    # the paths. The plan's own bound is one of its R_A.
    bound = instance.static_bound() if fixed_paths else instance.straight_line_bound()
    assert solution.actuation_time >= bound - 1e-9
    assert solution.lower_bound <= solution.actuation_time + 1e-9

    capsys.readouterr()
    assert main(["verify", str(instance_file), str(solution_file)]) == 0
    assert "valid" in capsys.readouterr().out

    # the same plan twice as fast breaks vmax and amax: the verifier must say so
    data = json.loads(solution_file.read_text())
    for trajectory in data["trajectories"]:
        trajectory["knots"] = [[t / 2, d, 2 * v] for t, d, v in trajectory["knots"]]
    rushed = tmp_path / "rushed.json"
    rushed.write_text(json.dumps(data))
    assert main(["verify", str(instance_file), str(rushed)]) == 1

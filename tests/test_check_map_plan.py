"""The independent map-plan checker (examples/analysis/check_map_plan.py) accepts the toolkit's
verified plans on a map and refuses one whose robots touch."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from stsf.benchmarks.cli import main
from stsf.benchmarks.instances.movingai import vendored_map

CHECKER = Path(__file__).parents[1] / "examples" / "analysis" / "check_map_plan.py"


def _check(*files) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(CHECKER), *map(str, files)], capture_output=True, text=True
    )


def test_checker_agrees_with_the_verifier(tmp_path):
    mp, sc = vendored_map("room-32-32-4.map"), vendored_map("room-32-32-4-random-1.scen")
    inst, sol = tmp_path / "i.json", tmp_path / "s.json"
    assert (
        main(["import", "movingai", str(mp), "--scen", str(sc), "--agents", "25", "-o", str(inst)])
        == 0
    )
    assert main(["solve", str(inst), "--planner", "stsf-n", "-o", str(sol)]) == 0
    ok = _check(mp, sc, inst, sol)
    assert ok.returncode == 0 and ok.stdout.startswith("OK"), ok.stdout + ok.stderr

    # Every wait dropped (the knot intervals at rest removed): robots meet in the doors.
    data = json.loads(sol.read_text())
    for t in data["trajectories"]:
        knots, shift = [], 0.0
        for k, (at, d, v) in enumerate(t["knots"]):
            if k and v == 0 and t["knots"][k - 1][2] == 0 and d == t["knots"][k - 1][1]:
                shift += at - t["knots"][k - 1][0]
                continue
            knots.append([at - shift, d, v])
        knots[0][0] = 0.0
        t["knots"] = knots
    data["actuation_time"] = max(t["knots"][-1][0] for t in data["trajectories"])
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    refused = _check(mp, sc, inst, bad)
    verdict = main(["verify", str(inst), str(bad)])
    assert (refused.returncode == 1) == (verdict == 1), refused.stdout
    assert refused.returncode == 1 and "overlap" in refused.stdout, refused.stdout
    # the sampled mode (for 10,000 robots): fewer instants, the same verdicts here
    sampled = _check(mp, sc, inst, sol, "--samples", "3000")
    assert sampled.returncode == 0 and "3000 sampled instants" in sampled.stdout, sampled.stdout
    sampled = _check(mp, sc, inst, bad, "--samples", "3000")
    assert sampled.returncode == 1 and "overlap" in sampled.stdout, sampled.stdout


def test_heldout_pairs_are_distinct_free_and_read_by_the_importer(tmp_path):
    """examples/analysis/heldout_maps.py writes its own start/goal pairs (version 1 format):
    distinct starts, distinct goals, all in one free region, read back by the importer."""
    import importlib.util

    from stsf.benchmarks.instances.mapimport import import_movingai
    from stsf.benchmarks.instances.movingai import read_map, read_scenario

    path = CHECKER.with_name("heldout_maps.py")
    spec = importlib.util.spec_from_file_location("heldout_maps", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    mp = vendored_map("room-32-32-4.map")
    scen = tmp_path / "room-pairs-1.scen"
    assert module.write_pairs(mp, scen, 60, seed=1) == 60
    agents = read_scenario(scen).agents
    grid = read_map(mp)
    assert len({a.start for a in agents}) == len({a.goal for a in agents}) == 60
    assert all(grid.is_free(*a.start) and grid.is_free(*a.goal) for a in agents)
    assert import_movingai(mp, scen, agents=60).instance.n == 60

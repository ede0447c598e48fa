"""The `stsf` command line as a user meets it: pipes, exit codes, nothing written on error."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from stsf.benchmarks.cli import main


def run(*args, stdin=None):
    return subprocess.run(
        [sys.executable, "-m", "stsf.benchmarks.cli", *args],
        input=stdin,
        capture_output=True,
        text=True,
        check=False,
    )


def test_generate_solve_verify_pipeline(tmp_path):
    inst = tmp_path / "inst.json"
    sol = tmp_path / "sol.json"
    gen = run("generate", "paper", "--robots", "30", "--seed", "1")
    assert gen.returncode == 0
    inst.write_text(gen.stdout)
    solved = run("solve", "-", "--planner", "sequential", "-o", "-", stdin=gen.stdout)
    assert solved.returncode == 0, solved.stderr
    assert "status feasible" in solved.stderr and "R_A" in solved.stderr
    sol.write_text(solved.stdout)
    data = json.loads(solved.stdout)
    assert data["format"] == "stsf-solution/1" and len(data["trajectories"]) == 30
    checked = run("verify", str(inst), str(sol))
    assert checked.returncode == 0, checked.stdout
    assert checked.stdout.startswith("valid")


def test_verify_rejects_a_colliding_plan(tmp_path, capsys):
    from stsf.planners.base import PlanResult, Status, Termination
    from stsf.planners.instance import Instance
    from stsf.planners.problem import Problem

    inst_file, sol_file = tmp_path / "i.json", tmp_path / "s.json"
    assert main(["generate", "crossing", "-n", "24", "-o", str(inst_file)]) == 0
    inst = Instance.load(inst_file)
    problem = Problem.build(inst)
    everyone_at_once = [problem.timing.no_wait(r, 0.0) for r in range(inst.n)]
    result = PlanResult(Status.FEASIBLE, Termination.CONVERGED, problem.realize(everyone_at_once))
    result.to_solution(inst, "rogue").save(sol_file)
    capsys.readouterr()
    assert main(["verify", str(inst_file), str(sol_file)]) == 1
    assert "collide" in capsys.readouterr().out


@pytest.mark.parametrize(
    "content, fragment",
    [
        ("{not json", "malformed JSON"),
        ('{"format": "stsf-instance/1", "robots": []}', "empty"),
        (
            '{"format": "stsf-instance/1", "robots": [{"id": "x", "radius": 0.3, "vmax": 0.1,'
            ' "amax": 0.1, "path": [[0, 0], [0, 0]]}]}',
            "(id 'x')",
        ),
    ],
)
def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, content, fragment):
    bad = tmp_path / "bad.json"
    bad.write_text(content)
    out = tmp_path / "out.json"
    proc = run("solve", str(bad), "--planner", "sequential", "-o", str(out))
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and fragment in proc.stderr and "bad.json" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists()


def test_usage_errors_exit_2(tmp_path, capsys):
    assert main(["solve", "x.json"]) == 2  # missing --planner
    inst = tmp_path / "i.json"
    main(["generate", "paper", "-n", "3", "-o", str(inst)])
    assert main(["solve", str(inst), "-p", "no-such-planner"]) == 2
    assert main(["solve", str(inst), "-p", "sequential", "--gap", "0.1"]) == 2
    assert main(["generate", "paper", "-n", "0"]) == 2
    assert main(["verify", "-", "-"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err


def test_no_plan_exits_3_and_writes_nothing(tmp_path):
    inst = tmp_path / "swap.json"
    inst.write_text(
        json.dumps(
            {
                "format": "stsf-instance/1",
                "name": "swap",
                "robots": [
                    {
                        "id": "a",
                        "radius": 0.3,
                        "vmax": 0.15,
                        "amax": 0.15,
                        "path": [[0, 0], [10, 0]],
                    },
                    {
                        "id": "b",
                        "radius": 0.3,
                        "vmax": 0.15,
                        "amax": 0.15,
                        "path": [[10, 0.1], [0, 0.1]],
                    },
                ],
            }
        )
    )
    out = tmp_path / "sol.json"
    proc = run("solve", str(inst), "--planner", "sequential", "-o", str(out))
    assert proc.returncode == 3
    assert "no_solution" in proc.stdout and "cycle" in proc.stdout
    assert not out.exists()


def test_planners_lists_every_planner_with_its_state_and_rules(capsys):
    from stsf.planners.registry import get_spec, planner_names

    assert main(["planners"]) == 0
    lines = {line.split()[0]: line for line in capsys.readouterr().out.splitlines()}
    for name in planner_names():
        spec = get_spec(name)
        assert name in lines and spec.description.split()[0] in lines[name]
        rules = spec.load().stop_rules
        assert (f"[stop: {', '.join(rules)}]" in lines[name]) == bool(rules)
    assert "[stop: lemma1, rt, limit]" in lines["stsf-n"] and "[stop:" not in lines["stsf-1"]


@pytest.mark.parametrize(
    "planner, rule, fragment",
    [
        (
            "stsf-1",
            "rt",
            "planner 'stsf-1' has no stopping rule (planners with one: stsf-n, stsf-k, stsf-lns, "
            "milp, cpsat); it does not take --stop",
        ),
        ("sequential", "limit", "planner 'sequential' has no stopping rule"),
        ("cpsat", "lemma1", "stop must be one of limit, rt"),
        ("stsf-n", "sometimes", "argument --stop: invalid choice: 'sometimes'"),
    ],
)
def test_stop_usage_errors_in_solve(tmp_path, capsys, planner, rule, fragment):
    inst, out = tmp_path / "i.json", tmp_path / "s.json"
    assert main(["generate", "paper", "-n", "3", "-o", str(inst)]) == 0
    capsys.readouterr()
    assert main(["solve", str(inst), "-p", planner, "--stop", rule, "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert fragment in err and err.count("\n") == 1 and "Traceback" not in err
    assert not out.exists()


def test_solve_passes_stop_to_the_planner(tmp_path, capsys, monkeypatch):
    from stsf.planners import registry

    built = []
    real = registry.build_planner

    def spy(name, **options):
        built.append(planner := real(name, **options))
        return planner

    monkeypatch.setattr(registry, "build_planner", spy)
    inst, out = tmp_path / "i.json", tmp_path / "s.json"
    assert main(["generate", "paper", "-n", "4", "-o", str(inst)]) == 0
    assert main(["solve", str(inst), "-p", "stsf-k", "--stop", "rt", "-o", str(out)]) == 0
    assert out.exists() and [(p.name, p.stop) for p in built] == [("stsf-k", "rt")]

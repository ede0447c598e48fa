"""The benchmark harness: verified rows with every column, resume, failures as rows, Dask."""

from __future__ import annotations

import dataclasses
import json
import re
import shutil
import sys
from pathlib import Path

import psutil
import pytest

from stsf.benchmarks.cli import main
from stsf.benchmarks.errors import ParameterError
from stsf.benchmarks.harness.sweep import SweepSpec, build_jobs, run_sweep
from stsf.benchmarks.instances.generate import generate
from stsf.benchmarks.result_rows import (
    ADDED_COLUMNS,
    COLUMNS,
    RENAMED_COLUMNS,
    load_results,
    row_key,
)
from stsf.planners.registry import PlannerSpec, make_planner

from .fake_planners import FAKE_TARGETS

TINY = {"planners": ["sequential"], "families": ["paper", "crossing"], "robots": [4, 6]}


@pytest.fixture
def fake_planners(monkeypatch):
    from stsf.planners import registry

    for name, target in FAKE_TARGETS.items():
        monkeypatch.setitem(registry._REGISTRY, name, PlannerSpec(name, target, "test planner"))


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    """One small sequential sweep through the local executor, shared read-only."""
    out = tmp_path_factory.mktemp("sweep") / "results.csv"
    rows = run_sweep(SweepSpec(**TINY, time_limit=30), out, workers=2, progress=False)
    return out, rows


def _children_running_jobs() -> list[psutil.Process]:
    found = []
    for child in psutil.Process().children(recursive=True):
        try:
            if "stsf.benchmarks.harness.executors" in " ".join(child.cmdline()):
                found.append(child)
        except psutil.Error:
            pass
    return found


def test_sweep_rows_are_verified_and_complete(local_sweep):
    out, rows = local_sweep
    assert len(rows) == 4
    header = out.read_text().splitlines()[0]
    assert header.split(",") == list(COLUMNS)
    for row in rows:
        assert set(row) == set(COLUMNS)
        assert row["status"] == "feasible" and row["valid"] is True
        assert row["termination"] == "converged" and row["message"] == ""
        assert row["response_time"] == pytest.approx(
            row["computation_time"] + row["actuation_time"]
        )
        assert row["actuation_time"] >= row["static_bound"] > 0
        assert row["gap"] == pytest.approx(
            (row["actuation_time"] - row["lower_bound"]) / row["actuation_time"]
        )
        assert 0 < row["computation_time"] < row["wall_time"]
        assert row["time_limit"] == 30.0 and row["threads"] == 1 and row["options"] == {}
        assert row["boxes"] >= 0 and row["trace"] == []
        assert row["solver_versions"]["numpy"] and "ortools" in row["solver_versions"]
        assert "cores" in row["machine"]
        assert re.fullmatch(r"([0-9a-f]{40})?", row["git_commit"])
        assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", row["started_at"])
        # The same run in this process gives the same plan: rows are the planner's real numbers.
        family, n = row["family"], row["n_robots"]
        instance = generate(family, n, row["seed"])
        assert row["instance"] == instance.name
        assert row["static_bound"] == pytest.approx(instance.static_bound())
        assert row["actuation_time"] == pytest.approx(
            make_planner("sequential").plan(instance).actuation_time, rel=1e-12
        )
    assert {(r["family"], r["n_robots"], r["seed"]) for r in rows} == {
        (f, n, 1) for f in ("paper", "crossing") for n in (4, 6)
    }
    # CSV and JSONL hold the same typed rows (in completion order; run_sweep returns job order).
    assert load_results(out) == load_results(out.with_suffix(".jsonl"))
    assert sorted(load_results(out), key=row_key) == sorted(rows, key=row_key)


def test_rerun_skips_finished_rows(local_sweep, tmp_path):
    out = tmp_path / "results.csv"
    shutil.copy(local_sweep[0], out)
    shutil.copy(local_sweep[0].with_suffix(".jsonl"), out.with_suffix(".jsonl"))
    before = out.read_text()
    new_rows = []
    rows = run_sweep(
        SweepSpec(**TINY, time_limit=30), out, workers=2, progress=False, on_row=new_rows.append
    )
    assert new_rows == []  # nothing ran
    assert out.read_text() == before
    assert rows == local_sweep[1]


def test_interrupted_sweep_resumes(local_sweep, tmp_path):
    out = tmp_path / "results.csv"
    lines = local_sweep[0].read_text().splitlines(keepends=True)
    # Header, two finished rows, then a row torn by the interruption (no JSONL twin either).
    out.write_text("".join(lines[:3]) + lines[3][: len(lines[3]) // 2])
    new_rows = []
    rows = run_sweep(
        SweepSpec(**TINY, time_limit=30), out, workers=2, progress=False, on_row=new_rows.append
    )
    assert len(new_rows) == 2
    written = load_results(out)
    assert len(written) == 4 and len({row_key(r) for r in written}) == 4
    assert load_results(out.with_suffix(".jsonl")) == written
    expected = {row_key(r): r["actuation_time"] for r in local_sweep[1]}
    assert {row_key(r): r["actuation_time"] for r in rows} == expected


def test_failures_become_rows_and_the_sweep_continues(tmp_path, fake_planners):
    out = tmp_path / "results.csv"
    # the workers that end on their own get a grace no loaded machine exhausts (a worker's
    # start alone took 4 s at a load of 17); only the hanging one meets its 4.5 s limit
    ending = SweepSpec(
        planners=["fake-raise", "fake-die", "fake-collide", "sequential"],
        families=["crossing"],
        robots=[4],
        time_limit=0.5,
        grace_factor=1.0,
        grace_seconds=300.0,
    )
    hanging = dataclasses.replace(ending, planners=["fake-hang"], grace_seconds=4.0)
    rows = {
        r["planner"]: r
        for spec in (ending, hanging)
        for r in run_sweep(spec, out, workers=2, progress=False)
    }
    assert rows["fake-raise"]["status"] == "error"
    assert "RuntimeError: boom" in rows["fake-raise"]["message"]
    assert rows["fake-die"]["status"] == "error"
    assert "worker process died (exit code 7)" in rows["fake-die"]["message"]
    assert rows["fake-hang"]["status"] == "timeout"
    assert rows["fake-hang"]["message"].startswith("killed after 4.5 s")
    assert rows["fake-hang"]["wall_time"] >= 4.5
    collide = rows["fake-collide"]
    assert collide["status"] == "feasible" and collide["valid"] is False
    assert collide["actuation_time"] is None and collide["response_time"] is None
    assert collide["computation_time"] is not None
    assert collide["message"].startswith("invalid plan:") and "collide" in collide["message"]
    assert rows["sequential"]["valid"] is True
    for row in rows.values():
        assert set(row) == set(COLUMNS) and row["static_bound"] > 0
        assert row["instance"] == "crossing-n4-s1"
    assert len(load_results(out)) == 5 and len(load_results(out.with_suffix(".jsonl"))) == 5
    assert not _children_running_jobs()


def test_retry_failed_reruns_error_rows_only(tmp_path, fake_planners):
    out = tmp_path / "results.csv"
    spec = SweepSpec(planners=["fake-raise", "sequential"], families=["paper"], robots=[3])
    run_sweep(spec, out, workers=2, progress=False)
    new_rows = []
    run_sweep(spec, out, workers=2, progress=False, retry_failed=True, on_row=new_rows.append)
    assert [r["planner"] for r in new_rows] == ["fake-raise"]
    rows = load_results(out)
    assert sorted(r["planner"] for r in rows) == ["fake-raise", "sequential"]
    assert len(load_results(out.with_suffix(".jsonl"))) == 2


def test_ctrl_c_kills_running_jobs_and_keeps_finished_rows(tmp_path, fake_planners):
    out = tmp_path / "results.csv"
    # a deadline far beyond pytest's timeout: waiting for the hang would fail the test
    spec = SweepSpec(
        planners=["sequential", "fake-hang"], families=["paper"], robots=[3], time_limit=10_000
    )

    def interrupt(row):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(spec, out, workers=2, progress=False, on_row=interrupt)
    assert [r["planner"] for r in load_results(out)] == ["sequential"]
    assert not _children_running_jobs()  # the hanging job was killed, not orphaned


def test_resume_key_separates_options_limits_and_generator_params(fake_planners):
    base = build_jobs(SweepSpec(planners=["sequential"], robots=[3], time_limit=5))
    other = [
        SweepSpec(planners=["sequential"], robots=[3], time_limit=6),
        SweepSpec(planners=["sequential"], robots=[3], time_limit=5, threads=2),
        SweepSpec(planners=["sequential"], robots=[3], time_limit=5, params={"field": 20}),
        SweepSpec(
            planners=["sequential"],
            robots=[3],
            time_limit=5,
            options={"sequential": {"slice_factor": 2.0}},
        ),
    ]
    keys = {base[0].key} | {build_jobs(spec)[0].key for spec in other}
    assert len(keys) == 5
    assert build_jobs(other[2])[0].instance == "paper-n3-s1+field=20"


def test_bench_command_with_an_instance_directory(tmp_path, capsys):
    inst_dir = tmp_path / "instances"
    inst_dir.mkdir()
    for seed in (1, 2):
        generate("formation", 4, seed).save(inst_dir / f"f{seed}.json")
    out = tmp_path / "out" / "results.csv"
    argv = ["bench", "--planners", "sequential", "--instances", str(inst_dir)]
    argv += ["--time-limit", "10", "--jobs", "2", "--no-progress", "-o", str(out)]
    assert main(argv) == 0
    rows = load_results(out)
    assert sorted(r["instance"] for r in rows) == ["formation-n4-s1", "formation-n4-s2"]
    assert all(r["family"] == "formation" and r["valid"] for r in rows)
    assert "sequential" in capsys.readouterr().out


@pytest.mark.parametrize(
    "extra, fragment",
    [
        (["--planners", "no-such"], "unknown planner 'no-such'"),
        (["--planners", "sequential", "--family", "paper,mars"], "unknown family 'mars'"),
        (["--planners", "sequential", "--param", "nope=1"], "unknown parameter 'nope'"),
        (["--planners", "sequential", "--option", "sequential.nope=1"], "does not take option"),
        (
            ["--planners", "sequential", "--option", "stsf-n.seed=1"],
            "--option: planner 'stsf-n' is not one of the planners",
        ),
        (
            ["--planners", "sequential", "--option", "sequential.time_limit=1"],
            "--time-limit: a parameter of the sweep",
        ),
        (["--planners", "sequential", "--option", "sequential.slice_factor=-1"], "slice_factor"),
        (["--planners", "sequential", "--scheduler", "x", "--executor", "local"], "--scheduler"),
    ],
)
def test_bad_arguments_fail_fast_and_write_nothing(tmp_path, capsys, extra, fragment):
    out = tmp_path / "results.csv"
    argv = ["bench", "--robots", "3", "--time-limit", "5", "--no-progress", "-o", str(out)]
    assert main(argv + extra) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and fragment in err and "Traceback" not in err
    assert not out.exists() and not out.with_suffix(".jsonl").exists()


def test_bad_instance_file_fails_fast_naming_the_file(tmp_path, capsys):
    inst_dir = tmp_path / "instances"
    inst_dir.mkdir()
    generate("paper", 3, 1).save(inst_dir / "good.json")
    data = generate("paper", 3, 2).to_dict()
    data["robots"][1]["vmax"] = -1
    (inst_dir / "bad.json").write_text(json.dumps(data))
    out = tmp_path / "results.csv"
    argv = ["bench", "--planners", "sequential", "--instances", str(inst_dir)]
    assert main(argv + ["--time-limit", "5", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bad.json" in err and "vmax" in err
    assert not out.exists()


def test_a_foreign_results_file_is_refused(tmp_path, capsys):
    out = tmp_path / "results.csv"
    out.write_text("a,b\n1,2\n")
    argv = ["bench", "--planners", "sequential", "--robots", "3", "--time-limit", "5"]
    assert main(argv + ["-o", str(out)]) == 2
    assert "results.csv" in capsys.readouterr().err
    assert out.read_text() == "a,b\n1,2\n"


def test_run_sweep_without_a_file_and_usage_errors_in_the_api():
    rows = run_sweep(SweepSpec(planners=["sequential"], robots=[2]), None, progress=False)
    assert len(rows) == 1 and rows[0]["valid"]
    with pytest.raises(ParameterError, match="time_limit: must be > 0") as caught:
        build_jobs(SweepSpec(planners=["sequential"], robots=[2], time_limit=-1))
    assert caught.value.parameter == "time_limit" and "--" not in str(caught.value)


def test_dask_executor_gives_the_same_rows_as_the_local_one(local_sweep, tmp_path, fake_planners):
    pytest.importorskip("distributed")
    out = tmp_path / "dask.csv"
    # half of the local sweep's instances (4 robots), each planner once more on dask
    spec = SweepSpec(
        **{**TINY, "planners": ["sequential", "fake-raise"], "robots": [4]}, time_limit=30
    )
    rows = run_sweep(spec, out, executor="dask", workers=2, progress=False)
    local = {row_key(r): r for r in local_sweep[1] if r["n_robots"] == 4}
    dask_rows = {row_key(r): r for r in rows if r["planner"] == "sequential"}
    assert len(local) == 2 and dask_rows.keys() == local.keys()
    same = ("status", "valid", "actuation_time", "lower_bound", "static_bound", "boxes", "gap")
    for key, row in dask_rows.items():
        assert {c: row[c] for c in same} == {c: local[key][c] for c in same}
        assert set(row) == set(COLUMNS)
    errors = [r for r in rows if r["planner"] == "fake-raise"]
    assert len(errors) == 2 and all(r["status"] == "error" for r in errors)
    assert len(load_results(out)) == 4


def test_dask_executor_without_dask_is_a_one_line_error(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    out = tmp_path / "results.csv"
    with pytest.raises(ParameterError, match=r"pip install 'stsf-toolkit\[dask\]'"):
        run_sweep(SweepSpec(planners=["sequential"], robots=[2]), out, executor="dask")
    assert not out.exists()


# ----------------------------------------------------------------------------- old results files

OLD_RESULTS = Path(__file__).resolve().parents[1] / "benchmarks" / "results" / "paper-fig5.csv"
OLD_NAMES = {new: old for old, new in RENAMED_COLUMNS.items()}
OLD_COLUMNS = [OLD_NAMES.get(c, c) for c in COLUMNS if c not in ADDED_COLUMNS]


def _old_format_copy(tmp_path) -> Path:
    """The committed Fig. 5 results (written before the map columns, with `static_lb` for the
    static bound), CSV only, cut short."""
    lines = OLD_RESULTS.read_text(encoding="utf-8").splitlines(keepends=True)
    assert lines[0].rstrip("\n").split(",") == OLD_COLUMNS  # the committed file is old-format
    out = tmp_path / "old.csv"
    out.write_text("".join(lines[:5]), encoding="utf-8")
    return out


def test_old_format_results_load_with_none_in_the_new_columns(tmp_path):
    rows = load_results(OLD_RESULTS)
    assert len(rows) == 80 and all(r["map"] is None and r["paths"] is None for r in rows)
    assert all(set(r) == set(COLUMNS) for r in rows)
    assert all(r["static_bound"] > 0 for r in rows)  # read from the old column `static_lb`
    assert rows[0]["instance"] == "paper-n30-s1" and rows[0]["valid"] is True


def test_appending_to_an_old_format_csv_rewrites_it_with_the_new_header(tmp_path):
    out = _old_format_copy(tmp_path)
    old_rows = load_results(out)
    new_rows = []
    run_sweep(
        SweepSpec(planners=["sequential"], robots=[3], time_limit=10),
        out,
        progress=False,
        on_row=new_rows.append,
    )
    assert len(new_rows) == 1
    assert out.read_text().splitlines()[0].split(",") == list(COLUMNS)
    rows = load_results(out)
    assert rows[:4] == old_rows and rows[4]["instance"] == "paper-n3-s1"
    assert load_results(out.with_suffix(".jsonl")) == rows


# ----------------------------------------------------------------------------- --stop


def test_stop_applies_to_the_planners_that_take_it(tmp_path, capsys):
    jobs = {j.planner: j for j in build_jobs(
        SweepSpec(planners=["sequential", "stsf-1", "stsf-n", "stsf-k"], robots=[3], stop="rt")
    )}  # fmt: skip
    assert jobs["sequential"].options == {} and jobs["stsf-1"].options == {}
    assert jobs["stsf-n"].options == {"stop": "rt"} and jobs["stsf-k"].options == {"stop": "rt"}
    # An explicit --option PLANNER.stop wins for its planner.
    spec = SweepSpec(
        planners=["stsf-n", "stsf-k"],
        robots=[3],
        stop="limit",
        options={"stsf-n": {"stop": "lemma1"}},
    )
    assert [j.options for j in build_jobs(spec)] == [{"stop": "lemma1"}, {"stop": "limit"}]
    # Through the command line: rows carry the rule in their options, series are told apart.
    out = tmp_path / "stop.csv"
    argv = ["bench", "--planners", "stsf-1,stsf-n", "--robots", "4", "--time-limit", "10"]
    assert main([*argv, "--stop", "rt", "--no-progress", "-o", str(out)]) == 0
    assert "stsf-n [stop=rt]" in capsys.readouterr().out
    options = {r["planner"]: r["options"] for r in load_results(out)}
    assert options == {"stsf-1": {}, "stsf-n": {"stop": "rt"}}


@pytest.mark.parametrize(
    "planners, rule, fragment",
    [
        ("sequential,stsf-1", "rt", "none of the planners sequential, stsf-1 takes a stopping"),
        ("stsf-n,cpsat", "lemma1", "planner 'cpsat': stop must be one of limit, rt"),
        ("stsf-n", "never", "argument --stop: invalid choice"),
    ],
)
def test_bad_stop_rules_fail_fast(tmp_path, capsys, planners, rule, fragment):
    out = tmp_path / "r.csv"
    argv = ["bench", "--planners", planners, "--robots", "3", "--time-limit", "5"]
    assert main([*argv, "--stop", rule, "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert fragment in err and err.count("\n") == 1
    assert not out.exists()


def test_the_planner_lists_come_from_the_registry(tmp_path, capsys, fake_planners):
    """`bench` runs a newly registered planner and refuses an unknown one naming the registry's
    planners, and `stsf planners` marks exactly the planners whose class declares stopping
    rules, with those rules."""
    from stsf.planners.registry import planner_names, planners_with_stop, stop_rules

    out = tmp_path / "fake.csv"
    argv = ["bench", "--family", "crossing", "--robots", "2", "--seeds", "1", "--time-limit", "5"]
    argv += ["--no-progress"]
    main([*argv, "--planners", "fake-raise", "-o", str(out)])
    assert [r["planner"] for r in load_results(out)] == ["fake-raise"]
    capsys.readouterr()
    assert main([*argv, "--planners", "no-such", "-o", str(tmp_path / "none.csv")]) == 2
    err = capsys.readouterr().err
    assert "no-such" in err and all(name in err for name in planner_names())
    assert main(["planners"]) == 0
    marked = {
        line.split()[0]: line.split("[stop: ")[1].rstrip("]").split(", ")
        for line in capsys.readouterr().out.splitlines()
        if "[stop: " in line
    }
    assert marked == {name: list(stop_rules(name)) for name in planners_with_stop()}
    assert "stsf-lns" in marked and "stsf-1" not in marked


# ----------------------------------------------------------------------------- bench-rt


def test_bench_rt_runs_both_rules_and_prints_the_regret(tmp_path, capsys):
    out = tmp_path / "rt.csv"
    argv = ["bench-rt", "--family", "paper", "--robots", "6", "--seeds", "1", "--time-limit", "3"]
    argv += ["--planners", "stsf-n,stsf-1", "--no-progress", "-o", str(out)]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    rows = load_results(out)
    assert sorted((r["planner"], json.dumps(r["options"])) for r in rows) == [
        ("stsf-1", "{}"),
        ("stsf-n", '{"stop": "limit"}'),
        ("stsf-n", '{"stop": "rt"}'),
    ]
    assert all(r["valid"] for r in rows)
    assert "oracle R_T" in printed and "median regret" in printed
    lines = {tuple(line.split()[2:4]) for line in printed.splitlines() if line.startswith("paper")}
    assert lines == {("stsf-1", "-"), ("stsf-n", "limit"), ("stsf-n", "rt")}
    regret_line = next(line for line in printed.splitlines() if line.startswith("stsf-n "))
    assert regret_line.split()[-2:] == ["1", "0"]  # one instance, no rt run without a plan


def test_bench_rt_default_suite_covers_the_families_and_the_map():
    import argparse

    from stsf.benchmarks.commands.bench_rt import DEFAULT_PLANNERS, suite_specs
    from stsf.planners.registry import stop_rules

    args = argparse.Namespace(
        family=None, robots=None, param=None, planners=list(DEFAULT_PLANNERS), seeds=3,
        time_limit=120.0,
    )  # fmt: skip
    specs = suite_specs(args)
    assert [(s.families[0], list(s.robots), s.stop) for s in specs[::2]] == [
        ("paper", [30, 120], "rt"),
        ("crossing", [20, 40], "rt"),
        ("corridor", [30, 120], "rt"),
        ("movingai", [50], "rt"),
    ]
    assert {s.stop for s in specs[1::2]} == {"limit"}
    assert specs[-1].params["scen"] == "warehouse-10-20-10-2-1-random-{seed}.scen"
    assert all(s.time_limit == 120.0 and s.seed_list == [1, 2, 3] for s in specs)
    assert all({"rt", "limit"} <= set(stop_rules(p)) for p in DEFAULT_PLANNERS)  # both rules run

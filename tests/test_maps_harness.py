"""MovingAI maps in the harness: `stsf bench --family movingai`, map columns, the demo's map run."""

from __future__ import annotations

import json

import numpy as np
import pytest

from stsf.benchmarks.cli import main
from stsf.benchmarks.harness.executors import Job
from stsf.benchmarks.harness.sweep import SweepSpec, build_jobs, run_sweep
from stsf.benchmarks.instances.families import movingai_instance
from stsf.benchmarks.instances.mapimport import import_movingai
from stsf.benchmarks.instances.movingai import vendored_map
from stsf.benchmarks.result_rows import load_results
from stsf.planners.instance import Instance
from stsf.planners.registry import make_planner
from stsf.planners.verify import verify

WAREHOUSE = "warehouse-10-20-10-2-1"
SCEN_1 = f"{WAREHOUSE}-random-1.scen"
SCEN_SEEDED = f"{WAREHOUSE}-random-{{seed}}.scen"


def _spec(**kw) -> SweepSpec:
    base = {
        "planners": ["sequential", "stsf-1"],
        "families": ["movingai"],
        "robots": [8],
        "seeds": 1,
        "time_limit": 20,
        "params": {"map": WAREHOUSE, "scen": SCEN_1},
    }
    return SweepSpec(**{**base, **kw})


def test_a_map_sweep_row_records_map_and_paths_and_holds_a_verified_plan(tmp_path):
    out = tmp_path / "maps.csv"
    rows = run_sweep(_spec(), out, workers=2, progress=False)
    assert len(rows) == 2
    for row in rows:
        assert row["family"] == "movingai" and row["n_robots"] == 8 and row["seed"] == 1
        assert row["map"] == f"{WAREHOUSE}.map" and row["paths"] == "congestion"
        assert row["valid"] is True and row["status"] == "feasible"
        assert row["instance"] == f"{WAREHOUSE}-random-1-a8-s1"  # a seeded shuffle
    # The CSV and its JSONL twin agree (empty map cells of other rows read back as None).
    assert load_results(out) == load_results(out.with_suffix(".jsonl"))
    # The row's R_A is the planner's on the very instance the seed describes.
    imported = import_movingai(
        vendored_map(WAREHOUSE), vendored_map(SCEN_1), agents=8, seed=1, shuffle=True
    )
    row = next(r for r in rows if r["planner"] == "stsf-1")
    solution = make_planner("stsf-1").plan(imported.instance).to_solution(imported.instance, "x")
    assert verify(imported.instance, solution).valid
    assert row["actuation_time"] == pytest.approx(solution.actuation_time, rel=1e-9)


def test_jobs_embed_the_instance_so_workers_need_no_map_files(tmp_path, monkeypatch):
    job = build_jobs(_spec(planners=["sequential"]))[0]
    assert "document" in job.source and "file" not in job.source
    assert job.map == f"{WAREHOUSE}.map" and job.paths == "congestion"
    shipped = Job.from_dict(json.loads(json.dumps(job.to_dict())))
    monkeypatch.chdir(tmp_path)  # nowhere near the map files
    instance = shipped.load_instance()
    assert instance.name == job.instance and len(instance.obstacles) > 0
    assert instance.meta["map"] == f"{WAREHOUSE}.map" and instance.meta["y_axis"] == "down"


def test_seed_semantics():
    params = {"map": WAREHOUSE, "scen": SCEN_1}
    # A scenario: seed s shuffles its agents, then the first N are taken.
    one, two = (movingai_instance(params, 6, s).instance for s in (1, 2))
    assert one.meta["shuffle"] and one.meta["seed"] == 1 and two.meta["seed"] == 2
    assert [r.start.tolist() for r in one.robots] != [r.start.tolist() for r in two.robots]
    # {seed} in the scen path: the seed picks the file; its first N agents, no shuffle.
    seeded = {"map": WAREHOUSE, "scen": SCEN_SEEDED}
    for seed in (1, 2):
        inst = movingai_instance(seeded, 6, seed).instance
        assert inst.meta["scenario"] == f"{WAREHOUSE}-random-{seed}.scen"
        assert not inst.meta["shuffle"] and inst.name == f"{WAREHOUSE}-random-{seed}-a6"
        plain = import_movingai(
            vendored_map(WAREHOUSE), vendored_map(f"{WAREHOUSE}-random-{seed}.scen"), agents=6
        ).instance
        assert [r.path.tolist() for r in inst.robots] == [r.path.tolist() for r in plain.robots]
    # No scenario: N random pairs seeded with s.
    pairs = movingai_instance({"map": WAREHOUSE}, 6, 3).instance
    assert pairs.name == f"{WAREHOUSE}-pairs-a6-s3" and pairs.meta["scenario"] is None


def test_params_other_than_the_files_tag_the_instance_name():
    jobs = build_jobs(_spec(planners=["sequential"], params={"map": WAREHOUSE, "radius": "0.25"}))
    assert jobs[0].instance == f"{WAREHOUSE}-pairs-a8-s1+radius=0.25"
    assert {r["radius"] for r in jobs[0].source["document"]["robots"]} == {0.25}


def test_a_cycle_left_by_the_import_is_a_no_plan_row_not_an_error(tmp_path, capsys):
    out = tmp_path / "cycle.csv"
    spec = _spec(
        planners=["stsf-1"], robots=[50], params={"map": WAREHOUSE, "scen": SCEN_SEEDED,
                                                   "paths": "shortest"}
    )  # fmt: skip
    (row,) = run_sweep(spec, out, progress=False)
    assert "precedence cycle" in capsys.readouterr().err  # warned when the jobs were built
    assert row["status"] == "no_solution" and row["valid"] is False
    assert row["paths"] == "shortest" and row["instance"].endswith("-shortest")
    assert row["message"].startswith("the map import left a precedence cycle through a")


def test_file_instances_of_maps_record_map_and_paths(tmp_path):
    folder = tmp_path / "instances"
    folder.mkdir()
    movingai_instance({"map": "empty-16-16"}, 5, 1).instance.save(folder / "empty.json")
    rows = run_sweep(
        SweepSpec(planners=["sequential"], instances=folder, time_limit=10), None, progress=False
    )
    assert rows[0]["map"] == "empty-16-16.map" and rows[0]["paths"] == "congestion"
    assert rows[0]["family"] == "movingai" and rows[0]["valid"]


@pytest.mark.parametrize(
    "params, extra, fragment",
    [
        ({}, [], "--param map: the family movingai needs a map file"),
        ({"map": "no-such-map"}, [], "--param map: no-such-map: no such file"),
        (
            {"map": WAREHOUSE, "scen": "nope-{seed}.scen"},
            [],
            "--param scen: nope-1.scen: no such file",
        ),
        ({"map": WAREHOUSE, "colour": "red"}, [], "unknown parameter 'colour'"),
        ({"map": WAREHOUSE, "paths": "straight"}, [], "--param paths: 'straight': must be one of"),
        ({"map": WAREHOUSE, "radius": "big"}, [], "--param radius: expected a number"),
        ({"map": WAREHOUSE, "scen": SCEN_1}, ["--robots", "100000"], "fewer than the 100000 asked"),
        ({"map": WAREHOUSE}, ["--family", "movingai,paper"], "sweep it on its own"),
        (
            {"map": WAREHOUSE},
            ["--family", "paper"],
            "--family: map and scen are parameters of the family movingai",
        ),
    ],
)
def test_bad_map_sweeps_are_one_line_exit_2_and_write_nothing(
    tmp_path, capsys, params, extra, fragment
):
    out = tmp_path / "r.csv"
    argv = ["bench", "--planners", "sequential", "--time-limit", "5", "--no-progress"]
    argv += ["-o", str(out)]
    argv += extra if "--family" in extra else ["--family", "movingai", *extra]
    if "--robots" not in extra:
        argv += ["--robots", "4"]
    for key, value in params.items():
        argv += ["--param", f"{key}={value}"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert fragment in err and err.count("\n") == 1 and "Traceback" not in err
    assert not out.exists() and not out.with_suffix(".jsonl").exists()


def test_generate_points_map_users_to_the_import(capsys):
    assert main(["generate", "movingai", "-n", "3"]) == 2
    err = capsys.readouterr().err
    assert "stsf import movingai" in err and err.count("\n") == 1
    assert main(["generate", "paper", "-n", "2", "-o", "-"]) == 0


def test_the_demo_runs_its_map_and_takes_planners(tmp_path, capsys):
    """The demo's suite and its dense map run, the planners it is given, its table of ratios
    over the static bound (the numbers of its figure) and the figure itself."""
    from stsf.benchmarks.commands.demo import DEMO_MAP, TABLE_HEADER, _table

    def _demo_table(rows, planners):
        ra, rt = TABLE_HEADER.index("R_A / bound"), TABLE_HEADER.index("R_T / bound")
        return {
            (line[0] != "crossing", line[2]): (float(line[ra]), float(line[rt]))
            for line in _table(rows, planners)
        }

    out = tmp_path / "demo"
    argv = ["demo", "-o", str(out), "--robots", "4", "--seeds", "1", "--time-limit", "5"]
    assert main([*argv, "--planners", "sequential,stsf-1,cpsat", "--map-agents", "6"]) == 0
    printed = capsys.readouterr().out
    assert f"{DEMO_MAP} random-1 (congestion paths)" in printed
    rows = load_results(out / "results.csv")
    maps = [r for r in rows if r["family"] == "movingai"]
    assert {r["planner"] for r in maps} == {"sequential", "stsf-1", "cpsat"}
    (name,) = {r["instance"] for r in maps}  # one import, kept by every planner
    assert name.startswith(f"{DEMO_MAP}-random-1-a6") and all(r["paths"] for r in maps)
    assert {r["family"] for r in rows} == {"crossing", "movingai"} and all(r["valid"] for r in rows)
    assert "R_T / bound" in printed
    table = _demo_table(rows, ["sequential", "stsf-1", "cpsat"])
    for row in rows:  # one seed: the table's ratios are the run's
        ra, rt = table[(row["family"] == "movingai", row["planner"])]
        assert ra == pytest.approx(row["actuation_time"] / row["static_bound"], abs=1e-3)
        assert rt == pytest.approx(row["response_time"] / row["static_bound"], abs=1e-3)
        assert rt >= ra >= 1.0 - 1e-9  # the static bound bounds both
    assert (out / "report" / "bound-ratio.png").exists() and (
        out / "report" / "summary.md"
    ).exists()
    assert main([*argv, "--planners", "sequential,no-such"]) == 2
    assert "unknown planner 'no-such'" in capsys.readouterr().err


def test_the_bound_ratios_split_an_exact_planners_certificate_from_its_search():
    """R_C after the best plan (the proof) is apart from R_C before it; the proven bound of an
    optimal run is its certificate; medians over the valid runs only."""
    from stsf.benchmarks.plots.bounds import bound_ratios, time_to_best

    def row(planner, ra, rc, trace, status="optimal", lower=None, valid=True, seed=1):
        return {
            "instance": f"crossing-n4-s{seed}", "family": "crossing", "n_robots": 4,
            "seed": seed, "planner": planner, "options": {}, "status": status,
            "valid": valid, "computation_time": rc, "actuation_time": ra,
            "response_time": ra + rc, "lower_bound": lower, "static_bound": 10.0, "trace": trace,
        }  # fmt: skip

    exact = row("cpsat", 12.0, 5.0, [[0.5, 13.0], [1.0, 12.0]], lower=12.0)
    assert time_to_best(exact) == 1.0
    heuristic = row("stsf-1", 13.0, 0.2, [], status="feasible")
    broken = row("stsf-1", 99.0, 0.2, [], valid=False, seed=2)
    ratios = {b.label: b for b in bound_ratios([exact, heuristic, broken])}
    cpsat, stsf1 = ratios["cpsat"], ratios["stsf-1"]
    assert (cpsat.actuation, cpsat.to_best, cpsat.after_best) == pytest.approx((1.2, 0.1, 0.4))
    assert cpsat.certificate == pytest.approx(1.2) and cpsat.optimal == 1
    assert stsf1.actuation == pytest.approx(1.3) and stsf1.after_best == pytest.approx(0.0)
    assert stsf1.certificate is None and stsf1.optimal == 0


def test_map_instance_documents_round_trip():
    inst = movingai_instance({"map": WAREHOUSE, "scen": SCEN_1}, 4, 1).instance
    data = inst.to_dict()
    again = Instance.from_dict(json.loads(json.dumps(data)))
    assert again.to_dict() == data  # robots, paths, obstacles, grid, meta: the whole instance
    for mine, theirs in zip(inst.robots, again.robots, strict=True):
        assert np.array_equal(mine.path, theirs.path) and mine.radius == theirs.radius
    assert all(o.equals(p) for o, p in zip(inst.obstacles, again.obstacles, strict=True))

"""`stsf bench-robust`: how plans survive delays (issue 28), per delay policy.

Suites: `maps` (every row of a reference table such as LaCAM3's `lacam3-shared-maps.csv`: map,
scenario, N; imported with the default congestion paths), `shows` (the show family's four
transitions of `make bench-shows` at 100 and 1,000 drones, seed 1) and `lacam3` (LaCAM3's own
plans, `stsf import mapf-plan`'s execution of each). The maps and shows are planned by
`stsf-lns` (defaults; planning is not simulated time); instances and plans are kept in
--plans so that a rerun goes on where it stopped. Per plan, delay rate (the share of robots
held: max(1, round(rate x N)) robots drawn per seed, each held once at a uniform arc for a
uniform --hold seconds) and seed, every policy executes the same holds; each executed plan is
verified (on plans of --large robots or more only the first --verify-large seeds), and one row
per run goes to the CSV (resumable: runs already there are kept).
"""

from __future__ import annotations

import argparse
import csv
import subprocess
import sys
import time
from pathlib import Path

from ..argtypes import name_list, positive_int
from ..errors import UsageError
from .common import parser_for

SHOW_TRANSITIONS = (
    {"from": "grid", "to": "sphere"},
    {"from": "sphere", "to": "text"},
    {"from": "random", "to": "torus"},
    {"history": "grid,sphere", "from": "text", "to": "grid", "assignment": "fixed"},
)
QUICK = {"maps": 1, "shows": 1, "lacam3": 1}


def add_command(sub) -> None:
    p = parser_for(sub, "bench-robust")
    p.add_argument(
        "--suite",
        type=name_list,
        default="maps,shows,lacam3",
        help="maps, shows, lacam3 (default all)",
    )
    p.add_argument(
        "--maps",
        default="../shared/maps",
        metavar="DIR",
        help="MovingAI maps and scenarios (default ../shared/maps)",
    )
    p.add_argument(
        "--reference",
        default="../shared/peers/lacam3-shared-maps.csv",
        metavar="CSV",
        help="rows map,scen,agents of the maps suite",
    )
    p.add_argument(
        "--lacam-plans",
        default="../shared/peers/lacam3-plans",
        metavar="DIR",
        help="LaCAM3 result files <scen>-n<N>.txt",
    )
    p.add_argument("--rates", default="0.01,0.05,0.2", help="shares of robots held")
    p.add_argument("--seeds", type=positive_int, default=10, help="seeds per rate (1..S)")
    p.add_argument("--hold", default="1:10", metavar="LO:HI", help="hold seconds (1:10)")
    p.add_argument("--policies", type=name_list, default="clock,dependencies,reorder")
    p.add_argument(
        "--plans",
        default="../robust-plans",
        metavar="DIR",
        help="instances and plans, written once and reused",
    )
    p.add_argument(
        "--large",
        type=positive_int,
        default=1000,
        help="robots from which only the first --verify-large seeds are verified",
    )
    p.add_argument("--verify-large", type=int, default=2, metavar="K")
    p.add_argument(
        "--quick",
        action="store_true",
        help="smoke test: the first instance of each suite, rate 0.05, 2 seeds",
    )
    p.add_argument("-o", "--output", default="benchmarks/results/robust.csv", metavar="CSV")
    p.set_defaults(func=run_bench_robust)


def run_bench_robust(args: argparse.Namespace) -> int:
    from ..plots.report import ROBUSTNESS_COLUMNS

    rates = [float(x) for x in name_list(args.rates)]
    lo, _, hi = args.hold.partition(":")
    try:
        hold = (float(lo), float(hi or lo))
    except ValueError:
        raise UsageError(
            f"bench-robust: --hold: expected LO:HI seconds, got {args.hold!r}"
        ) from None
    seeds = list(range(1, args.seeds + 1))
    if args.quick:
        rates, seeds = [0.05], [1, 2]
    unknown = set(args.policies) - {"clock", "dependencies", "reorder"}
    if unknown:
        raise UsageError(f"bench-robust: --policies: unknown {sorted(unknown)}")
    args.commit = _commit()  # of the code that runs, read once
    out = Path(args.output)
    done = _done_runs(out)
    plans = Path(args.plans)
    plans.mkdir(parents=True, exist_ok=True)
    with out.open("a", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=ROBUSTNESS_COLUMNS)
        if not done:
            writer.writeheader()
        for suite in args.suite:
            jobs = _jobs(suite, args)
            for job in jobs[: QUICK[suite]] if args.quick else jobs:
                _bench_plan(job, plans, rates, seeds, hold, args, done, writer, handle)
    print(f"results in {out}", file=sys.stderr)
    return 0


def _done_runs(out: Path) -> set[tuple[str, str, str, str]]:
    if not out.exists() or out.stat().st_size == 0:
        return set()
    with out.open() as handle:
        return {(r["instance"], r["rate"], r["seed"], r["policy"]) for r in csv.DictReader(handle)}


def _jobs(suite: str, args: argparse.Namespace) -> list[dict]:
    """(suite, key, how to build the instance and its plan) of every plan of a suite."""
    maps = Path(args.maps)
    if suite == "maps":
        with Path(args.reference).open() as handle:
            rows = list(csv.DictReader(handle))
        return [
            {
                "suite": suite,
                "key": f"{Path(r['scen']).stem}-a{r['agents']}",
                "map": str(maps / r["map"]),
                "scen": str(maps / r["scen"]),
                "n": int(r["agents"]),
            }
            for r in rows
        ]
    if suite == "shows":
        return [
            {
                "suite": suite,
                "key": "show-" + "-".join(f"{k}={v}" for k, v in t.items()) + f"-n{n}",
                "params": t,
                "n": n,
            }
            for n in (100, 1000)
            for t in SHOW_TRANSITIONS
        ]
    if suite == "lacam3":
        jobs = []
        for plan in sorted(Path(args.lacam_plans).glob("*.txt")):
            header = dict(
                line.split("=", 1) for line in plan.read_text().splitlines()[:8] if "=" in line
            )
            stem, _, n = plan.stem.rpartition("-n")
            jobs.append(
                {
                    "suite": suite,
                    "key": f"lacam3-{plan.stem}",
                    "plan": str(plan),
                    "map": str(maps / header.get("map_file", "")),
                    "scen": str(maps / f"{stem}.scen"),
                    "n": int(n),
                }
            )
        return jobs
    raise UsageError(f"bench-robust: --suite: unknown suite {suite!r} (maps, shows, lacam3)")


def _plan_of(job: dict, plans: Path):
    """(instance, solution, planner) of a job, planned once and kept in `plans`."""
    from ...planners.base import Solution
    from ...planners.instance import Instance

    inst_file, plan_file = plans / f"{job['key']}.json", plans / f"{job['key']}.plan.json"
    if inst_file.exists() and plan_file.exists():
        return Instance.load(inst_file), Solution.load(plan_file)
    instance, solution = _make_plan(job)
    instance.save(inst_file)
    solution.save(plan_file)
    return instance, solution


def _make_plan(job: dict):
    """The job's plan, verified: LaCAM3's executed, or stsf-lns's through the run service."""
    from ...planners.registry import build_planner
    from ...planners.run import run_and_verify
    from ...planners.verify import verify

    if job["suite"] == "lacam3":
        from ..instances.mapfplan import execute_plan, executed_result, import_mapf_plan

        imported = import_mapf_plan(job["map"], job["plan"], job["scen"])
        executed = execute_plan(imported)
        if not executed.ok:
            raise UsageError(f"bench-robust: {job['plan']}: {executed.reason}")
        instance = imported.instance
        solution = executed_result(executed).to_solution(instance, "lacam3")
        valid = verify(instance, solution).valid
    else:
        if job["suite"] == "maps":
            from ..instances.mapimport import import_movingai

            instance = import_movingai(job["map"], job["scen"], agents=job["n"]).instance
        else:
            from ..instances.generate import generate

            instance = generate("show", job["n"], 1, **job["params"])
        record = run_and_verify(build_planner("stsf-lns"), instance)
        solution, valid = record.solution(), record.valid
    if not valid:
        raise UsageError(f"bench-robust: {job['key']}: the plan fails verification")
    return instance, solution


def _bench_plan(job, plans, rates, seeds, hold, args, done, writer, handle) -> None:
    from ...execution.dependencies import graph_of, read_passings
    from ...execution.executor import Executor
    from ...execution.simulate import LegsNotSimulated, refuse_legs

    wanted = [(rate, seed, policy) for rate in rates for seed in seeds for policy in args.policies]
    instance, solution = _plan_of(job, plans)
    todo = [w for w in wanted if (instance.name, str(w[0]), str(w[1]), w[2]) not in done]
    if not todo:
        return
    from ..plots.animate import load_plan

    trajectories = load_plan(instance, solution)
    began = time.perf_counter()
    passings = read_passings(instance, trajectories)
    try:
        refuse_legs(passings.instance)
    except LegsNotSimulated as exc:  # no rows rather than wrong ones
        print(f"{job['suite']} {instance.name}: not simulated: {exc}", file=sys.stderr)
        return
    graph = graph_of(passings)
    graph_seconds = time.perf_counter() - began
    executors = {"dependencies": Executor(graph, passings.instance)}
    if "reorder" in args.policies:
        executors["reorder"] = Executor.reordering(graph_of(passings, reduce=False), passings)
    common = {
        "suite": job["suite"],
        "instance": instance.name,
        "n_robots": instance.n,
        "planner": solution.planner,
        "planned_ra": solution.actuation_time,
        "static_bound": passings.instance.static_bound(),
        "graph_seconds": graph_seconds,
        "dependencies": graph.n_dependencies,
        "git_commit": args.commit,
    }
    for rate, seed, policy in todo:
        row = _run(instance, trajectories, passings, executors, rate, seed, policy, hold, args)
        writer.writerow({**common, **row})
        handle.flush()
    print(f"{job['suite']} {instance.name}: {len(todo)} runs", file=sys.stderr, flush=True)


def _run(instance, trajectories, passings, executors, rate, seed, policy, hold, args) -> dict:
    from ...execution.delays import check_holds, hold_bound, random_holds
    from ...execution.simulate import simulate
    from ...planners.verify import verify

    followed = passings.instance
    count = max(1, round(rate * instance.n)) if rate > 0 else 0  # rate 0: the plan as it is
    holds = random_holds(followed, 0.0, hold[0], hold[1], seed=seed, count=count)
    execution = simulate(
        instance,
        trajectories,
        holds,
        policy,
        passings=passings,
        executor=executors.get(policy),
    )
    row = {
        "rate": rate,
        "seed": seed,
        "policy": policy,
        "held": len(holds),
        "delay_sum": sum(h.duration for h in holds),
        "delay_bound": hold_bound(followed, holds),
        "executed_ra": execution.actuation_time,
        "simulation_seconds": execution.stats["simulation_seconds"],
        "switched": execution.stats.get("switched_groups", ""),
    }
    if instance.n < args.large or seed <= args.verify_large:
        report = verify(instance, execution.trajectories)
        errors = check_holds(followed, execution.trajectories, execution.delays)
        separation = report.min_separation
        row.update(
            verified=report.valid and not errors,
            collision=bool(report.collisions) or (separation is not None and separation < 1 - 1e-6),
            min_separation=separation,
        )
    return row


def _commit() -> str:
    done = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    return done.stdout.strip()

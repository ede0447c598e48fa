"""`stsf bench-rt` / `make bench-rt`: how much R_T the `rt` stopping rule gives away.

Oracle regret (issue 9). A planner run with `stop=limit` to a long time limit records its
anytime trace [[wall seconds, best R_A], ...]; had it been stopped at the best moment, its
response time would have been

    oracle R_T = min( min over the trace of (wall + R_A),  R_C + R_A of the final plan ).

The regret of the same planner run with `stop=rt` on the same instance is
R_T(rt) / oracle R_T - 1: 0 means the rule stopped at the best moment the long run shows, 0.03
that it responded 3 % later than that. The oracle comes from another run, so timing noise can
make a regret slightly negative. A `stop=rt` run without a valid plan, against a long run with
one, has regret infinity.

The command runs each planner (default stsf-n, stsf-lns, cpsat) twice on every instance of a
suite, once with `stop=rt` and once with `stop=limit`, both with the same time limit (default
120 s: the long limit of the oracle, and a safety cap for the rt runs), through `run_sweep`
into one results file (resumable like `stsf bench`), then prints the regret per planner and
R_T per planner. `stsf report` on the same file shows the regret too. Planners without a
stopping rule (stsf-1, sequential) run once, as references.

Default suite, seeds 1-3: paper 30 and 120 robots, crossing 20 and 40, corridor 30 and 120, and
the vendored MovingAI map warehouse-10-20-10-2-1 at 50 agents with its scenarios
random-1..3 (`--param scen=warehouse-10-20-10-2-1-random-{seed}.scen`). `--family/--robots/--param`
replace the suite, e.g. `stsf bench-rt --family paper --robots 20 --seeds 1 --time-limit 10`.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stsf.benchmarks.argtypes import (
    key_value,
    name_list,
    positive_float,
    positive_int,
    positive_ints,
)
from stsf.benchmarks.errors import UsageError
from stsf.benchmarks.results import canonical_json
from stsf.benchmarks.table import format_table

DEFAULT_PLANNERS = ("stsf-n", "stsf-lns", "cpsat")
DEFAULT_TIME_LIMIT = 120.0
DEFAULT_SEEDS = 3
DEFAULT_OUTPUT = "bench-out/rt.csv"
WAREHOUSE = "warehouse-10-20-10-2-1"
# (family, robot counts, generator / map parameters)
DEFAULT_SUITE: tuple[tuple[str, tuple[int, ...], dict[str, str]], ...] = (
    ("paper", (30, 120), {}),
    ("crossing", (20, 40), {}),
    ("corridor", (30, 120), {}),
    ("movingai", (50,), {"map": WAREHOUSE, "scen": WAREHOUSE + "-random-{seed}.scen"}),
)


# ----------------------------------------------------------------------------- the metric


def oracle_response_time(row: Mapping[str, Any]) -> float | None:
    """min over the row's anytime trace of (wall + R_A), the final (R_C, R_A) included; None
    unless the row holds a valid plan."""
    if not row.get("valid"):
        return None
    candidates = []
    rc, ra = row.get("computation_time"), row.get("actuation_time")
    if _finite(rc) and _finite(ra):
        candidates.append(float(rc) + float(ra))
    for point in row.get("trace") or []:
        if isinstance(point, list | tuple) and len(point) == 2 and all(map(_finite, point)):
            candidates.append(float(point[0]) + float(point[1]))
    return min(candidates) if candidates else None


def _finite(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


@dataclass(frozen=True)
class Regret:
    """One instance: the stop=rt run of a series against the same series' stop=limit run."""

    series: str  # planner, plus its options other than stop
    instance: str
    family: str
    n_robots: int | None
    response_time: float | None  # R_T of the rt run (None: no valid plan)
    oracle: float  # oracle R_T of the limit run
    regret: float  # response_time / oracle - 1 (inf without a valid rt plan)


def _series(row: Mapping[str, Any]) -> str:
    options = {k: v for k, v in (row.get("options") or {}).items() if k != "stop"}
    if not options:
        return str(row["planner"])
    inner = ", ".join(f"{k}={canonical_json(v)}" for k, v in sorted(options.items()))
    return f"{row['planner']} ({inner})"


def regrets(rows: Sequence[Mapping[str, Any]]) -> list[Regret]:
    """Every (series, instance) with both a stop=rt run and a valid stop=limit run.

    The stopping rule of a row is its `stop` option, else its planner's default (stsf-lns: rt).
    Where one series has several runs of a rule on an instance, the one with the longest time
    limit counts (the last one in the rows among equals).
    """
    from stsf.benchmarks.results import row_stop

    runs: dict[tuple[str, str, str], Mapping[str, Any]] = {}
    for row in rows:
        stop = row_stop(row)
        if stop not in ("rt", "limit"):
            continue
        key = (_series(row), str(row["instance"]), stop)
        earlier = runs.get(key)
        if earlier is None or (row.get("time_limit") or 0) >= (earlier.get("time_limit") or 0):
            runs[key] = row
    out = []
    for (series, instance, stop), rt_row in runs.items():
        if stop != "rt":
            continue
        long_row = runs.get((series, instance, "limit"))
        oracle = oracle_response_time(long_row) if long_row is not None else None
        if oracle is None or oracle <= 0:
            continue
        rt_value = rt_row.get("response_time") if rt_row.get("valid") else None
        regret = float(rt_value) / oracle - 1.0 if _finite(rt_value) else math.inf
        out.append(
            Regret(
                series=series,
                instance=instance,
                family=str(rt_row.get("family") or ""),
                n_robots=rt_row.get("n_robots"),
                response_time=float(rt_value) if _finite(rt_value) else None,
                oracle=oracle,
                regret=regret,
            )
        )
    return sorted(out, key=lambda r: (r.series, r.family, r.n_robots or 0, r.instance))


def regret_summary(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Per series: median and max regret over its instances, their count, and how many of the
    rt runs had no valid plan (their regret is infinity)."""
    by_series: dict[str, list[Regret]] = defaultdict(list)
    for item in regrets(rows):
        by_series[item.series].append(item)
    return [
        {
            "series": series,
            "median": statistics.median(r.regret for r in items),
            "max": max(r.regret for r in items),
            "instances": len(items),
            "failed": sum(1 for r in items if r.response_time is None),
        }
        for series, items in by_series.items()
    ]


def regret_table(rows: Sequence[Mapping[str, Any]], markdown: bool = False) -> str:
    """The regret per series as a table ("" when no series has both kinds of runs)."""
    summary = regret_summary(rows)
    if not summary:
        return ""
    body = [
        [
            s["series"],
            _percent(s["median"]),
            _percent(s["max"]),
            s["instances"],
            s["failed"],
        ]
        for s in summary
    ]
    header = ["planner", "median regret", "max regret", "instances", "rt without plan"]
    return format_table(header, body, markdown=markdown)


def _percent(value: float) -> str:
    if math.isinf(value):
        return "inf"
    return f"{100 * value:.2f} %" if abs(value) >= 5e-5 else "0.00 %"


REGRET_NOTE = (
    "Regret of stop=rt = R_T(stop=rt) / oracle R_T - 1, against the same planner's stop=limit "
    "run on the same instance; oracle R_T = min over that run's anytime trace of "
    "(wall time + R_A), its final R_C + R_A included."
)


# ----------------------------------------------------------------------------- the command


def add_command(sub) -> None:
    p = sub.add_parser(
        "bench-rt",
        help="oracle regret of the rt stopping rule: each planner with stop=rt and stop=limit",
        description=__doc__.split("\n\n", 1)[0],
    )
    p.add_argument(
        "--planners",
        type=name_list,
        default=",".join(DEFAULT_PLANNERS),
        metavar="A,B,...",
        help=f"planners (default {','.join(DEFAULT_PLANNERS)})",
    )
    p.add_argument(
        "--family",
        type=name_list,
        metavar="F",
        help="replace the default suite (paper 30,120; crossing 20,40; corridor 30,120; "
        f"{WAREHOUSE} 50 agents) by this family (with --robots, --param as in stsf bench)",
    )
    p.add_argument("--robots", type=positive_ints, metavar="N,M,...", help="with --family")
    p.add_argument(
        "--param", type=key_value, action="append", metavar="KEY=VALUE", help="with --family"
    )
    p.add_argument(
        "--seeds", type=positive_int, default=DEFAULT_SEEDS, metavar="K", help="seeds 1..K (3)"
    )
    p.add_argument(
        "--time-limit",
        type=positive_float,
        default=DEFAULT_TIME_LIMIT,
        metavar="S",
        help="of the stop=limit runs, and the cap of the stop=rt runs (default 120)",
    )
    p.add_argument("--jobs", type=positive_int, metavar="J", help="parallel jobs (cores)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "-o",
        "--output",
        default=DEFAULT_OUTPUT,
        metavar="RESULTS.csv",
        help=f"CSV, JSONL next to it (default {DEFAULT_OUTPUT}); re-running resumes",
    )
    p.set_defaults(func=run_bench_rt)


def suite_specs(args: argparse.Namespace) -> list[Any]:
    """One SweepSpec per (suite entry, rule): stop=rt and stop=limit."""
    from .sweep import SweepSpec

    if args.family is None:
        if args.robots is not None or args.param:
            raise UsageError("bench-rt: --robots and --param go with --family")
        suite = [(f, list(n), dict(p)) for f, n, p in DEFAULT_SUITE]
    else:
        if args.robots is None:
            raise UsageError("bench-rt: --family needs --robots")
        suite = [(family, list(args.robots), dict(args.param or [])) for family in args.family]
    return [
        SweepSpec(
            planners=args.planners,
            families=[family],
            robots=robots,
            seeds=args.seeds,
            time_limit=args.time_limit,
            params=params,
            stop=stop,
        )
        for family, robots, params in suite
        for stop in ("rt", "limit")
    ]


def response_time_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """Per (family, robots, planner, rule): runs, valid plans, median R_C, R_A and R_T of the
    valid runs, and for stop=limit runs the median oracle R_T."""
    from stsf.benchmarks.results import row_stop

    cells: dict[tuple[str, int, str, str], list[Mapping[str, Any]]] = defaultdict(list)
    for row in rows:
        key = (str(row["family"] or ""), int(row["n_robots"] or 0), _series(row))
        cells[(*key, row_stop(row) or "")].append(row)
    body = []
    for (family, n, series, stop), mine in sorted(cells.items()):
        valid = [r for r in mine if r["valid"]]

        def med(values: list[Any], digits: int) -> str:
            numbers = [float(v) for v in values if _finite(v)]
            return f"{statistics.median(numbers):.{digits}f}" if numbers else ""

        oracle = [oracle_response_time(r) for r in valid] if stop == "limit" else []
        body.append(
            [
                family,
                n,
                series,
                stop or "-",
                f"{len(valid)}/{len(mine)}",
                med([r["computation_time"] for r in valid], 3),
                med([r["actuation_time"] for r in valid], 2),
                med([r["response_time"] for r in valid], 2),
                med(oracle, 2),
            ]
        )
    header = ["family", "robots", "planner", "stop", "valid", "R_C [s]", "R_A [s]", "R_T [s]"]
    return format_table([*header, "oracle R_T [s]"], body)


def run_bench_rt(args: argparse.Namespace) -> int:
    from .sweep import build_jobs, run_sweep

    specs = suite_specs(args)
    jobs = [job for spec in specs for job in build_jobs(spec)]
    print(
        f"stsf bench-rt: {len(jobs)} runs (planners {', '.join(args.planners)}, stop=rt and "
        f"stop=limit, time limit {args.time_limit:g} s, seeds 1-{args.seeds}) -> {args.output}",
        file=sys.stderr,
        flush=True,
    )
    try:
        rows = run_sweep(jobs, Path(args.output), jobs=args.jobs, progress=not args.no_progress)
    except KeyboardInterrupt:
        print(
            f"stsf: bench-rt: interrupted; finished rows are in {args.output}, run the same "
            "command again to resume",
            file=sys.stderr,
        )
        raise
    print(response_time_table(rows))
    print()
    table = regret_table(rows)
    if table:
        print(REGRET_NOTE)
        print(table)
    else:
        print("no planner has both a stop=rt run and a valid stop=limit run: no regret")
    return 0

"""`stsf bench-rt` / `make bench-rt`: how much R_T the `rt` stopping rule gives away (the oracle
regret, `stsf.benchmarks.regret`).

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
from pathlib import Path
from typing import Any

from ..argtypes import (
    key_value,
    name_list,
    positive_float,
    positive_int,
    positive_ints,
)
from ..errors import UsageError
from ..regret import REGRET_NOTE, oracle_response_time, regret_table
from ..result_rows import row_stop, series_labels
from ..table import format_table
from .common import add_dry_run, parser_for, print_sweep_dry_run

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


# ----------------------------------------------------------------------------- the command


def add_command(sub) -> None:
    p = parser_for(
        sub,
        "bench-rt",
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
    add_dry_run(p)
    p.set_defaults(func=run_bench_rt)


def suite_specs(args: argparse.Namespace) -> list[Any]:
    """One SweepSpec per (suite entry, rule): stop=rt and stop=limit."""
    from ..harness.sweep import SweepSpec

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
    cells: dict[tuple[str, int, str, str], list[Mapping[str, Any]]] = defaultdict(list)
    for row, series in zip(rows, series_labels(rows, with_stop=False), strict=True):
        key = (str(row["family"] or ""), int(row["n_robots"] or 0), series)
        cells[(*key, row_stop(row) or "")].append(row)
    body = []
    for (family, n, series, stop), mine in sorted(cells.items()):
        valid = [r for r in mine if r["valid"]]

        def med(values: list[Any], digits: int) -> str:
            numbers = [float(v) for v in values if v is not None and math.isfinite(v)]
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
    from ..harness.sweep import build_jobs, run_sweep

    specs = suite_specs(args)
    jobs = [job for spec in specs for job in build_jobs(spec)]
    if args.dry_run:
        print_sweep_dry_run(jobs, args.output, args.jobs)
        return 0
    print(
        f"stsf bench-rt: {len(jobs)} runs (planners {', '.join(args.planners)}, stop=rt and "
        f"stop=limit, time limit {args.time_limit:g} s, seeds 1-{args.seeds}) -> {args.output}",
        file=sys.stderr,
        flush=True,
    )
    try:
        rows = run_sweep(jobs, Path(args.output), workers=args.jobs, progress=not args.no_progress)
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

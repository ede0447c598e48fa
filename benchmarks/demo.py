"""`stsf demo` (what `make demo` runs): the toolkit's main job on an embedded default suite.

`paper` instances at 10, 20 and 40 robots, seeds 1-3, solved by `sequential`, `stsf-1`,
`stsf-n`, `cpsat` and `milp` (exact ones with a short time limit, warm-started by STSF), every
plan verified; prints the comparison and writes results and figures to ./stsf-demo/. A second
run reuses the finished rows (delete the folder to start over).
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from stsf.benchmarks.harness.sweep import SweepSpec, run_sweep
from stsf.benchmarks.plots.report import write_report
from stsf.planners.registry import get_spec

from .argtypes import positive_float, positive_int, positive_ints
from .table import format_table

DEMO_PLANNERS = ("sequential", "stsf-1", "stsf-n", "cpsat", "milp")


def add_command(sub) -> None:
    p = sub.add_parser("demo", help="the default job: compare every planner on a small suite")
    p.add_argument("-o", "--output", default="stsf-demo", help="output folder (default stsf-demo)")
    p.add_argument(
        "--robots", type=positive_ints, default="10,20,40", help="robot counts (default 10,20,40)"
    )
    p.add_argument("--seeds", type=positive_int, default=3, help="seeds 1..K (default 3)")
    p.add_argument(
        "--time-limit", type=positive_float, default=10.0, help="per run, s (default 10)"
    )
    p.add_argument("--jobs", type=positive_int, default=None, help="parallel jobs (default: cores)")
    p.set_defaults(func=run_demo)


def run_demo(args: argparse.Namespace) -> int:
    out = Path(args.output)
    planners = [p for p in DEMO_PLANNERS if get_spec(p).is_installed()]
    skipped = [p for p in DEMO_PLANNERS if p not in planners]
    robots = args.robots
    print(
        f"stsf demo: paper family, {robots} robots, seeds 1-{args.seeds}, planners "
        f"{', '.join(planners)}; exact ones limited to {args.time_limit:g} s"
        + (f" (not installed: {', '.join(skipped)})" if skipped else ""),
        flush=True,
    )
    spec = SweepSpec(
        planners=planners,
        families=("paper",),
        robots=robots,
        seeds=args.seeds,
        time_limit=args.time_limit,
    )
    rows = run_sweep(spec, out / "results.csv", jobs=args.jobs)
    print()
    print(
        format_table(
            ["robots", "planner", "valid", "R_C [s]", "R_A [s]", "R_T [s]", "R_A / static lb"],
            _table(rows, robots, planners),
        )
    )
    figures = write_report(rows, out / "report")
    print(
        f"\nresults: {out / 'results.csv'}; figures and summary.md: {out / 'report'} "
        f"({len(figures)} files)"
    )
    return 0 if all(r["valid"] for r in rows) else 1


def _table(rows, robots, planners) -> list[list]:
    table = []
    for n in robots:
        for planner in planners:
            mine = [r for r in rows if r["n_robots"] == n and r["planner"] == planner]
            ok = [r for r in mine if r["valid"]]

            def med(key: str, digits: int, chosen=ok) -> str:
                values = [r[key] for r in chosen if r[key] is not None]
                return f"{statistics.median(values):.{digits}f}" if values else ""

            ratio = [r["actuation_time"] / r["static_lb"] for r in ok]
            table.append(
                [
                    n,
                    planner,
                    f"{len(ok)}/{len(mine)}",
                    med("computation_time", 3),
                    med("actuation_time", 1),
                    med("response_time", 1),
                    f"{statistics.median(ratio):.3f}" if ratio else "",
                ]
            )
    return table

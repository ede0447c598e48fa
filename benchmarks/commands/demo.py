"""`stsf demo` (what `make demo` runs): planners compared where they differ.

The `crossing` family (robots from a ring through the middle: every pair meets) at 10 and 20
robots, seeds 1-2, and a dense vendored MovingAI map (`room-32-32-4`, scenario `random-1`,
first 40 agents, congestion-aware paths that every planner keeps), solved by `sequential`, `stsf-1`, `stsf-n`,
`stsf-lns`, `cpsat` and `milp` (the exact ones and stsf-lns with a short time limit,
warm-started by STSF), every plan verified. On these the plans differ in R_A (stsf-1's order
against the evolution's and the exact optimum) and far more in R_T (what a proof costs). The
printed table and the figure `report/bound-ratio` show every planner's R_A and R_T over the
instance's static bound (a lower bound of both: 1.0 is the ideal), the figure on a log axis,
with the exact planners' certificate (the R_C after their best plan, and their proven bound)
apart; the usual report is written beside it. `--planners` replaces the list (plugins too). A
second run reuses the finished rows (delete the folder to start over).
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from ...planners.registry import get_spec
from ..argtypes import name_list, positive_float, positive_int, positive_ints
from ..harness.sweep import SweepSpec, build_jobs, run_sweep
from ..instances.families import MAP_FAMILY
from ..plots.bounds import FIGURE_FILE, bound_ratio_figure
from ..plots.report import write_report
from ..table import format_table
from .common import parser_for

DEMO_PLANNERS = ("sequential", "stsf-1", "stsf-n", "stsf-lns", "cpsat", "milp")
DEMO_FAMILY = "crossing"
DEMO_MAP = "room-32-32-4"
DEMO_SCENARIO = 1  # random-1
DEMO_AGENTS = 40
DEMO_PATHS = "congestion"  # the import's default path mode


def add_command(sub) -> None:
    p = parser_for(sub, "demo")
    p.add_argument("-o", "--output", default="stsf-demo", help="output folder (default stsf-demo)")
    p.add_argument(
        "--family",
        default=DEMO_FAMILY,
        help=f"generated family of the suite (default {DEMO_FAMILY})",
    )
    p.add_argument(
        "--robots", type=positive_ints, default="10,20", help="robot counts (default 10,20)"
    )
    p.add_argument("--seeds", type=positive_int, default=2, help="seeds 1..K (default 2)")
    p.add_argument("--time-limit", type=positive_float, default=5.0, help="per run, s (default 5)")
    p.add_argument(
        "--planners",
        type=name_list,
        default=None,
        metavar="A,B,...",
        help=f"planners, plugins included (default {','.join(DEMO_PLANNERS)}, those installed)",
    )
    p.add_argument(
        "--map-agents",
        type=_agents,
        default=DEMO_AGENTS,
        metavar="N",
        help=f"agents of the {DEMO_MAP} run (default {DEMO_AGENTS}; 0: no map run)",
    )
    p.add_argument("--jobs", type=positive_int, default=None, help="parallel jobs (default: cores)")
    p.add_argument(
        "--show",
        metavar="STORYBOARD",
        help="also plan this drone show with stsf-lns into OUTPUT/show.zip and OUTPUT/show.json "
        "(`make demo`: examples/show/storyboard.toml)",
    )
    p.set_defaults(func=run_demo)


def _agents(text: str) -> int:
    return 0 if text.strip() == "0" else positive_int(text)


def map_spec(planners, agents: int, time_limit: float, paths: str = DEMO_PATHS) -> SweepSpec:
    """The demo's map run: the vendored room map, scenario random-1, its first N agents,
    paths in mode `paths`, kept by every planner."""
    return SweepSpec(
        planners=planners,
        families=(MAP_FAMILY,),
        robots=(agents,),
        seeds=(DEMO_SCENARIO,),
        time_limit=time_limit,
        params={
            "map": DEMO_MAP,
            "scen": f"{DEMO_MAP}-random-{{seed}}.scen",
            "paths": paths,
            "fixed_paths": True,  # every planner on the same paths: the static bound holds
        },
    )


def run_demo(args: argparse.Namespace) -> int:
    out = Path(args.output)
    if args.planners is None:
        planners = [p for p in DEMO_PLANNERS if get_spec(p).is_installed()]
        skipped = [p for p in DEMO_PLANNERS if p not in planners]
    else:  # asked for by name: an unknown or missing one is a usage error (in build_jobs)
        planners, skipped = list(dict.fromkeys(args.planners)), []
    map_run = f"; {DEMO_MAP} random-{DEMO_SCENARIO}, {args.map_agents} agents, {DEMO_PATHS} paths"
    print(
        f"stsf demo: {args.family} family, {args.robots} robots, seeds 1-{args.seeds}"
        + (map_run if args.map_agents else "")
        + f"; planners {', '.join(planners)}; anytime and exact ones limited to "
        f"{args.time_limit:g} s" + (f" (not installed: {', '.join(skipped)})" if skipped else ""),
        flush=True,
    )
    spec = SweepSpec(
        planners=planners,
        families=(args.family,),
        robots=args.robots,
        seeds=args.seeds,
        time_limit=args.time_limit,
    )
    jobs = build_jobs(spec)
    if args.map_agents:
        jobs += build_jobs(map_spec(planners, args.map_agents, args.time_limit))
    rows = run_sweep(jobs, out / "results.csv", workers=args.jobs)
    print()
    print(format_table(TABLE_HEADER, _table(rows, planners)))
    print(BOUND_NOTE)
    figures = write_report(rows, out / "report")
    figures += _write_bound_figure(rows, out / "report")
    print(
        f"\nresults: {out / 'results.csv'}; figures ({FIGURE_FILE} first) and summary.md: "
        f"{out / 'report'} ({len(figures)} files)"
    )
    status = 0 if all(r["valid"] for r in rows) else 1
    if args.show:
        from .show import run_show
        from .solve import solve_planner

        print(f"\nthe drone show of {args.show}:")
        shown = run_show(
            args.show, solve_planner("stsf-lns", {}), out / "show.zip", timeline=str(out / "show")
        )
        status = max(status, shown)
    return status


TABLE_HEADER = [
    "suite",
    "robots",
    "planner",
    "valid",
    "R_C [s]",
    "R_A [s]",
    "R_T [s]",
    "R_A / bound",
    "R_T / bound",
    "proven",
]
BOUND_NOTE = (
    "bound: the static bound (the slowest robot alone), a lower bound of R_A and R_T; "
    "proven: runs whose plan is proven optimal (medians over the seeds)"
)


def _write_bound_figure(rows, folder: Path) -> list[Path]:
    """report/bound-ratio.png and .svg (benchmarks/plots/bounds.py); none without a valid run."""
    try:
        fig = bound_ratio_figure(rows)
    except ValueError:
        return []
    paths = [folder / f"{FIGURE_FILE}.{fmt}" for fmt in ("png", "svg")]
    for path in paths:
        fig.savefig(
            path,
            dpi=130,
            bbox_inches="tight",
            metadata={"Date": None} if path.suffix == ".svg" else None,
        )
    return paths


def _suite(row) -> str:
    """The family, or the map, the scenario and the path mode of a map instance."""
    if row["family"] == MAP_FAMILY:
        scenario = Path(str(row["scenario"] or "")).stem.removeprefix(DEMO_MAP).strip("-")
        return f"{Path(str(row['map'])).stem} {scenario} ({row['paths']} paths)".replace("  ", " ")
    return str(row["family"])


def _table(rows, planners) -> list[list]:
    cells = list(dict.fromkeys((_suite(r), r["n_robots"]) for r in rows))
    return [
        _table_row(
            suite, n, planner, [r for r in rows if _suite(r) == suite and r["n_robots"] == n]
        )
        for suite, n in cells
        for planner in planners
    ]


def _table_row(suite: str, n: int, planner: str, cell_rows) -> list:
    mine = [r for r in cell_rows if r["planner"] == planner]
    ok = [r for r in mine if r["valid"]]

    def med(values, digits: int) -> str:
        values = [v for v in values if v is not None]
        return f"{statistics.median(values):.{digits}f}" if values else ""

    bound = [r for r in ok if r["static_bound"]]
    return [
        suite,
        n,
        planner,
        f"{len(ok)}/{len(mine)}",
        med([r["computation_time"] for r in ok], 3),
        med([r["actuation_time"] for r in ok], 1),
        med([r["response_time"] for r in ok], 1),
        med([r["actuation_time"] / r["static_bound"] for r in bound], 3),
        med([r["response_time"] / r["static_bound"] for r in bound], 3),
        sum(1 for r in ok if r["status"] == "optimal") or "",
    ]

"""`stsf demo` (what `make demo` runs): the toolkit's main job on an embedded default suite.

`paper` instances at 10, 20 and 40 robots, seeds 1-3, and one MovingAI map (the vendored
`warehouse-10-20-10-2-1` with its scenario `random-1`, first 50 agents) imported twice, with
the default congestion-aware paths and with endpoint-avoiding ones (same pairs, same planners:
what path choice is worth), solved by `sequential`, `stsf-1`, `stsf-n`, `stsf-lns`, `cpsat`
and `milp` (the exact ones and stsf-lns with a short time limit, warm-started by STSF), every
plan verified; prints the comparison and writes results and figures to ./stsf-demo/.
`--planners` replaces the list (plugins too). A second run reuses the finished rows (delete the
folder to start over).
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from ...planners.registry import get_spec
from ..argtypes import name_list, positive_float, positive_int, positive_ints
from ..harness.sweep import SweepSpec, build_jobs, run_sweep
from ..instances.families import MAP_FAMILY
from ..plots.report import write_report
from ..table import format_table
from .common import parser_for

DEMO_PLANNERS = ("sequential", "stsf-1", "stsf-n", "stsf-lns", "cpsat", "milp")
DEMO_MAP = "warehouse-10-20-10-2-1"
DEMO_SCENARIO = 1  # random-1
DEMO_AGENTS = 50
DEMO_PATHS = ("congestion", "avoid-endpoints")  # the default path mode, and the one before it


def add_command(sub) -> None:
    p = parser_for(sub, "demo")
    p.add_argument("-o", "--output", default="stsf-demo", help="output folder (default stsf-demo)")
    p.add_argument(
        "--robots", type=positive_ints, default="10,20,40", help="robot counts (default 10,20,40)"
    )
    p.add_argument("--seeds", type=positive_int, default=3, help="seeds 1..K (default 3)")
    p.add_argument(
        "--time-limit", type=positive_float, default=10.0, help="per run, s (default 10)"
    )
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


def map_spec(planners, agents: int, time_limit: float, paths: str = DEMO_PATHS[0]) -> SweepSpec:
    """The demo's map run: the vendored warehouse map, scenario random-1, its first N agents,
    paths in mode `paths`."""
    return SweepSpec(
        planners=planners,
        families=(MAP_FAMILY,),
        robots=(agents,),
        seeds=(DEMO_SCENARIO,),
        time_limit=time_limit,
        params={"map": DEMO_MAP, "scen": f"{DEMO_MAP}-random-{{seed}}.scen", "paths": paths},
    )


def run_demo(args: argparse.Namespace) -> int:
    out = Path(args.output)
    if args.planners is None:
        planners = [p for p in DEMO_PLANNERS if get_spec(p).is_installed()]
        skipped = [p for p in DEMO_PLANNERS if p not in planners]
    else:  # asked for by name: an unknown or missing one is a usage error (in build_jobs)
        planners, skipped = list(dict.fromkeys(args.planners)), []
    robots = args.robots
    map_run = (
        f"; {DEMO_MAP} random-{DEMO_SCENARIO}, {args.map_agents} agents, paths "
        + " and ".join(DEMO_PATHS)
    )
    print(
        f"stsf demo: paper family, {robots} robots, seeds 1-{args.seeds}"
        + (map_run if args.map_agents else "")
        + f"; planners {', '.join(planners)}; anytime and exact ones limited to "
        f"{args.time_limit:g} s" + (f" (not installed: {', '.join(skipped)})" if skipped else ""),
        flush=True,
    )
    spec = SweepSpec(
        planners=planners,
        families=("paper",),
        robots=robots,
        seeds=args.seeds,
        time_limit=args.time_limit,
    )
    jobs = build_jobs(spec)
    if args.map_agents:
        for paths in DEMO_PATHS:
            jobs += build_jobs(map_spec(planners, args.map_agents, args.time_limit, paths))
    rows = run_sweep(jobs, out / "results.csv", workers=args.jobs)
    print()
    print(
        format_table(
            [
                "suite",
                "robots",
                "planner",
                "valid",
                "R_C [s]",
                "R_A [s]",
                "R_T [s]",
                "R_A / static bound",
            ],
            _table(rows, planners),
        )
    )
    figures = write_report(rows, out / "report")
    print(
        f"\nresults: {out / 'results.csv'}; figures and summary.md: {out / 'report'} "
        f"({len(figures)} files)"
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


def _suite(row) -> str:
    """paper, or the map, the scenario and the path mode of a map instance."""
    if row["family"] == MAP_FAMILY:
        scenario = Path(str(row["scenario"] or "")).stem.removeprefix(DEMO_MAP).strip("-")
        return f"{Path(str(row['map'])).stem} {scenario} ({row['paths']} paths)".replace("  ", " ")
    return str(row["family"])


def _table(rows, planners) -> list[list]:
    table = []
    cells = list(dict.fromkeys((_suite(r), r["n_robots"]) for r in rows))
    for suite, n in cells:
        for planner in planners:
            mine = [
                r
                for r in rows
                if _suite(r) == suite and r["n_robots"] == n and r["planner"] == planner
            ]
            ok = [r for r in mine if r["valid"]]

            def med(key: str, digits: int, chosen=ok) -> str:
                values = [r[key] for r in chosen if r[key] is not None]
                return f"{statistics.median(values):.{digits}f}" if values else ""

            ratio = [r["actuation_time"] / r["static_bound"] for r in ok]
            table.append(
                [
                    suite,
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

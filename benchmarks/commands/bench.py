"""`stsf bench`: a benchmark sweep from the command line (harness/sweep.py)."""

from __future__ import annotations

import argparse
import statistics
import sys
from collections import Counter
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ...planners.registry import planner_names
from ...planners.stopping import STOP_RULES
from ..argtypes import (
    json_literal,
    key_value,
    name_list,
    nonnegative_float,
    positive_float,
    positive_int,
    positive_ints,
)
from ..errors import UsageError
from ..harness.sweep import SweepSpec, run_sweep
from ..instances.families import MAP_FAMILY
from ..result_rows import (
    series_labels,
)
from .common import add_dry_run, parser_for, print_sweep_dry_run

# ----------------------------------------------------------------------------- command line


def _planner_option(text: str) -> tuple[str, str, Any]:
    key, value = key_value(text)
    planner, dot, option = key.partition(".")
    if not dot or not planner or not option:
        raise argparse.ArgumentTypeError(f"expected PLANNER.KEY=VALUE, got {text!r}")
    return planner, option.replace("-", "_"), json_literal(value)


# the sweep's parameters -> this command's flags; any other is a family parameter (--param KEY)
SWEEP_FLAGS = {
    "families": "--family",
    "robots": "--robots",
    "seeds": "--seeds",
    "planners": "--planners",
    "options": "--option",
    "stop": "--stop",
    "time_limit": "--time-limit",
    "threads": "--threads",
    "workers": "--jobs",
    "instances": "--instances",
    "params": "--param",
    "executor": "--executor",
    "scheduler": "--scheduler",
}


def flag_of(parameter: str) -> str:
    return SWEEP_FLAGS.get(parameter, f"--param {parameter}")


BENCH_DESCRIPTION = f"""\
Run every planner on every instance; re-running the command resumes.

Map instances: --family {MAP_FAMILY} --param map=FILE [--param scen=FILE]
[--param paths=congestion|avoid-endpoints|shortest] [--param radius=R|LO:HI] [--param vmax=..]
[--param amax=..] [--param cell=M] --robots N,M --seeds K imports a MovingAI map for every
robot count N and seed s (FILE: a path, or the name of a map vendored with the benchmarks,
e.g. warehouse-10-20-10-2-1). Seeds: with a scenario, seed s takes the first N agents after
a shuffle of the scenario's agents seeded with s; if the scen path contains {{seed}}
(warehouse-10-20-10-2-1-random-{{seed}}.scen) the seed picks the file instead and its first N
agents are taken (the benchmark's own instance); without a scenario, N random start/goal pairs
seeded with s. Maps are imported here and embedded in the jobs (workers need no map files);
an import that leaves a precedence cycle is run anyway: planners that keep the paths answer
no plan and the row says so (stsf-lns routes the robots anew). Rows record the map file and path mode (columns map, paths)."""


def add_command(sub: argparse._SubParsersAction) -> None:
    p = parser_for(sub, "bench", text=BENCH_DESCRIPTION)
    p.add_argument(
        "--planners",
        type=name_list,
        required=True,
        metavar="A,B,...",
        help=f"planners, comma-separated (of: {', '.join(planner_names())})",
    )
    p.add_argument(
        "--family",
        type=name_list,
        metavar="F[,G]",
        help=f"families (default paper); {MAP_FAMILY}: MovingAI map instances, see below",
    )
    p.add_argument("--robots", type=positive_ints, metavar="N,M,...", help="robot counts")
    p.add_argument("--seeds", type=positive_int, metavar="K", help="seeds 1..K (default 1)")
    p.add_argument(
        "--time-limit", type=positive_float, required=True, metavar="S", help="per planner run"
    )
    p.add_argument("--threads", type=positive_int, default=1, metavar="T", help="per job (1)")
    p.add_argument("--jobs", type=positive_int, metavar="J", help="parallel jobs (cores // T)")
    p.add_argument("--executor", choices=("local", "dask"), help="default local")
    p.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler (implies dask)")
    p.add_argument("--instances", metavar="DIR", help="run the *.json instances in DIR")
    p.add_argument(
        "--param", type=key_value, action="append", metavar="KEY=VALUE", help="generator param"
    )
    p.add_argument(
        "--option",
        type=_planner_option,
        action="append",
        metavar="PLANNER.KEY=VALUE",
        help="planner constructor option, value as JSON (repeatable)",
    )
    p.add_argument(
        "--stop",
        choices=STOP_RULES,
        metavar="RULE",
        help=f"stopping rule ({', '.join(STOP_RULES)}) of every planner of the sweep that takes "
        "one (`stsf planners` lists each planner's rules); left out for the others; --option "
        "PLANNER.stop=... wins for its planner; recorded in the rows' options",
    )
    p.add_argument(
        "--reference",
        metavar="FILE",
        help="another tool's makespans (CSV: map, scen, agents, makespan), the rows' reference "
        "column for map runs with the same map, scenario and N; e.g. "
        "../shared/peers/lacam3-shared-maps.csv",
    )
    p.add_argument("--allow-deadlocks", action="store_true", help="generator: stress instances")
    p.add_argument(
        "--grace-factor", type=positive_float, default=1.5, metavar="F", help="kill at S*F+G"
    )
    p.add_argument("--grace-seconds", type=nonnegative_float, default=30.0, metavar="G")
    p.add_argument("--retry-failed", action="store_true", help="rerun error/timeout rows")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_dry_run(p)
    p.add_argument(
        "-o", "--output", required=True, metavar="RESULTS.csv", help="CSV; JSONL next to it"
    )
    p.set_defaults(func=cmd_bench)


def spec_from_args(args: argparse.Namespace) -> SweepSpec:
    if args.instances is not None:
        given = [f for f, v in (("--family", args.family), ("--robots", args.robots),
                                ("--seeds", args.seeds)) if v is not None]  # fmt: skip
        if given or args.allow_deadlocks:
            raise UsageError(
                f"bench: --instances replaces {', '.join(given) or '--allow-deadlocks'}"
            )
    elif args.robots is None:
        raise UsageError("bench: --robots is required unless --instances is given")
    options: dict[str, dict[str, Any]] = {}
    for planner, key, value in args.option or []:
        options.setdefault(planner, {})[key] = value
    return SweepSpec(
        planners=args.planners,
        families=args.family or ["paper"],
        robots=args.robots or [],
        seeds=args.seeds or 1,
        time_limit=args.time_limit,
        threads=args.threads,
        params=dict(args.param or []),
        options=options,
        instances=args.instances,
        allow_deadlocks=args.allow_deadlocks,
        grace_factor=args.grace_factor,
        grace_seconds=args.grace_seconds,
        stop=args.stop,
        reference=args.reference,
    )


# ----------------------------------------------------------------------------- summary


def summary_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """Per series (`series_labels`): runs, valid plans, statuses, median R_C / R_A / R_T of the
    valid ones."""
    from ..table import format_table

    table = []
    names = series_labels(rows)
    for planner in dict.fromkeys(names):
        mine = [r for r, name in zip(rows, names, strict=True) if name == planner]
        valid = [r for r in mine if r["valid"]]
        statuses = Counter(r["status"] for r in mine)

        def median(column: str, chosen=valid) -> str:
            values = [r[column] for r in chosen if r[column] is not None]
            return f"{statistics.median(values):.4g}" if values else ""

        table.append(
            [
                planner,
                len(mine),
                len(valid),
                " ".join(f"{s}:{c}" for s, c in sorted(statuses.items())),
                median("computation_time"),
                median("actuation_time"),
                median("response_time"),
            ]
        )
    header = ["planner", "runs", "valid", "statuses", "R_C med [s]", "R_A med [s]", "R_T med [s]"]
    return format_table(header, table)


def cmd_bench(args: argparse.Namespace) -> int:
    executor = args.executor or ("dask" if args.scheduler else "local")
    spec = spec_from_args(args)
    if args.dry_run:
        print_sweep_dry_run(spec, args.output, args.jobs, executor, args.scheduler)
        return 0
    new_rows: list[dict[str, Any]] = []
    try:
        rows = run_sweep(
            spec,
            args.output,
            executor=executor,
            workers=args.jobs,
            scheduler=args.scheduler,
            progress=not args.no_progress,
            retry_failed=args.retry_failed,
            on_row=new_rows.append,
        )
    except KeyboardInterrupt:
        print(
            f"stsf: bench: interrupted; finished rows are in {args.output}, "
            "run the same command again to resume",
            file=sys.stderr,
        )
        raise
    print(summary_table(rows))
    jsonl = Path(args.output).with_suffix(".jsonl")
    print(f"{len(rows)} runs ({len(new_rows)} new) in {args.output} and {jsonl}")
    return 0

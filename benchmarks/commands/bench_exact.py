"""`stsf bench-exact` / `make bench-exact`: how far the exact planners get within a time limit.

For every robot count (default 12, 20, 40, 80) and seed of a family (default `paper`), each back
end (`milp`, `cpsat`) runs once with the time limit (default 60 s) in this process, one thread,
and the table shows status, R_A, the proven bound, the gap and R_C: the paper's MILP curve.
Instances are generated outside the timed region; every plan is verified before it is shown.
`--tie-boxes both` runs each back end with and without the tie cut (milp/model.py), which is
how its default was chosen.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator

from ...planners.instance import Instance
from ..argtypes import int_ranges, name_list, positive_float, positive_ints
from ..instances.generate import generate
from ..table import format_table
from .common import add_dry_run, parser_for

BACKENDS = ("milp", "cpsat")


def add_command(sub) -> None:
    p = parser_for(sub, "bench-exact")
    p.add_argument(
        "--robots", type=positive_ints, default="12,20,40,80", help="comma-separated robot counts"
    )
    p.add_argument("--families", type=name_list, default="paper", help="comma-separated families")
    p.add_argument(
        "--seeds",
        type=int_ranges,
        default="1",
        help="seeds: comma-separated and/or ranges, e.g. 1-3",
    )
    p.add_argument(
        "--time-limit", type=positive_float, default=60.0, help="seconds per run (default 60)"
    )
    p.add_argument(
        "--backends", type=name_list, default=",".join(BACKENDS), help="comma-separated planners"
    )
    p.add_argument(
        "--heuristic",
        default=None,
        help="warm-start heuristic (default stsf-1, or sequential while STSF is not installed)",
    )
    p.add_argument("--tie-boxes", choices=("on", "off", "both"), default="on", help="the tie cut")
    p.add_argument("--markdown", action="store_true", help="print the table as markdown")
    add_dry_run(p)
    p.set_defaults(func=run_bench_exact)


def _instances(args: argparse.Namespace) -> Iterator[tuple[str, int, int, Instance]]:
    for family in args.families:
        for n in args.robots:
            for seed in args.seeds:
                yield family, n, seed, generate(family, n, seed)


def run_bench_exact(args: argparse.Namespace) -> int:
    from ...planners.registry import get_spec, make_planner
    from ...planners.run import run_and_verify

    heuristic = args.heuristic or ("stsf-1" if get_spec("stsf-1").is_installed() else "sequential")
    ties = {"on": [True], "off": [False], "both": [True, False]}[args.tie_boxes]
    print(f"heuristic: {heuristic}; time limit {args.time_limit:g} s; 1 thread", flush=True)
    runs = [(backend, tie) for backend in args.backends for tie in ties]

    def build(backend: str, tie: bool):
        return make_planner(backend, time_limit=args.time_limit, heuristic=heuristic, tie_boxes=tie)

    for backend, tie in runs:  # a wrong back end or option fails here, before any run
        build(backend, tie)
    rows, listed = [], 0
    for family, n, seed, instance in _instances(args):
        for backend, tie in runs:
            if args.dry_run:
                print(f"todo {instance.name} {backend} tie_boxes={'on' if tie else 'off'}")
                listed += 1
                continue
            planner = build(backend, tie)  # a fresh planner per run
            record = run_and_verify(planner, instance, name=backend)
            valid = ""
            if record.status.has_plan:
                valid = "yes" if record.valid else "NO"
            row = _row(family, n, seed, backend, tie, record.result, valid)
            rows.append(row)
            print("  ".join(str(c) for c in row), flush=True)
    if args.dry_run:
        print(f"dry run: {listed} runs; nothing run")
        return 0
    header = [
        "family", "n", "seed", "back end", "tie", "status", "R_A [s]", "bound [s]", "gap [%]",
        "R_C [s]", "build [s]", "binaries", "valid",
    ]  # fmt: skip
    print(format_table(header, rows, markdown=args.markdown))
    return 0


def _row(family, n, seed, backend, tie, result, valid) -> list:
    stats = result.stats
    build = stats.get("model_build_seconds", 0.0)
    gap = stats.get("gap")
    return [
        family,
        n,
        seed,
        backend,
        "on" if tie else "off",
        result.status.value,
        _fmt(result.actuation_time, 2),
        _fmt(result.lower_bound, 2),
        "" if gap is None else f"{100 * gap:.2f}",
        _fmt(result.computation_time, 2),
        f"{build:.2f}",
        stats.get("binaries", ""),
        valid,
    ]


def _fmt(value: float | None, digits: int) -> str:
    return "" if value is None else f"{value:.{digits}f}"

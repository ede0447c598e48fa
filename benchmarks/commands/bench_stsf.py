"""`stsf bench-stsf` / `make bench-stsf`: the STSF figures of issue 3, measured here.

1. Speed: `stsf-n` on the 240-robot `paper` family (R_C as a share of R_T) and `stsf-1` on
   1000 robots (R_C), seeds 1..K, one process, one thread, conflict model included in R_C.
2. Quality and success: R_A / static lower bound of `sequential`, `stsf-1` and `stsf-n` per
   family and size; every plan verified; `stsf-n` must never be worse than `stsf-1`, nor that
   than `sequential`.

Instances are generated outside the timed region. The machine's other load shows up in R_C:
quote medians, and compare planners measured in the same run.
"""

from __future__ import annotations

import argparse
import statistics
import time

from ...planners.registry import make_planner
from ...planners.run import run_and_verify
from ..argtypes import name_list, positive_int, positive_ints
from ..instances.generate import FAMILIES, generate
from ..table import format_table
from .common import parser_for

QUALITY_PLANNERS = ("sequential", "stsf-1", "stsf-n")


def add_command(sub) -> None:
    p = parser_for(sub, "bench-stsf")
    p.add_argument("--seeds", type=positive_int, default=5, help="seeds 1..K (default 5)")
    p.add_argument("--robots", type=positive_int, default=240, help="size of the stsf-n speed run")
    p.add_argument("--large", type=positive_int, default=1000, help="size of the stsf-1 speed run")
    p.add_argument(
        "--families",
        type=name_list,
        default=",".join(FAMILIES),
        help="families of the quality table",
    )
    p.add_argument(
        "--sizes",
        type=positive_ints,
        default="30,120,240",
        help="robot counts of the quality table",
    )
    p.add_argument("--skip-speed", action="store_true", help="only the quality table")
    p.set_defaults(func=run_bench_stsf)


def _solve(name: str, instance):
    record = run_and_verify(make_planner(name), instance, name=name)
    return record.result, record.valid


def run_bench_stsf(args: argparse.Namespace) -> int:
    seeds = range(1, args.seeds + 1)
    failures = 0
    if not args.skip_speed:
        failures += _speed(args.robots, args.large, seeds)
    failures += _quality(args.families, args.sizes, seeds)
    print(f"\n{'all plans valid, order respected' if failures == 0 else f'{failures} FAILURES'}")
    return 0 if failures == 0 else 1


def _speed(n: int, large: int, seeds) -> int:
    failures = 0
    rows, shares = [], []
    print(f"stsf-n on paper, {n} robots (R_C includes the conflict model)", flush=True)
    for seed in seeds:
        inst = generate("paper", n, seed)
        result, valid = _solve("stsf-n", inst)
        failures += not valid
        rc, ra = result.computation_time, result.actuation_time
        shares.append(100 * rc / (rc + ra))
        rows.append(
            [
                seed,
                f"{rc:.3f}",
                f"{ra:.1f}",
                f"{rc + ra:.1f}",
                f"{shares[-1]:.3f}",
                result.stats["iterations"],
                result.stats["halt"],
                "yes" if valid else "NO",
            ]
        )
    print(
        format_table(
            ["seed", "R_C [s]", "R_A [s]", "R_T [s]", "R_C/R_T [%]", "iterations", "halt", "valid"],
            rows,
        )
    )
    print(f"median R_C/R_T: {statistics.median(shares):.3f} % (target <= 0.25 %)\n", flush=True)

    rows, times = [], []
    print(f"stsf-1 on paper, {large} robots", flush=True)
    for seed in seeds:
        t0 = time.perf_counter()
        inst = generate("paper", large, seed)
        made = time.perf_counter() - t0
        result, valid = _solve("stsf-1", inst)
        failures += not valid
        times.append(result.computation_time)
        rows.append(
            [
                seed,
                f"{made:.1f}",
                f"{result.stats['conflict_model_seconds']:.3f}",
                f"{result.computation_time:.3f}",
                f"{result.actuation_time:.1f}",
                "yes" if valid else "NO",
            ]
        )
    print(
        format_table(
            ["seed", "generate [s]", "conflict model [s]", "R_C [s]", "R_A [s]", "valid"], rows
        )
    )
    print(f"median R_C: {statistics.median(times):.3f} s (target < 5 s)\n", flush=True)
    return failures


def _quality(families, sizes, seeds) -> int:
    failures = 0
    rows = []
    print("R_A / static lower bound (median over seeds; every plan verified)", flush=True)
    for family in families:
        for n in sizes:
            ratio = {name: [] for name in QUALITY_PLANNERS}
            valid_count = {name: 0 for name in QUALITY_PLANNERS}
            order_broken = 0
            rc = []
            for seed in seeds:
                inst = generate(family, n, seed)
                lb = inst.static_bound()
                ra = {}
                for name in QUALITY_PLANNERS:
                    result, valid = _solve(name, inst)
                    valid_count[name] += valid
                    ra[name] = result.actuation_time if valid else float("inf")
                    ratio[name].append(ra[name] / lb)
                    if name == "stsf-n":
                        rc.append(result.computation_time)
                order_broken += not (ra["stsf-n"] <= ra["stsf-1"] + 1e-9 <= ra["sequential"] + 2e-9)
            runs = len(seeds)
            failures += order_broken + sum(runs - v for v in valid_count.values())
            rows.append(
                [family, n]
                + [f"{statistics.median(ratio[name]):.3f}" for name in QUALITY_PLANNERS]
                + [f"{valid_count['stsf-n']}/{runs}", order_broken, f"{statistics.median(rc):.3f}"]
            )
            print(f"  {family} n={n} done", flush=True)
    print(
        format_table(
            [
                "family",
                "robots",
                "sequential",
                "stsf-1",
                "stsf-n",
                "stsf-n valid",
                "order broken",
                "stsf-n R_C [s]",
            ],
            rows,
        )
    )
    return failures

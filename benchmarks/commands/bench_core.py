"""`stsf bench-core` / `make bench-core`: conflict-model construction time on `paper` instances.

Instances are generated outside the timed region; each build is cache-free (a fresh call on a
fresh instance) and runs in this single process and thread.
"""

from __future__ import annotations

import argparse
import statistics
import time

from ...planners.conflicts import build_conflict_model
from ..argtypes import positive_int, positive_ints
from ..instances.generate import generate
from ..table import format_table
from .common import parser_for


def add_command(sub) -> None:
    p = parser_for(sub, "bench-core")
    p.add_argument("--seeds", type=positive_int, default=5, help="seeds 1..K (default 5)")
    p.add_argument(
        "--robots", type=positive_ints, default="240,1000", help="comma-separated robot counts"
    )
    p.set_defaults(func=run_bench_core)


def run_bench_core(args: argparse.Namespace) -> int:
    rows = []
    for n in args.robots:
        times, boxes = [], []
        for seed in range(1, args.seeds + 1):
            instance = generate("paper", n, seed)
            t0 = time.perf_counter()
            model = build_conflict_model(instance)
            times.append(time.perf_counter() - t0)
            boxes.append(model.n_boxes)
        field = instance.meta["generator"]["params"]["field"]
        rows.append(
            [
                n,
                f"{field:.0f}",
                f"{statistics.median(boxes):.0f}",
                f"{statistics.median(times):.3f}",
                f"{min(times):.3f}",
                f"{max(times):.3f}",
            ]
        )
        print(f"n={n}: " + " ".join(f"{t:.3f}" for t in times), flush=True)
    print(
        format_table(
            ["robots", "field [m]", "boxes (median)", "median [s]", "min [s]", "max [s]"], rows
        )
    )
    return 0

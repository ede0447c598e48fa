"""`stsf bench-scale`: the default pipeline at 1,000-10,000 robots on large maps against LaCAM3
(benchmarks/harness/scale.py: every step a process of its own, timed whole with its peak
memory; LaCAM3 at 10 s, then 60 s where unsolved)."""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

from ..argtypes import name_list, positive_float, positive_ints
from ..errors import UsageError
from ..table import format_table
from .common import parser_for

DEFAULT_MAPS = "warehouse-20-40-10-2-2,Paris_1_256,den520d"


def add_command(sub) -> None:
    p = parser_for(sub, "bench-scale")
    p.add_argument("--maps-dir", required=True, metavar="DIR", help="directory of the .map files")
    p.add_argument(
        "--maps", type=name_list, default=DEFAULT_MAPS, help=f"map names (default {DEFAULT_MAPS})"
    )
    p.add_argument("--robots", type=positive_ints, default="1000,3000,10000", help="robot counts N")
    p.add_argument("--seed", type=int, default=1, help="seed of the pair scenario (default 1)")
    p.add_argument("--lacam", metavar="BINARY", help="LaCAM3's main, built from its source")
    p.add_argument(
        "--lacam-limits",
        type=lambda text: tuple(positive_float(x) for x in text.split(",")),
        default=(10.0, 60.0),
        metavar="S,S",
        help="LaCAM3's time limits, the next tried where it solved nothing (default 10,60)",
    )
    p.add_argument(
        "--timeout", type=positive_float, default=1800.0, help="seconds per step (default 1800)"
    )
    p.add_argument("--work", metavar="DIR", default="stsf-scale", help="instances and plans")
    p.add_argument("-o", "--output", required=True, metavar="FILE.csv", help="rows (resumable)")
    p.set_defaults(func=cmd_bench_scale)


def cmd_bench_scale(args: argparse.Namespace) -> int:
    from ..harness.scale import COLUMNS, bench_scale

    maps = [Path(args.maps_dir) / f"{name}.map" for name in args.maps]
    missing = [str(m) for m in maps if not m.is_file()]
    if missing:
        raise UsageError(f"bench-scale: --maps-dir: no map {missing[0]}")
    if args.lacam is not None and shutil.which(args.lacam) is None:
        raise UsageError(f"bench-scale: --lacam: {args.lacam} is not an executable")
    stsf = str(Path(sys.executable).parent / "stsf")
    rows = bench_scale(
        stsf,
        maps,
        args.robots,
        Path(args.output),
        Path(args.work),
        seed=args.seed,
        lacam_binary=args.lacam,
        lacam_limits=args.lacam_limits,
        timeout=args.timeout,
    )
    shown = [c for c in COLUMNS if c not in ("seed", "import_wall_s", "solve_wall_s")]
    print(format_table(shown, [[row.get(c, "") for c in shown] for row in rows]))
    return 0

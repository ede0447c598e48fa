"""`stsf export skybrush INSTANCE SOLUTION -o show.zip [--fps F]`: a solution in another tool's format
(the writer: instances/skybrush.py; positions from the plots' motion sampling)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..argtypes import positive_float
from ..errors import UsageError
from . import EXIT_OK, add_plan_files, parser_for

SKYBRUSH_DESCRIPTION = """\
Write a solution as the zipped CSV files that Skybrush Studio imports ("From zipped CSV
files"): one file <robot id>.csv per drone, a header line Time_msec,x_m,y_m,z_m,Red,Green,Blue
and one line per sample, at whole milliseconds round(k 1000 / F) from t = 0 until every drone
has arrived (the positions taken at exactly those times, in micrometres), colours from the
instance's meta.colors (white when it has none). Needs a 3-D instance (x, y, z in metres)."""


def add_command(sub) -> None:
    exp = parser_for(sub, "export")
    kinds = exp.add_subparsers(dest="target", required=True, parser_class=type(exp))
    p = kinds.add_parser(
        "skybrush",
        help="a zipped-CSV drone show (Skybrush Studio: From zipped CSV files)",
        description=SKYBRUSH_DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_plan_files(p)
    p.add_argument("-o", "--output", required=True, metavar="FILE.zip", help="the ZIP to write")
    p.add_argument(
        "--fps", type=positive_float, default=24.0, metavar="F", help="samples per second (24)"
    )
    p.set_defaults(func=cmd_export_skybrush)


def cmd_export_skybrush(args: argparse.Namespace) -> int:
    """Exit 0 with the ZIP written; 2 bad input (nothing written)."""
    import numpy as np

    from ...planners.base import Solution
    from ...planners.instance import Instance
    from ...planners.verify import followed_instance
    from ..instances.show import meta_colors
    from ..instances.skybrush import sample_times_ms, write_show_zip
    from ..plots.animate import load_plan, sample_motion

    if Path(args.output).is_dir():
        raise UsageError(f"{args.output}: is a directory")
    if args.instance == "-" and args.solution == "-":
        raise UsageError("export skybrush: the instance and the solution cannot both be stdin")
    instance = Instance.load(args.instance)
    solution = Solution.load(args.solution)
    if instance.dim != 3:
        raise UsageError(
            f"export skybrush: {args.instance}: a {instance.dim}-D instance; a drone show needs "
            "3-D paths [x, y, z]"
        )
    trajectories = load_plan(instance, solution)  # PlanError (an InputError) if they differ
    followed = followed_instance(instance, trajectories)
    duration = max(t.arrival for t in trajectories)
    times_ms = sample_times_ms(duration, args.fps)
    motion = sample_motion(followed, trajectories, times_ms / 1000.0)
    write_show_zip(
        args.output,
        [r.id for r in instance.robots],
        times_ms,
        np.asarray(motion.positions),
        meta_colors(instance),  # checked: a malformed field is an InputError naming it
        source=args.instance,
    )
    print(
        f"wrote {args.output}: {instance.n} drones, {len(times_ms)} samples at {args.fps:g} fps "
        f"(0 to {times_ms[-1] / 1000.0:.3f} s)",
        file=sys.stderr,
    )
    return EXIT_OK

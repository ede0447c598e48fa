"""`stsf export skybrush INSTANCE SOLUTION -o show.zip [--fps F]`: a solution in another tool's format
(the writer: instances/skybrush.py; positions from the plots' motion sampling).
`stsf export dependencies INSTANCE SOLUTION -o FILE`: the plan's dependency graph (stsf-adg/1,
execution/dependencies.py)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..argtypes import positive_float
from ..errors import UsageError
from .common import EXIT_OK, add_plan_files, parser_for, refuse_overwrite_dir

SKYBRUSH_DESCRIPTION = """\
Write a solution as the zipped CSV files that Skybrush Studio imports ("From zipped CSV
files"): one file <robot id>.csv per drone, a header line Time_msec,x_m,y_m,z_m,Red,Green,Blue
and one line per sample, at whole milliseconds round(k 1000 / F) from t = 0 until every drone
has arrived (the positions taken at exactly those times, in micrometres), colours from the
instance's meta.colors (white when it has none). Needs a 3-D instance (x, y, z in metres)."""


def add_command(sub) -> None:
    exp = parser_for(sub, "export")
    kinds = exp.add_subparsers(dest="target", required=True, parser_class=type(exp))
    p = _target(
        kinds,
        ("skybrush", "a zipped-CSV drone show (Skybrush Studio: From zipped CSV files)"),
        SKYBRUSH_DESCRIPTION,
        ("FILE.zip", "the ZIP to write"),
        cmd_export_skybrush,
    )
    p.add_argument(
        "--fps", type=positive_float, default=24.0, metavar="F", help="samples per second (24)"
    )
    _target(
        kinds,
        (
            "dependencies",
            "the plan's dependency graph (stsf-adg/1: actions per robot, who waits for whom)",
        ),
        DEPENDENCIES_DESCRIPTION,
        ("FILE", "the JSON to write"),
        cmd_export_dependencies,
    )


def _target(
    kinds, name: tuple[str, str], description: str, output: tuple[str, str], func
) -> argparse.ArgumentParser:
    """The parser of one export target (`name`: its name and help line): the plan's two
    files and the output (`output`: its metavar and help), then its own options."""
    p = kinds.add_parser(
        name[0],
        help=name[1],
        description=description,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_plan_files(p)
    p.add_argument("-o", "--output", required=True, metavar=output[0], help=output[1])
    p.set_defaults(func=func)
    return p


DEPENDENCIES_DESCRIPTION = """\
Write the dependency graph of a plan (stsf-adg/1, docs/DESIGN.md section 16): each robot's path
cut into consecutive actions [s0, s1] (metres along the path it follows), and dependencies
{"before": [robot, action], "after": [robot, action]}: the robot after may start its action (move
beyond its s0) only once the robot before has finished its action (reached its s1). Any motion
that keeps them, at any speed within vmax and amax, with any stops, is collision-free and cannot
deadlock; a robot must be able to stop before an action it may not yet start."""


def read_plan(args: argparse.Namespace, command: str):
    """(instance, solution, trajectories in the instance's robot order) of a command that reads
    a plan; a solution of another instance is an input error naming the solution file."""
    from ...execution.dependencies import check_plan
    from ...planners.base import Solution
    from ...planners.instance import InputError, Instance
    from ..plots.animate import load_plan

    if args.instance == "-" and args.solution == "-":
        raise UsageError(f"{command}: the instance and the solution cannot both be stdin")
    instance = Instance.load(args.instance)
    solution = Solution.load(args.solution)
    try:
        trajectories = load_plan(instance, solution)
        check_plan(instance, trajectories)
    except InputError as exc:
        raise InputError(f"{args.solution}: field 'trajectories': {exc}") from None
    return instance, solution, trajectories


def cmd_export_dependencies(args: argparse.Namespace) -> int:
    """Exit 0 with the graph written; 2 bad input (nothing written)."""
    from ...execution.dependencies import build_dependencies

    refuse_overwrite_dir(args.output)
    instance, solution, trajectories = read_plan(args, "export dependencies")
    graph = build_dependencies(instance, trajectories, planner=solution.planner)
    graph.save(args.output)
    stats = graph.stats
    print(
        f"wrote {args.output}: {instance.n} robots, {graph.n_actions} actions, "
        f"{graph.n_dependencies} dependencies (from {stats['boxes']} boxes; "
        f"built in {stats['build_seconds']:.3f} s)",
        file=sys.stderr,
    )
    return EXIT_OK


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

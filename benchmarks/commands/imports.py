"""`stsf import movingai MAP ...`, `stsf import mapf-plan MAP PLAN ...` and `stsf import skybrush
FROM.csv TO.csv ...`: instances from other formats (the library: instances/mapimport.py,
instances/mapfplan.py and instances/skybrush.py)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import Any

from ...heuristics.execute import EXECUTIONS, MAPF_SLICE_FACTOR
from ...paths.congestion import DEFAULT_ROUNDS
from ...paths.planning import DEFAULT_MODE, DEFAULT_REPAIR_ROUNDS, MODES
from ...planners.instance import Instance, write_json
from ..argtypes import positive_float, positive_int, value_or_range
from ..errors import UsageError
from ..instances.mapfplan import (
    PLANNER_NAME,
    execute_plan,
    executed_result,
    import_mapf_plan,
)
from ..instances.mapimport import import_movingai
from .common import call_with_flags, parser_for, refuse_overwrite_dir


def import_checked(
    importer: Callable[..., Any], args: argparse.Namespace, *files: str, source: str = ""
) -> tuple[Any, dict]:
    """What `importer` imports from `files` with the command's flags (`call_with_flags`), and
    the document of its instance, checked as loading it would check it (`Instance.check`: no
    JSON round trip of a file that can be 100 MB; errors name `source`, default the first file)."""
    imported = call_with_flags(importer, args, *files)
    imported.instance.check(f"<import of {source or files[0]}>")
    return imported, imported.instance.to_dict()


def listed(ids: list[str], noun: str, limit: int = 20) -> str:
    """Up to `limit` ids, then how many there are in all."""
    return ", ".join(ids[:limit]) + (f", ... ({len(ids)} {noun})" if len(ids) > limit else "")


def warn_cycle(
    source: str, level: str, instance: Instance, ids: list[str], noun: str, why: str
) -> None:
    """The note (or warning) that the imported instance's precedence graph has a cycle."""
    print(
        f"stsf: import {source}: {level}: {instance.name}: the precedence graph has a cycle "
        f"through {noun} {listed(ids, noun)}: {why}",
        file=sys.stderr,
    )


def wrote(output: str | None) -> str:
    """The start of a summary line: which file was written (nothing for stdout)."""
    return f"wrote {output}: " if output and output != "-" else ""


def add_robot_arguments(p: argparse.ArgumentParser) -> None:
    """The cell size and the robots' radius, vmax and amax of an instance on a grid map."""
    p.add_argument("--cell", type=positive_float, default=1.0, metavar="M", help="cell size (m)")
    for flag, default, unit in (("radius", 0.3, "m"), ("vmax", 1.0, "m/s"), ("amax", 1.0, "m/s^2")):
        p.add_argument(
            f"--{flag}",
            type=value_or_range,
            default=default,
            metavar="V|LO:HI",
            help=f"robot {flag} in {unit} (default {default}); LO:HI draws it per robot",
        )


def add_command(sub) -> None:
    imp = parser_for(sub, "import")
    kinds = imp.add_subparsers(dest="source", required=True, parser_class=type(imp))
    add_movingai(kinds)
    add_mapf_plan(kinds)
    add_skybrush(kinds)


def add_movingai(kinds) -> None:
    p = kinds.add_parser(
        "movingai",
        help="a MovingAI grid map (.map) with a scenario (.scen) or random pairs",
        description="Build an stsf-instance/1 from a MovingAI map: robots on cell centres, "
        "8-connected paths without corner cutting, blocked cells as obstacles.",
    )
    p.add_argument("map", metavar="MAP", help="the .map file")
    p.add_argument("--scen", metavar="FILE", help="scenario (.scen); default: random pairs")
    p.add_argument("--agents", "-n", type=positive_int, required=True, metavar="N")
    p.add_argument("--seed", "-s", type=int, default=1, metavar="S")
    p.add_argument(
        "--shuffle",
        action="store_true",
        help="take N agents of the scenario after a seeded shuffle",
    )
    p.add_argument(
        "--paths",
        choices=MODES,
        default=DEFAULT_MODE,
        help=f"path mode (default {DEFAULT_MODE}: space-time routing around the other robots)",
    )
    p.add_argument(
        "--path-rounds",
        type=int,
        default=DEFAULT_ROUNDS,
        metavar="K",
        help=f"rounds of congestion routing, each in a new order (default {DEFAULT_ROUNDS})",
    )
    add_robot_arguments(p)
    p.add_argument(
        "--repair-rounds",
        type=int,
        default=DEFAULT_REPAIR_ROUNDS,
        metavar="K",
        help=f"rounds of precedence-cycle repair (default {DEFAULT_REPAIR_ROUNDS})",
    )
    _add_fixed_paths_and_output(
        p, "write no free-space field (grid): planners keep these paths", cmd_import_movingai
    )


def cmd_import_movingai(args: argparse.Namespace) -> int:
    refuse_overwrite_dir(args.output)
    if args.repair_rounds < 0:
        raise UsageError(f"import movingai: --repair-rounds must be >= 0, got {args.repair_rounds}")
    result, data = import_checked(import_movingai, args, args.map, args.scen)
    instance = result.instance
    if result.cycle_robots:
        why = (
            "no schedule exists along these shortest paths (--paths avoid-endpoints keeps off "
            "other agents' starts and goals)"
            if args.paths == "shortest"
            else f"no schedule exists along these paths after {result.repair_rounds} rounds of "
            "repair"
        )
        warn_cycle("movingai", "warning", instance, result.cycle_robots, "robots", why)
    write_json(data, args.output or "-")
    ratio = result.path_lengths.sum() / result.shortest_lengths.sum()
    print(
        f"{wrote(args.output)}{instance.name}, {instance.n} robots, "
        f"{len(instance.obstacles)} obstacles, paths {_mode_used(instance, args.paths)} "
        f"(total length {ratio:.4f} x shortest), "
        f"{'acyclic' if result.acyclic else 'CYCLE'}, {result.seconds:.2f} s",
        file=sys.stderr,
    )
    return 0


def _mode_used(instance: Instance, asked: str) -> str:
    """The path mode the import used, and why where it is not the one asked for."""
    used = instance.meta.get("paths", asked)
    return used if used == asked else f"{used} (crowded: no {asked} routing)"


def add_mapf_plan(kinds) -> None:
    p = kinds.add_parser(
        "mapf-plan",
        help="a discrete MAPF plan (LaCAM result.txt, EECBS/MAPF-LNS2 paths) on a MovingAI map",
        description="Build an stsf-instance/1 whose paths are a discrete MAPF plan's (waits "
        "dropped, collinear points merged); --solution also writes the plan executed by the "
        "toolkit, verified: in lockstep (every robot keeps the plan's timesteps) where that "
        "keeps every pair apart, else the earlier of lockstep at a timestep of tau and the "
        "plan's order kept at every conflict, each robot as early as it can (--execution).",
    )
    p.add_argument("map", metavar="MAP", help="the .map file")
    p.add_argument("plan", metavar="PLAN", help="the plan (LaCAM result.txt or EECBS paths)")
    p.add_argument(
        "--scen", metavar="FILE", help="scenario: checks starts and goals, EECBS axis order"
    )
    p.add_argument("-o", "--output", metavar="FILE", help="instance file (default: stdout)")
    p.add_argument(
        "--solution", metavar="SOL", help="also write the executed plan (stsf-solution/1)"
    )
    add_robot_arguments(p)
    p.add_argument("--seed", "-s", type=int, default=1, metavar="S", help="seed of LO:HI draws")
    p.add_argument(
        "--slice-factor",
        type=positive_float,
        default=MAPF_SLICE_FACTOR,
        metavar="F",
        help="box length / (r_i + r_j) of the conflict model for --solution "
        f"(default {MAPF_SLICE_FACTOR}: at 1 a robot one cell behind another shares its box)",
    )
    p.add_argument(
        "--execution",
        choices=EXECUTIONS,
        default="auto",
        help="how --solution executes the plan: lockstep (its timesteps kept), orders (its "
        "passing order kept at every box of the conflict model, MAPF-POST), auto (lockstep "
        "where it keeps every pair apart at one timestep per cell at vmax, else the earlier "
        "of the two; default)",
    )
    p.set_defaults(func=cmd_import_mapf_plan)


def cmd_import_mapf_plan(args: argparse.Namespace) -> int:
    """Exit 0 with the instance (and solution) written; 2 bad input (nothing written); 3 the
    plan's orders cannot be kept, or its conflict model does not fit in memory (the instance
    is written, no solution); 1 the executed plan failed verification (internal error; the
    instance is written)."""
    from ...planners.verify import verify

    for target in (args.output, args.solution):
        refuse_overwrite_dir(target)
    if args.solution == "-" and (args.output or "-") == "-":
        raise UsageError("import mapf-plan: --solution - needs -o FILE (both cannot go to stdout)")
    imported, data = import_checked(
        import_mapf_plan, args, args.map, args.plan, args.scen, source=args.plan
    )
    instance = imported.instance
    write_json(data, args.output or "-")  # before the execution, which may not fit in memory
    execution, failure = None, ""
    if args.solution:
        try:
            execution = execute_plan(imported, args.slice_factor, args.execution)
        except MemoryError:
            failure = (
                f"out of memory executing the plan (the boxes of --slice-factor "
                f"{args.slice_factor:g})"
            )
        else:
            failure = execution.reason
    plan = imported.plan
    summary = (
        f"{wrote(args.output)}{instance.name}, {instance.n} robots, "
        f"{len(instance.obstacles)} obstacles, {plan.format} plan makespan {plan.makespan} steps (soc {plan.soc})"
    )
    code = 0
    if args.solution:
        if execution is None or not execution.ok:
            print(
                f"stsf: import mapf-plan: {instance.name}: {failure}; no solution written",
                file=sys.stderr,
            )
            code = 3
        else:
            solution = executed_result(execution).to_solution(instance, PLANNER_NAME)
            report = verify(instance, solution)
            if not report.valid:
                print(
                    f"stsf: import mapf-plan: the executed plan failed verification: "
                    f"{report.errors[0]}",
                    file=sys.stderr,
                )
                code = 1
            else:
                solution.save(args.solution)
                summary += (
                    f", executed ({execution.how}) R_A "
                    f"{solution.actuation_time:.6g} s "
                    f"(R_C {solution.computation_time:.3g} s; plan "
                    f"{plan.makespan * imported.step_seconds:.6g} s at {imported.step_seconds:g} "
                    f"s/step)"
                )
    print(f"{summary}, {imported.seconds:.2f} s", file=sys.stderr)
    return code


SKYBRUSH_DESCRIPTION = """\
Build the transition between two static drone formations as Skybrush Studio imports them
("From static CSV file": one line a drone, Name,x_m,y_m,z_m[,Red,Green,Blue], an optional
header line starting with Name; metres, z up): the drones of FROM (names kept as robot ids)
fly straight lines to the points of TO. Both formations are checked: the same number of
drones, finite coordinates, every two drones at least the safety distance 2 x radius apart
(else exit 2 naming the two drones and their distance; nothing written). Colours go into
meta.colors: each drone's colour in FROM, or, when only TO has colours, the colour of the TO
point it flies to. Limits default to Skybrush Studio's safety check: proximity 3 m (radius
1.5 m), horizontal speed 10 m/s, vertical speed 2 m/s, acceleration 4 m/s^2; a drone's speed
limit along its line is the largest that keeps both speed limits for the line's direction."""


def add_skybrush(kinds) -> None:
    from ..instances.show import ASSIGNMENTS, IDLE_MODES

    p = kinds.add_parser(
        "skybrush",
        help="a transition between two Skybrush static formation CSV files",
        description=SKYBRUSH_DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("from_csv", metavar="FROM.csv", help="the formation the drones start in")
    p.add_argument("to_csv", metavar="TO.csv", help="the formation they fly to")
    p.add_argument(
        "--assignment",
        choices=ASSIGNMENTS,
        default="optimal",
        help="optimal (default): minimum total squared distance; fixed: each drone to the "
        "point of TO with its own name when both files hold the same names, else drone i "
        "(row i of FROM) to row i of TO",
    )
    _add_drone_limits(p)
    p.add_argument(
        "--idle",
        choices=IDLE_MODES,
        default="hold",
        help="where the drones go that TO has no point for (TO smaller than FROM): hold "
        "(stay; default), park (straight up or down to --park-altitude), land (down to z = 0)",
    )
    p.add_argument(
        "--park-altitude",
        type=float,
        metavar="Z",
        help="the altitude of the parking layer of --idle park, in m",
    )
    _add_fixed_paths_and_output(
        p,
        "straight lines only: no 'airspace' field, so no planner gives drones other paths",
        cmd_import_skybrush,
    )


def _add_fixed_paths_and_output(p: argparse.ArgumentParser, fixed_help: str, func) -> None:
    """What the path-choosing imports end with: `--fixed-paths` (the field that lets planners
    change paths left out), the output file and the command's handler."""
    p.add_argument("--fixed-paths", action="store_true", help=fixed_help)
    p.add_argument("-o", "--output", metavar="FILE", help="output file (default: stdout)")
    p.set_defaults(func=func)


def _add_drone_limits(p: argparse.ArgumentParser) -> None:
    """The drones' radius and limits (Skybrush's defaults)."""
    from ..instances.show import DEFAULT_RADIUS, SKYBRUSH_AMAX, SKYBRUSH_VMAX_H, SKYBRUSH_VMAX_V

    p.add_argument(
        "--radius",
        type=positive_float,
        default=DEFAULT_RADIUS,
        metavar="R",
        help=f"drone radius in m; the safety distance is 2 R (default {DEFAULT_RADIUS:g})",
    )
    p.add_argument(
        "--vmax-h",
        type=positive_float,
        default=SKYBRUSH_VMAX_H,
        metavar="V",
        help=f"horizontal speed limit in m/s (default {SKYBRUSH_VMAX_H:g})",
    )
    p.add_argument(
        "--vmax-v",
        type=positive_float,
        default=SKYBRUSH_VMAX_V,
        metavar="V",
        help=f"vertical speed limit in m/s (default {SKYBRUSH_VMAX_V:g})",
    )
    p.add_argument(
        "--vmax",
        type=positive_float,
        metavar="V",
        help="also cap the speed along every line at V m/s (default: no cap beyond "
        "--vmax-h and --vmax-v)",
    )
    p.add_argument(
        "--amax",
        type=positive_float,
        default=SKYBRUSH_AMAX,
        metavar="A",
        help=f"acceleration limit in m/s^2 (default {SKYBRUSH_AMAX:g})",
    )


def cmd_import_skybrush(args: argparse.Namespace) -> int:
    """Exit 0 with the instance written (a precedence cycle is named on stderr); 2 bad input,
    nothing written."""
    from ..instances.skybrush import import_skybrush

    refuse_overwrite_dir(args.output)
    imported, data = import_checked(import_skybrush, args, args.from_csv, args.to_csv)
    instance = imported.instance
    if imported.cycle:
        why = (
            "stsf-lns gives drones other paths in the airspace"
            if instance.airspace is not None
            else "planners that need an order may find no plan on these straight lines"
        )
        level = "note" if instance.airspace else "warning"
        warn_cycle("skybrush", level, instance, imported.cycle, "drones", why)
    still = instance.meta["show"].get("stationary", [])
    if still:
        print(
            f"stsf: import skybrush: note: {len(still)} drone(s) keep their point (e.g. "
            f"{still[0]!r}): each hops 1 mm up, since a path needs a positive length",
            file=sys.stderr,
        )
    write_json(data, args.output or "-")
    how = args.assignment + (f" by {imported.fixed_by}" if imported.fixed_by else "")
    colors = f"colours from {imported.colors_from}" if imported.colors_from else "no colours"
    print(
        f"{wrote(args.output)}{instance.name}, {instance.n} drones, assignment {how}, {colors}, "
        f"static bound {instance.static_bound():.6g} s",
        file=sys.stderr,
    )
    return 0

"""`stsf simulate INSTANCE SOLUTION --delays SPEC [--policy P] [--seed N] -o EXECUTED`: a plan
executed in continuous time under holds (execution/simulate.py), written as an ordinary
solution with the holds it applied (`delays`) and who waited for whom (`waits`), verified."""

from __future__ import annotations

import argparse
import sys

from ..errors import UsageError
from .common import EXIT_INVALID, EXIT_OK, add_plan_files, parser_for, refuse_overwrite_dir

DESCRIPTION = """\
Execute a plan in continuous time while robots are held, and write the executed trajectories as
a solution that `stsf verify` checks (its holds included). SPEC is a comma-separated list of
ROBOT@ARC:SECONDS (the robot, reaching ARC metres along its path, is held there at rest for
SECONDS) and random:p=P,min=A,max=B (each robot, with probability P, held once at a uniformly
drawn arc for a uniform A-B seconds; drawn with --seed). Policies: clock (the plan's timetable,
nobody reacts: expect collisions), dependencies (the plan's dependency graph: collision-free by
construction), reorder (the graph, and a robot that waits at a box for one that has not reached
it yet may go first where that stays safe and it would otherwise wait long)."""


def add_command(sub) -> None:
    p = parser_for(sub, "simulate", text=DESCRIPTION)
    add_plan_files(p)
    p.add_argument("--delays", required=True, metavar="SPEC", help="the holds (see above)")
    p.add_argument(
        "--policy",
        choices=("clock", "dependencies", "reorder"),
        default="dependencies",
        help="how the robots react (default dependencies)",
    )
    p.add_argument("--seed", type=int, default=0, metavar="N", help="seed of random holds (0)")
    p.add_argument(
        "--graph",
        metavar="FILE",
        help="policy dependencies: execute this dependency graph (stsf export dependencies) "
        "instead of the plan's own",
    )
    p.add_argument("-o", "--output", required=True, metavar="EXECUTED", help="solution to write")
    p.set_defaults(func=cmd_simulate)


def cmd_simulate(args: argparse.Namespace) -> int:
    """Exit 0 with the executed plan written (under clock also when it collides: that is its
    result); 1 if an execution of dependencies or reorder failed verification (a bug); 2 bad
    input, nothing written."""
    from ...execution.delays import DelaySpecError, check_holds, parse_delays
    from ...execution.dependencies import DependencyGraph
    from ...execution.simulate import LegsNotSimulated, simulate
    from ...planners.verify import followed_instance, verify
    from .export import read_plan

    refuse_overwrite_dir(args.output)
    if args.graph is not None and args.policy != "dependencies":
        raise UsageError("simulate: --graph is the graph of policy dependencies")
    instance, solution, trajectories = read_plan(args, "simulate")
    followed = followed_instance(instance, trajectories)
    try:
        holds = parse_delays(args.delays, followed, seed=args.seed)
    except DelaySpecError as exc:
        raise UsageError(f"simulate: --delays: {exc}") from None
    graph = None if args.graph is None else DependencyGraph.load(args.graph, instance)
    try:
        execution = simulate(instance, trajectories, holds, args.policy, graph=graph)
    except LegsNotSimulated as exc:
        raise UsageError(f"simulate: {exc}") from None
    executed = execution.to_solution(solution)
    report = verify(instance, executed)
    errors = check_holds(followed, executed.trajectories, executed.extras["delays"])
    executed.save(args.output)
    planned = solution.actuation_time or 0.0
    print(
        f"{instance.name} {args.policy}: {len(holds)} holds ({sum(h.duration for h in holds):.6g} "
        f"s), R_A {execution.actuation_time:.6g} s (planned {planned:.6g} s, x "
        f"{execution.actuation_time / planned if planned else float('nan'):.4f}), simulated in "
        f"{execution.stats['simulation_seconds']:.3f} s (dependency graph "
        f"{execution.stats.get('graph_seconds', 0.0):.3f} s); wrote {args.output}",
        file=sys.stderr,
    )
    print(f"  verify: {report.summary()}; {report.separation_text()}", file=sys.stderr)
    for error in errors[:5]:
        print(f"  {error}", file=sys.stderr)
    if args.policy != "clock" and (not report.valid or errors):
        return EXIT_INVALID
    return EXIT_OK

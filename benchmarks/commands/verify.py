"""`stsf verify INSTANCE SOLUTION`: the continuous-time check of a solution, and how close the
robots came (the minimum separation, as a fraction of the safety distance)."""

from __future__ import annotations

import argparse
import sys

from ..argtypes import positive_float
from ..errors import UsageError
from .common import EXIT_INVALID, EXIT_OK, add_plan_files, parser_for


def cmd_verify(args: argparse.Namespace) -> int:
    from ...planners.base import Solution
    from ...planners.instance import Instance
    from ...planners.verify import verify

    if args.instance == "-" and args.solution == "-":
        raise UsageError("verify: only one of INSTANCE and SOLUTION can be '-'")
    instance = Instance.load(args.instance)
    solution = Solution.load(args.solution)
    if solution.instance and solution.instance != instance.name:
        print(
            f"stsf: verify: warning: solution is for {solution.instance!r}, "
            f"instance is {instance.name!r}",
            file=sys.stderr,
        )
    report = verify(instance, solution, tol=args.tol)
    if "delays" in solution.extras and report.motion_checked:
        _check_delays(instance, solution, report)
    print(report.summary())
    print(f"  {report.separation_text()}")
    for err in report.errors[1:10]:
        print(f"  {err}")
    return EXIT_OK if report.valid else EXIT_INVALID


def _check_delays(instance, solution, report) -> None:
    """An executed plan's holds (`delays`, from `stsf simulate`): each robot at rest at its arc
    for the whole hold; a failed hold makes the solution invalid."""
    from ...execution.delays import check_holds
    from ...planners.verify import followed_instance

    by_id = {t.id: t for t in solution.trajectories}
    trajectories = [by_id[r.id] for r in instance.robots]
    errors = check_holds(
        followed_instance(instance, trajectories), trajectories, solution.extras["delays"]
    )
    if errors:
        report.valid = False
        report.errors[:0] = errors


def add_command(sub) -> None:
    v = parser_for(sub, "verify")
    add_plan_files(v)
    v.add_argument("--tol", type=positive_float, default=1e-6, help="tolerance (m, m/s)")
    v.set_defaults(func=cmd_verify)

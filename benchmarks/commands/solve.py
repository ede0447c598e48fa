"""`stsf solve INSTANCE --planner P`: one planner on one instance, the plan verified."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from ...planners.stopping import STOP_RULES
from ..argtypes import byte_size, json_literal, key_value, positive_float, positive_int
from ..errors import UsageError
from .common import EXIT_INVALID, EXIT_NO_PLAN, EXIT_OK, parser_for, refuse_overwrite_dir


def planner_options(args: argparse.Namespace) -> dict[str, Any]:
    options: dict[str, Any] = {}
    for key in ("time_limit", "threads", "gap", "iterations", "seed", "stop", "memory_limit"):
        value = getattr(args, key, None)
        if value is not None:
            options[key] = value
    for key, value in args.option or []:
        options[key.replace("-", "_")] = json_literal(value)
    return options


def solve_planner(name: str, options: dict[str, Any]):
    """The registry's planner for `solve`, its errors as usage errors that name the flags."""
    from ...planners.registry import PlannerOptionError, PlannerUnavailable, build_planner

    try:
        return build_planner(name, **options)
    except PlannerUnavailable as exc:
        raise UsageError(f"solve: {exc}") from None
    except PlannerOptionError as exc:
        if exc.option is None:
            raise UsageError(f"solve: {exc}") from None
        flag = "--" + exc.option.replace("_", "-")
        if exc.option == "stop":
            raise UsageError(f"solve: {exc}; it does not take --stop") from None
        raise UsageError(
            f"solve: planner {name!r} does not take {flag} (takes: {', '.join(exc.accepted)})"
        ) from None


def cmd_solve(args: argparse.Namespace) -> int:
    from ...planners.instance import InputError, Instance
    from ...planners.run import run_and_verify

    instance = Instance.load(args.instance)
    planner = solve_planner(args.planner, planner_options(args))
    hint = None
    if args.hint is not None:
        from ...planners.base import Solution

        if not planner.accepts_hint:
            raise UsageError(
                f"solve: planner {args.planner!r} does not start from a hint (--hint); "
                "stsf-lns does"
            )
        hint = Solution.load(args.hint)
    if args.output and args.output != "-":
        refuse_overwrite_dir(args.output)
    try:
        record = run_and_verify(
            planner, instance, name=args.planner, hint=hint, check=not args.no_verify
        )
    except InputError as exc:  # a hint of another instance
        raise UsageError(f"solve: --hint {args.hint}: {exc}") from None
    solution = record.solution()
    summary_stream = sys.stderr if args.output == "-" else sys.stdout
    ra, rc, rt = solution.actuation_time, solution.computation_time, solution.response_time
    line = (
        f"{instance.name} {args.planner}: status {solution.status.value}, "
        f"R_C {_fmt(rc)} s, R_A {_fmt(ra)} s, R_T {_fmt(rt)} s"
    )
    if solution.lower_bound is not None:
        line += f", bound {_fmt(solution.lower_bound)} s"
    if not solution.status.has_plan:
        message = record.result.message
        print(line + (f" ({message})" if message else ""), file=summary_stream)
        return EXIT_NO_PLAN
    print(line, file=summary_stream)
    if not args.no_verify and not record.valid:
        error = record.errors[0] if record.errors else "no actuation time"
        print(f"stsf: solve: the plan failed verification: {error}", file=sys.stderr)
        return EXIT_INVALID
    if args.output:
        solution.save(args.output)
    return EXIT_OK


def _fmt(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.6g}"


def _add_planner_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--time-limit", type=positive_float, metavar="S", help="planner time limit")
    p.add_argument("--threads", type=positive_int, metavar="T", help="solver threads (default 1)")
    p.add_argument(
        "--gap", type=float, metavar="G", help="relative optimality gap (exact planners)"
    )
    p.add_argument("--iterations", type=positive_int, metavar="K", help="iterations (stsf-k)")
    p.add_argument("--seed", type=int, metavar="N", help="random seed of the planner")
    p.add_argument(
        "--memory-limit",
        type=byte_size,
        metavar="SIZE",
        help="memory the conflict model may take (16G, 512M, ...; default 16 GiB or three "
        "quarters of the machine's memory): a larger instance is refused before it is built",
    )
    p.add_argument(
        "--stop",
        choices=STOP_RULES,
        metavar="RULE",
        help="stopping rule of an anytime planner: lemma1 (stsf-n's default), rt (stsf-lns's "
        "default: stop when more computation no longer pays in R_T), limit (run to the limit)",
    )
    p.add_argument(
        "--option",
        type=key_value,
        action="append",
        metavar="KEY=VALUE",
        help="any other constructor parameter of the planner (repeatable)",
    )


def add_command(sub) -> None:
    s = parser_for(sub, "solve")
    s.add_argument("instance", help="instance file, or - for stdin")
    s.add_argument("--planner", "-p", required=True)
    s.add_argument("-o", "--output", metavar="FILE", help="solution file (- for stdout)")
    s.add_argument("--no-verify", action="store_true", help="skip verifying the plan")
    s.add_argument(
        "--hint",
        metavar="SOL",
        help="a solution of this instance to start from (e.g. from `stsf import mapf-plan "
        "--solution`; planners that take one: stsf-lns)",
    )
    _add_planner_flags(s)
    s.set_defaults(func=cmd_solve)

"""The `stsf` command line.

Exit codes: 0 success; 1 `verify` found the solution invalid; 2 bad input or usage (one line on
stderr, nothing written); 3 the planner found no plan.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from stsf.planners.stopping import STOP_RULES

from .argtypes import json_literal, key_value, positive_float, positive_int
from .errors import UsageError

EXIT_OK, EXIT_INVALID, EXIT_USAGE, EXIT_NO_PLAN = 0, 1, 2, 3

# Modules defining further subcommands: each has `add_command(subparsers)`.
COMMAND_MODULES: tuple[str, ...] = (
    "stsf.benchmarks.harness.bench_core",
    "stsf.benchmarks.harness.bench_exact",
    "stsf.benchmarks.harness.bench_stsf",
    "stsf.benchmarks.demo",
    "stsf.benchmarks.harness.sweep",
    "stsf.benchmarks.harness.regression",
    "stsf.benchmarks.plots.report",
    "stsf.benchmarks.plots.animate",
    "stsf.benchmarks.plots.diagram",
    "stsf.benchmarks.instances.mapimport",
    "stsf.benchmarks.harness.bench_import",
    "stsf.benchmarks.harness.bench_rt",
)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, no usage dump
        raise UsageError(f"{self.prog}: {message}")


# ----------------------------------------------------------------------------- commands


def cmd_generate(args: argparse.Namespace) -> int:
    from stsf.benchmarks.instances.generate import GenerationError, generate

    params = dict(args.param or [])
    if args.field is not None:
        params["field"] = args.field
    if args.pattern is not None:
        params["pattern"] = args.pattern
    try:
        instance = generate(args.family, args.robots, args.seed, args.allow_deadlocks, **params)
    except GenerationError as exc:
        raise UsageError(f"generate: {exc}") from None
    _refuse_overwrite_dir(args.output)
    instance.save(args.output or "-")
    if args.output:
        print(f"wrote {args.output}: {instance.name}, {instance.n} robots", file=sys.stderr)
    return EXIT_OK


def _refuse_overwrite_dir(output: str | None) -> None:
    if output and output != "-" and Path(output).is_dir():
        raise UsageError(f"{output}: is a directory")


def planner_options(args: argparse.Namespace) -> dict[str, Any]:
    options: dict[str, Any] = {}
    for key in ("time_limit", "threads", "gap", "iterations", "seed", "stop"):
        value = getattr(args, key, None)
        if value is not None:
            options[key] = value
    for key, value in args.option or []:
        options[key.replace("-", "_")] = json_literal(value)
    return options


def build_planner(name: str, options: dict[str, Any]):
    """The registry's planner for `solve`, its errors as usage errors that name the flags."""
    from stsf.planners.registry import PlannerOptionError, PlannerUnavailable, build_planner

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
    from stsf.planners.instance import InputError, Instance
    from stsf.planners.verify import verify

    instance = Instance.load(args.instance)
    planner = build_planner(args.planner, planner_options(args))
    hint = None
    if args.hint is not None:
        from stsf.planners.base import Solution

        if not planner.accepts_hint:
            raise UsageError(
                f"solve: planner {args.planner!r} does not start from a hint (--hint); "
                "stsf-lns does"
            )
        hint = Solution.load(args.hint)
    if args.output and args.output != "-":
        _refuse_overwrite_dir(args.output)
    try:
        result = planner.plan(instance, hint=hint)
    except InputError as exc:  # a hint of another instance
        raise UsageError(f"solve: --hint {args.hint}: {exc}") from None
    solution = result.to_solution(instance, args.planner)
    summary_stream = sys.stderr if args.output == "-" else sys.stdout
    ra, rc, rt = solution.actuation_time, solution.computation_time, solution.response_time
    line = (
        f"{instance.name} {args.planner}: status {solution.status.value}, "
        f"R_C {_fmt(rc)} s, R_A {_fmt(ra)} s, R_T {_fmt(rt)} s"
    )
    if solution.lower_bound is not None:
        line += f", bound {_fmt(solution.lower_bound)} s"
    if not solution.status.has_plan:
        print(line + (f" ({result.message})" if result.message else ""), file=summary_stream)
        return EXIT_NO_PLAN
    if not args.no_verify:
        report = verify(instance, solution)
        if not report.valid:
            print(line, file=summary_stream)
            print(f"stsf: solve: the plan failed verification: {report.errors[0]}", file=sys.stderr)
            return EXIT_INVALID
    print(line, file=summary_stream)
    if args.output:
        solution.save(args.output)
    return EXIT_OK


def _fmt(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.6g}"


def cmd_verify(args: argparse.Namespace) -> int:
    from stsf.planners.base import Solution
    from stsf.planners.instance import Instance
    from stsf.planners.verify import verify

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
    print(report.summary())
    for err in report.errors[1:10]:
        print(f"  {err}")
    return EXIT_OK if report.valid else EXIT_INVALID


def cmd_planners(args: argparse.Namespace) -> int:
    """Built-in planners, then plugins (entry points `stsf.planners`), then rejected plugins.

    A plugin is imported here to tell whether it works: one that does not is listed as not
    installed with its error. Exit code 0 whatever the plugins do."""
    from stsf.planners.registry import get_spec, planner_names, rejected_plugins

    lines = []
    for name in planner_names():
        spec = get_spec(name)
        reason = spec.unavailable()
        if reason is None:
            rules = spec.load().stop_rules
            stop = f" [stop: {', '.join(rules)}]" if rules else ""
            lines.append((name, "installed", spec.summary() + stop))
        elif spec.is_plugin:
            lines.append((name, "not installed", f"plugin {spec.distribution}: {reason}"))
        else:
            lines.append((name, "not installed", f"{spec.description} ({reason})"))
    lines += [(r.name, "rejected", r.reason) for r in rejected_plugins()]
    width = max([12, *(len(name) for name, _, _ in lines)])
    for name, state, text in lines:
        print(f"{name:<{width}} {state:<14} {text}")
    return EXIT_OK


# ----------------------------------------------------------------------------- parser


def _add_planner_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--time-limit", type=positive_float, metavar="S", help="planner time limit")
    p.add_argument("--threads", type=positive_int, metavar="T", help="solver threads (default 1)")
    p.add_argument(
        "--gap", type=float, metavar="G", help="relative optimality gap (exact planners)"
    )
    p.add_argument("--iterations", type=positive_int, metavar="K", help="iterations (stsf-k)")
    p.add_argument("--seed", type=int, metavar="N", help="random seed of the planner")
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


def _generate_family(text: str) -> str:
    from stsf.benchmarks.instances.generate import FAMILIES

    if text == "movingai":
        raise argparse.ArgumentTypeError(
            "movingai is not a generator family: import a map with `stsf import movingai MAP "
            "--agents N [--scen FILE]`, or sweep maps with `stsf bench --family movingai "
            "--param map=FILE`"
        )
    if text not in FAMILIES:
        raise argparse.ArgumentTypeError(
            f"invalid choice: {text!r} (choose from {', '.join(sorted(FAMILIES))})"
        )
    return text


def build_parser() -> argparse.ArgumentParser:
    from stsf import __version__
    from stsf.benchmarks.instances.generate import FAMILIES

    parser = _Parser(prog="stsf", description="Path-time coordination of many robots.")
    parser.add_argument("--version", action="version", version=f"stsf {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    g = sub.add_parser("generate", help="generate an instance (stsf-instance/1)")
    g.add_argument(
        "family",
        type=_generate_family,
        metavar="FAMILY",
        help=f"instance family: {', '.join(sorted(FAMILIES))} (MovingAI maps: stsf import movingai)",
    )
    g.add_argument("--robots", "-n", type=positive_int, required=True, metavar="N")
    g.add_argument("--seed", "-s", type=int, default=1, metavar="S")
    g.add_argument("-o", "--output", metavar="FILE", help="output file (default: stdout)")
    g.add_argument(
        "--allow-deadlocks", action="store_true", help="do not guarantee sequential feasibility"
    )
    g.add_argument("--field", type=positive_float, metavar="M", help="field side in metres")
    g.add_argument("--pattern", metavar="P", help="formation pattern: grid, circle, ring, text")
    g.add_argument(
        "--param",
        type=key_value,
        action="append",
        metavar="KEY=VALUE",
        help="family parameter, e.g. radius=0.2,0.4 (repeatable)",
    )
    g.set_defaults(func=cmd_generate)

    s = sub.add_parser("solve", help="solve an instance with one planner")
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

    v = sub.add_parser("verify", help="verify a solution in continuous time")
    v.add_argument("instance")
    v.add_argument("solution")
    v.add_argument("--tol", type=positive_float, default=1e-6, help="tolerance (m, m/s)")
    v.set_defaults(func=cmd_verify)

    pl = sub.add_parser("planners", help="list planners and whether each back end is installed")
    pl.set_defaults(func=cmd_planners)

    import importlib

    for module in COMMAND_MODULES:  # each adds its own subcommand(s)
        importlib.import_module(module).add_command(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    from stsf.planners.instance import InputError

    try:
        args = build_parser().parse_args(argv)
        return int(args.func(args) or 0)
    except (UsageError, InputError) as exc:
        print(f"stsf: {exc}" if not str(exc).startswith("stsf") else str(exc), file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("stsf: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())

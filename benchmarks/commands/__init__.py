"""The `stsf` commands: one module per command, each the command-line wiring of library code.

A command module parses its arguments (`add_command(subparsers)` adds its parser through
`parser_for`), calls the library (instances, harness, plots, the hub), and turns the library's
errors (`InputError`, `ParameterError`, the registry's) into one-line usage errors that name
the flags, and its outcome into an exit code. `COMMANDS` lists every command with its module and
its help line, so that `stsf` imports only the module of the command it runs (`stsf --help`
imports none of them). A new command is a module here and a line in `COMMANDS`.
"""

from __future__ import annotations

import argparse
import importlib
import inspect
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..errors import ParameterError, UsageError

EXIT_OK, EXIT_INVALID, EXIT_USAGE, EXIT_NO_PLAN = 0, 1, 2, 3

# name -> (module in this package, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "generate": ("generate", "generate an instance (stsf-instance/1)"),
    "solve": ("solve", "solve an instance with one planner"),
    "verify": ("verify", "verify a solution in continuous time"),
    "planners": ("planners", "list planners, whether each back end is installed, and plugins"),
    "import": ("imports", "import instances from other formats (movingai, mapf-plan, skybrush)"),
    "export": (
        "export",
        "export a solution to other formats (skybrush: a zipped-CSV show; dependencies: the "
        "plan's dependency graph)",
    ),
    "simulate": (
        "simulate",
        "execute a plan under delays (policies clock, dependencies, reorder), verified",
    ),
    "show": ("show", "plan a whole drone show from a storyboard; write one zipped-CSV show"),
    "bench": (
        "bench",
        "run a benchmark sweep: planners x instances, rows to CSV + JSONL (resumable)",
    ),
    "report": ("report", "figures (Fig. 5, Fig. 1, performance profiles) and a summary table"),
    "animate": ("animate", "animate a solution (GIF)"),
    "diagram": ("diagram", "coordination diagram of two robots of a solution"),
    "demo": ("demo", "the default job: compare every planner on a small suite"),
    "baseline": (
        "baseline",
        "check plans against the recorded reference R_A (or --refresh them)",
    ),
    "bench-core": ("bench_core", "benchmark conflict-model construction (paper family)"),
    "bench-stsf": ("bench_stsf", "STSF speed and quality figures (issue 3)"),
    "bench-exact": ("bench_exact", "benchmark the exact planners (milp, cpsat)"),
    "bench-import": (
        "bench_import",
        "benchmark MovingAI map import (both path modes), optionally solve",
    ),
    "bench-scale": (
        "bench_scale",
        "the default pipeline at 1,000-10,000 robots on large maps against LaCAM3 (peak memory)",
    ),
    "bench-robust": (
        "bench_robust",
        "robustness to delays: plans executed under holds per policy, rows to CSV (resumable)",
    ),
    "bench-rt": (
        "bench_rt",
        "oracle regret of the rt stopping rule: each planner with stop=rt and stop=limit",
    ),
}


class Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, no usage dump
        raise UsageError(f"{self.prog}: {message}")


def parser_for(sub: argparse._SubParsersAction, name: str, **kwargs) -> argparse.ArgumentParser:
    """The subparser of command `name`, with its help line from `COMMANDS`."""
    return sub.add_parser(name, help=COMMANDS[name][1], **kwargs)


def add_plan_files(p: argparse.ArgumentParser) -> None:
    """The INSTANCE and SOLUTION arguments of a command that reads a plan (either may be '-',
    standard input, not both)."""
    p.add_argument("instance", metavar="INSTANCE", help="instance file (stsf-instance/1; - stdin)")
    p.add_argument(
        "solution", metavar="SOLUTION", help="solution file of the instance (stsf-solution/1)"
    )


def cli_flag(parameter: str) -> str:
    """The flag of a library parameter: `time_limit` -> `--time-limit` (a command module may
    define its own `flag_of(parameter)` where its flags differ)."""
    return "--" + parameter.replace("_", "-")


def call_with_flags(func: Callable[..., Any], args: argparse.Namespace, *positional: Any) -> Any:
    """`func(*positional, **options)` with each further parameter of `func` that the parsed
    arguments hold (a flag's dest is the library parameter it sets, as `cli_flag` spells it);
    the others keep their defaults."""
    names = list(inspect.signature(func).parameters)[len(positional) :]
    return func(*positional, **{name: getattr(args, name) for name in names if hasattr(args, name)})


def parameter_message(command: str, exc: ParameterError) -> str:
    """A library's `ParameterError` in the words of `command`: the flag, then the detail."""
    if exc.parameter is None or command not in COMMANDS:
        return str(exc)
    module = importlib.import_module(f"{__name__}.{COMMANDS[command][0]}")
    return f"{getattr(module, 'flag_of', cli_flag)(exc.parameter)}: {exc.detail}"


def refuse_overwrite_dir(output: str | None) -> None:
    if output and output != "-" and Path(output).is_dir():
        raise UsageError(f"{output}: is a directory")

"""What the command modules share: exit codes, the one-line parser, the plan-file arguments,
and the words in which a library's `ParameterError` reaches the user (the flag it names)."""

from __future__ import annotations

import argparse
import importlib
import inspect
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..errors import ParameterError, UsageError
from .catalog import COMMANDS

EXIT_OK, EXIT_INVALID, EXIT_USAGE, EXIT_NO_PLAN = 0, 1, 2, 3


class Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, no usage dump
        raise UsageError(f"{self.prog}: {message}")


def parser_for(
    sub: argparse._SubParsersAction, name: str, text: str | None = None, **kwargs
) -> argparse.ArgumentParser:
    """The subparser of command `name`, with its help line from `COMMANDS`; `text`: a
    description laid out by hand (its line breaks kept in --help)."""
    if text is not None:
        kwargs.update(description=text, formatter_class=argparse.RawDescriptionHelpFormatter)
    return sub.add_parser(name, help=COMMANDS[name][1], **kwargs)


def add_plan_files(
    p: argparse.ArgumentParser, output: str | None = None, output_help: str = ""
) -> None:
    """The INSTANCE and SOLUTION arguments of a command that reads a plan (either may be '-',
    standard input, not both); with `output` (its metavar), the file it writes, `-o`."""
    p.add_argument("instance", metavar="INSTANCE", help="instance file (stsf-instance/1; - stdin)")
    p.add_argument(
        "solution", metavar="SOLUTION", help="solution file of the instance (stsf-solution/1)"
    )
    if output is not None:
        p.add_argument("-o", "--output", required=True, metavar=output, help=output_help)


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
    module = importlib.import_module(f"{__package__}.{COMMANDS[command][0]}")
    return f"{getattr(module, 'flag_of', cli_flag)(exc.parameter)}: {exc.detail}"


def refuse_overwrite_dir(output: str | None) -> None:
    if output and output != "-" and Path(output).is_dir():
        raise UsageError(f"{output}: is a directory")


def add_dry_run(p: argparse.ArgumentParser) -> None:
    """`--dry-run`: the command's front half (inputs read and validated, the runs listed) and no
    run, nothing written."""
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="validate everything and print the runs (instances generated or imported, "
        "planners and options checked, the results file read); run and write nothing",
    )


def print_sweep_dry_run(
    jobs_or_spec: Any,
    output: str | Path,
    workers: int | None = None,
    executor: str = "local",
    scheduler: str | None = None,
) -> None:
    """The runs a sweep would make, one line each (`todo` or `done`: already in `output`)."""
    from ..harness.sweep import finished_keys, sweep_jobs

    job_list, workers = sweep_jobs(jobs_or_spec, executor, workers, scheduler)
    done = finished_keys(output, job_list)
    for job in job_list:
        options = " ".join(f"{k}={v}" for k, v in sorted(job.options.items()))
        mark = "done" if job.key in done else "todo"
        print(f"{mark} {job.instance} {job.planner} {options}".rstrip())
    print(
        f"dry run: {len(job_list)} runs ({len(job_list) - len(done)} to run, {len(done)} in "
        f"{output}), {workers} at a time on {executor}; nothing run or written"
    )

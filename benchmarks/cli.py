"""The `stsf` command line: `stsf COMMAND ...` runs one of `commands.catalog.COMMANDS`.

Exit codes: 0 success; 1 `verify` found the solution invalid; 2 bad input or usage (one line on
stderr, nothing written); 3 the planner found no plan.

Only the module of the command that runs is imported: the top-level parser lists every command
(with its help line from the table), and the chosen command's module adds its own arguments.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from ..planners.conflicts import ModelTooLarge
from ..planners.instance import InputError
from ..planners.registry import PlannerOptionError, PlannerUnavailable
from .commands.catalog import COMMANDS
from .commands.common import EXIT_OK, EXIT_USAGE, Parser, parameter_message
from .errors import ParameterError, UsageError


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser: every command listed, the arguments of `command` (all of them if None)."""
    from stsf import __version__

    parser = Parser(prog="stsf", description="Path-time coordination of many robots.")
    parser.add_argument("--version", action="version", version=f"stsf {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for name, (module, help_line) in COMMANDS.items():
        if command is None or name == command:
            importlib.import_module(f".commands.{module}", __package__).add_command(sub)
        else:
            sub.add_parser(name, help=help_line, add_help=False)
    return parser


def _command_of(argv: Sequence[str]) -> str | None:
    """The command word of `argv` (the first argument that is no option), if it is one."""
    for arg in argv:
        if not arg.startswith("-"):
            return arg if arg in COMMANDS else None
    return None


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    command = _command_of(argv)
    try:
        # no known command word: "" builds the listing only (help, version, the error)
        args = build_parser(command or "").parse_args(argv)
        return int(args.func(args) or 0)
    except (UsageError, InputError) as exc:  # their messages name the command or the file
        message = str(exc)
        print(message if message.startswith("stsf") else f"stsf: {message}", file=sys.stderr)
        return EXIT_USAGE
    except ParameterError as exc:  # a library's: the command names its flag
        print(f"stsf: {command}: {parameter_message(command or '', exc)}", file=sys.stderr)
        return EXIT_USAGE
    except (PlannerUnavailable, PlannerOptionError) as exc:  # the registry's
        print(f"stsf: {command}: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except ModelTooLarge as exc:  # refused before it was built (--memory-limit)
        print(f"stsf: {command}: {exc} (see --memory-limit)", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("stsf: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())

"""`stsf generate FAMILY --robots N`: one generated instance (instances/generate.py)."""

from __future__ import annotations

import argparse
import sys

from ..argtypes import key_value, positive_float, positive_int
from ..errors import UsageError
from ..instances.generate import FAMILIES
from .common import EXIT_OK, parser_for, refuse_overwrite_dir

SHOW_FLAGS = ("from", "to", "assignment", "history")
FAMILY_NAMES = ", ".join(sorted(FAMILIES))
FAMILY_HELP = f"instance family: {FAMILY_NAMES} (MovingAI maps: stsf import movingai)"


def cmd_generate(args: argparse.Namespace) -> int:
    from ..instances.generate import GenerationError, generate

    params = dict(args.param or [])
    if args.field is not None:
        params["field"] = args.field
    if args.pattern is not None:
        params["pattern"] = args.pattern
    for flag in SHOW_FLAGS:  # the show family's flags are its parameters of the same name
        value = getattr(args, flag)
        if value is not None:
            if args.family != "show":
                raise UsageError(f"generate: --{flag} is a flag of the show family only")
            params[flag] = value
    try:
        instance = generate(args.family, args.robots, args.seed, args.allow_deadlocks, **params)
    except GenerationError as exc:
        raise UsageError(f"generate: {exc}") from None
    refuse_overwrite_dir(args.output)
    instance.save(args.output or "-")
    if args.output:
        print(f"wrote {args.output}: {instance.name}, {instance.n} robots", file=sys.stderr)
    return EXIT_OK


def _generate_family(text: str) -> str:
    if text == "movingai":
        raise argparse.ArgumentTypeError(
            "movingai is not a generator family: import a map with `stsf import movingai MAP "
            "--agents N [--scen FILE]`, or sweep maps with `stsf bench --family movingai "
            "--param map=FILE`"
        )
    if text not in FAMILIES:
        raise argparse.ArgumentTypeError(f"invalid choice: {text!r} (choose from {FAMILY_NAMES})")
    return text


def add_command(sub) -> None:
    g = parser_for(sub, "generate")
    g.add_argument("family", type=_generate_family, metavar="FAMILY", help=FAMILY_HELP)
    g.add_argument("--robots", "-n", type=positive_int, required=True, metavar="N")
    g.add_argument("--seed", "-s", type=int, default=1, metavar="S")
    g.add_argument("-o", "--output", metavar="FILE", help="output file (default: stdout)")
    g.add_argument(
        "--allow-deadlocks", action="store_true", help="do not guarantee sequential feasibility"
    )
    g.add_argument("--field", type=positive_float, metavar="M", help="field side in metres")
    g.add_argument("--pattern", metavar="P", help="formation pattern: grid, circle, ring, text")
    from ..instances.show import ASSIGNMENTS, FORMATIONS

    shapes = ", ".join(FORMATIONS)
    g.add_argument("--from", metavar="A", help=f"show: the formation drones start in ({shapes})")
    g.add_argument("--to", metavar="B", help="show: the formation they fly to")
    g.add_argument(
        "--assignment",
        choices=ASSIGNMENTS,
        help="show: optimal (default: minimum total squared distance) or fixed (drone i goes "
        "to point i: with --history ... --to grid, each drone back to its take-off spot)",
    )
    g.add_argument(
        "--history",
        metavar="F1,F2,...",
        help="show: formations flown before --from, the first first (drones listed in its "
        "order, optimal assignment each time), e.g. --history grid,sphere --from text",
    )
    g.add_argument(
        "--param",
        type=key_value,
        action="append",
        metavar="KEY=VALUE",
        help="family parameter, e.g. radius=0.2,0.4 (repeatable)",
    )
    g.set_defaults(func=cmd_generate)

"""`stsf diagram INSTANCE SOLUTION --pair I J -o OUT` (plots/diagram.py)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ...planners.base import Solution
from ...planners.conflicts import DEFAULT_SLICE_FACTOR, build_conflict_model
from ...planners.instance import Instance
from ..plots.animate import load_plan, name_mismatch_warning
from ..plots.diagram import busiest_pair, coordination_diagram, pair_boxes, resolve_robot
from .common import add_plan_files, parser_for


def add_command(sub) -> None:
    p = parser_for(sub, "diagram")
    add_plan_files(p, output="OUT.png", output_help="image to write")
    p.add_argument(
        "--pair",
        nargs=2,
        metavar=("I", "J"),
        help="robots by id or index (default: the pair with the most conflict boxes)",
    )
    p.add_argument(
        "--slice-factor",
        type=float,
        default=DEFAULT_SLICE_FACTOR,
        help=f"box slicing of the conflict model (default {DEFAULT_SLICE_FACTOR:g}, as planners)",
    )
    p.set_defaults(func=run_diagram)


def run_diagram(args: argparse.Namespace) -> int:
    from ..errors import UsageError

    out = Path(args.output)
    if out.suffix.lower() not in (".png", ".svg", ".pdf"):
        raise UsageError(f"diagram: {out}: use a .png, .svg or .pdf file name")
    if out.is_dir():
        raise UsageError(f"diagram: {out}: is a directory")
    if not args.slice_factor > 0:
        raise UsageError(f"diagram: --slice-factor must be > 0, got {args.slice_factor!r}")
    instance = Instance.load(args.instance)
    solution = Solution.load(args.solution)
    load_plan(instance, solution)  # no plan / wrong instance: one line, exit 2
    model = build_conflict_model(instance, slice_factor=args.slice_factor)
    if args.pair:
        i, j = (resolve_robot(instance, key) for key in args.pair)
    else:
        pair = busiest_pair(model)
        if pair is None:
            raise UsageError("diagram: no two robots of this instance conflict; give --pair I J")
        i, j = pair
    warning = name_mismatch_warning(instance, solution)
    if warning:
        print(f"stsf: diagram: warning: {warning}", file=sys.stderr)
    fig = coordination_diagram(instance, solution, i, j, model=model)
    n_boxes = len(pair_boxes(model, i, j))
    if n_boxes == 0:
        print(
            f"stsf: diagram: note: {instance.robots[i].id} and {instance.robots[j].id} share no "
            "conflict box (drawn anyway)",
            file=sys.stderr,
        )
    fig.savefig(out, dpi=130)
    print(
        f"wrote {out}: {instance.robots[i].id} vs {instance.robots[j].id}, {n_boxes} boxes",
        file=sys.stderr,
    )
    return 0

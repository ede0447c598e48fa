"""`stsf animate INSTANCE SOLUTION -o OUT.gif` (plots/animate.py)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from ...planners.base import Solution
from ...planners.instance import Instance
from ..errors import ParameterError
from ..plots.animate import (
    VIEWS,
    animate,
    formation_colors,
    frame_count,
    load_plan,
    name_mismatch_warning,
    resolve_view,
)
from .common import add_plan_files, parser_for


def add_command(sub) -> None:
    p = parser_for(sub, "animate")
    add_plan_files(p, output="OUT.gif", output_help="GIF file to write")
    p.add_argument("--fps", type=float, default=20.0, help="frames per second (default 20)")
    p.add_argument(
        "--duration",
        type=float,
        default=20.0,
        metavar="S",
        help="playback seconds for the whole plan (default 20)",
    )
    p.add_argument("--trail", action="store_true", help="draw the last second of each path")
    p.add_argument(
        "--dpi",
        type=int,
        default=80,
        help="resolution (default 80: 560 x 560 px in 2-D; 3-D projections 840 px wide)",
    )
    p.add_argument(
        "--view",
        choices=VIEWS,
        help="3-D instances: front (x-z) and top (x-y) projections side by side (the default), "
        "or a perspective from a fixed camera",
    )
    p.set_defaults(func=run_animate)


def run_animate(args: argparse.Namespace) -> int:
    from ..errors import UsageError

    out = Path(args.output)
    if out.suffix.lower() != ".gif":
        raise UsageError(f"animate: {out}: only GIF output is supported (use a .gif name)")
    if out.is_dir():
        raise UsageError(f"animate: {out}: is a directory")
    for name in ("fps", "duration", "dpi"):
        value = getattr(args, name)
        if not (value > 0 and math.isfinite(value)):
            raise UsageError(f"animate: --{name} must be > 0, got {value!r}")
    instance = Instance.load(args.instance)
    solution = Solution.load(args.solution)
    warning = name_mismatch_warning(instance, solution)
    load_plan(instance, solution)  # fail with a one-line error before the slow part
    try:
        resolve_view(instance, args.view)
    except ParameterError as exc:
        raise UsageError(f"animate: --view: {exc.detail}") from None
    formation_colors(instance)  # malformed meta.colors: the InputError, before the slow part
    if warning:
        print(f"stsf: animate: warning: {warning}", file=sys.stderr)
    frames = frame_count(args.fps, args.duration)
    if frames > 5000:
        raise UsageError(f"animate: {frames} frames is too many (lower --fps or --duration)")
    frames = animate(
        instance,
        solution,
        out,
        fps=args.fps,
        duration=args.duration,
        trail=args.trail,
        dpi=args.dpi,
        view=args.view,
    )
    print(f"wrote {out}: {frames} frames at {args.fps:g} fps", file=sys.stderr)
    return 0

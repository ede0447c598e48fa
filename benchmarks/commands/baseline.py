"""`stsf baseline [--refresh]`: the quality regression check (harness/regression.py)."""

from __future__ import annotations

import argparse
import sys

from ..argtypes import fraction, name_list, positive_int
from ..harness.regression import (
    DEFAULT_TOLERANCE,
    REFERENCE_FILE,
    RefreshError,
    check,
    installed_planners,
    load_reference,
    refresh,
)
from .common import parser_for

# ----------------------------------------------------------------------------- command line


def add_command(sub: argparse._SubParsersAction) -> None:
    p = parser_for(
        sub,
        "baseline",
        description="Exit 1 when a plan is invalid or R_A regressed beyond the tolerance.",
    )
    p.add_argument("--refresh", action="store_true", help="re-record the references")
    p.add_argument("--planners", type=name_list, metavar="A,B,...", help="default: all")
    p.add_argument(
        "--tolerance", type=fraction, default=DEFAULT_TOLERANCE, metavar="REL", help="0.01"
    )
    p.add_argument("--jobs", type=positive_int, metavar="J", help="parallel jobs")
    p.add_argument("--file", default=str(REFERENCE_FILE), metavar="PATH", help="reference file")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_baseline)


def cmd_baseline(args: argparse.Namespace) -> int:
    progress = not args.no_progress
    if args.refresh:
        try:
            changes = refresh(args.file, args.planners, args.jobs, progress)
        except RefreshError as exc:
            print(f"stsf: baseline: {exc}", file=sys.stderr)
            return 1
        for line in changes:
            print(line)
        print(f"wrote {args.file} ({len(changes)} changes)")
        return 0
    report = check(args.file, args.planners, args.tolerance, args.jobs, progress)
    for finding in report.findings:
        print(finding)
    for name in report.skipped:
        print(f"skipped: {name} (not installed)")
    if not args.planners:
        unrecorded = [
            n for n in installed_planners() if n not in load_reference(args.file)["planners"]
        ]
        if unrecorded:
            names = ",".join(unrecorded)
            print(f"not recorded yet: {names} (record: stsf baseline --refresh --planners {names})")
    failures = report.failures
    checked = ", ".join(report.checked) or "none"
    print(f"checked {checked}: {len(failures)} failures (tolerance {args.tolerance:g})")
    return 1 if failures else 0

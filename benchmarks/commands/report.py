"""`stsf report RESULTS -o DIR`: figures and a summary of a results file (plots/report.py)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..plots.report import write_report
from ..result_rows import load_rows, series_labels
from .common import parser_for


def add_command(sub) -> None:
    p = parser_for(sub, "report")
    p.add_argument("results", help="results file (CSV or JSONL with the schema columns)")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="output directory")
    p.add_argument(
        "--log",
        choices=("auto", "on", "off"),
        default="auto",
        help="log y axis of Fig. 5 (auto: when bar heights span more than 30x)",
    )
    p.add_argument(
        "--formats", default="png,svg", help="comma-separated figure formats (default png,svg)"
    )
    p.add_argument(
        "--reference",
        metavar="FILE",
        help="another tool's makespans (as for `stsf bench --reference`), for rows without one",
    )
    p.set_defaults(func=run_report)


def run_report(args: argparse.Namespace) -> int:
    from ..errors import UsageError

    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise UsageError(f"report: {out}: exists and is not a directory")
    formats = [f.strip().lower() for f in args.formats.split(",") if f.strip()]
    unknown = [f for f in formats if f not in ("png", "svg", "pdf")]
    if unknown or not formats:
        raise UsageError(f"report: unknown figure format(s) {unknown or args.formats!r}")
    from ..plots.report import is_robustness_file, robustness_table, write_robustness_report

    if is_robustness_file(args.results):  # `stsf bench-robust` rows: their own report
        written = write_robustness_report(args.results, out, formats=formats)
        print(f"wrote {len(written)} files to {out}/", file=sys.stderr)
        import csv

        with open(args.results, newline="") as handle:
            print(robustness_table(list(csv.DictReader(handle)), markdown=False))
        return 0
    rows = load_rows(args.results)
    if args.reference:
        from ..reference import attach, load_reference

        attach(rows, load_reference(args.reference))
    log = {"auto": None, "on": True, "off": False}[args.log]
    written = write_report(rows, out, formats=formats, log=log, source=args.results)
    print(f"wrote {len(written)} files to {out}/ from {len(rows)} rows:", file=sys.stderr)
    for path in written:
        print(f"  {path}", file=sys.stderr)
    from ..regret import REGRET_NOTE, regret_table

    regret = regret_table(rows)
    if regret:
        print(REGRET_NOTE)
        print(regret)
    from ..reference import reference_table

    against = reference_table(rows, series_labels(rows), markdown=False)
    if against:
        print(against)
    return 0

"""Another tool's results as a reference column: `stsf bench --reference FILE` and
`stsf report --reference FILE`.

A reference file is a CSV with one row per (map, scenario, agents): columns `map` (the `.map`
file name), `scen` (or `scenario`, the `.scen` file name), `agents` (or `n_robots`) and
`makespan`, optionally `solved` (rows with 0 give no reference) and `tool` (the reference's
name; default: the file's stem). `../shared/peers/lacam3-shared-maps.csv` (LaCAM3 on the shared
maps) is one. A map run whose map, scenario and robot count match a row gets its makespan in
the `reference` column (and the name in `reference_name`); the report then shows R_A /
reference per planner and path mode. With unit cells and vmax 1 m/s, a discrete planner's
makespan in steps is seconds of motion without acceleration, so the ratio compares like with
like on instances imported with the defaults.
"""

from __future__ import annotations

import csv
import math
import statistics
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..planners.instance import InputError, read_text
from .table import format_table

Key = tuple[str, str, int]


@dataclass(frozen=True)
class Reference:
    name: str
    makespans: dict[Key, float]
    source: str = ""

    def lookup(
        self, map_name: str | None, scenario: str | None, agents: int | None
    ) -> float | None:
        if not map_name or not scenario or agents is None:
            return None
        return self.makespans.get((Path(map_name).name, Path(scenario).name, int(agents)))


def load_reference(path: str | Path) -> Reference:
    """Read a reference CSV; a bad file is an `InputError` naming the file, line and field."""
    src = str(path)
    text = read_text(path)
    reader = csv.DictReader(text.splitlines())
    fields = set(reader.fieldnames or ())

    def column(*names: str) -> str:
        for name in names:
            if name in fields:
                return name
        raise InputError(f"{src}:1: the header needs a column {' or '.join(map(repr, names))}")

    map_col, scen_col = column("map"), column("scen", "scenario")
    agents_col, makespan_col = column("agents", "n_robots"), column("makespan")
    makespans: dict[Key, float] = {}
    tools: set[str] = set()
    for line, row in enumerate(reader, start=2):
        if "solved" in fields and row.get("solved", "").strip() in ("0", "false", "False"):
            continue
        try:
            agents = int(row[agents_col])
            makespan = float(row[makespan_col])
        except (TypeError, ValueError):
            raise InputError(
                f"{src}:{line}: '{agents_col}' must be an integer and '{makespan_col}' a number"
            ) from None
        if not (math.isfinite(makespan) and makespan > 0) or agents < 1:
            raise InputError(f"{src}:{line}: needs agents >= 1 and a makespan > 0")
        key = (Path(row[map_col]).name, Path(row[scen_col]).name, agents)
        if key in makespans:
            raise InputError(f"{src}:{line}: a second row for {key[0]}, {key[1]}, {agents} agents")
        makespans[key] = makespan
        if row.get("tool"):
            tools.add(row["tool"])
    if not makespans:
        raise InputError(f"{src}: no reference rows")
    name = tools.pop() if len(tools) == 1 else Path(path).stem
    return Reference(name, makespans, src)


def attach(rows: Iterable[dict[str, Any]], reference: Reference) -> int:
    """Fill `reference`/`reference_name` of rows that match and have none; returns how many."""
    count = 0
    for row in rows:
        if row.get("reference") is not None:
            continue
        value = reference.lookup(row.get("map"), row.get("scenario"), row.get("n_robots"))
        if value is not None:
            row["reference"], row["reference_name"] = value, reference.name
            count += 1
    return count


def series(row: Mapping[str, Any], label: str) -> str:
    """The series of the reference table: the planner's label and the path mode."""
    return f"{label} / {row['paths']}" if row.get("paths") else label


def ratios(
    rows: Sequence[Mapping[str, Any]], labels: Sequence[str]
) -> dict[tuple[str, str, int], list[float]]:
    """(map, series, N) -> R_A / reference of every row with a reference (inf without a valid
    plan: a failure counts as a failure)."""
    out: dict[tuple[str, str, int], list[float]] = defaultdict(list)
    for row, label in zip(rows, labels, strict=True):
        ref = row.get("reference")
        if ref is None:
            continue
        ra = row.get("actuation_time") if row.get("valid") else None
        value = ra / ref if ra is not None else math.inf
        out[(str(row.get("map") or ""), series(row, label), int(row["n_robots"]))].append(value)
    return out


def reference_table(
    rows: Sequence[Mapping[str, Any]], labels: Sequence[str], markdown: bool = True
) -> str:
    """Markdown (or text) table of R_A / reference per map, N and series, then per series over
    all rows: median, worst, share at or below 1; "" when no row has a reference."""
    by_cell = ratios(rows, labels)
    if not by_cell:
        return ""
    body = []
    for (map_name, label, n), values in sorted(
        by_cell.items(), key=lambda kv: (kv[0][0], kv[0][2], kv[0][1])
    ):
        body.append(
            [
                Path(map_name).stem,
                n,
                label,
                len(values),
                _num(statistics.median(values)),
                _num(max(values)),
            ]
        )
    overall: dict[str, list[float]] = defaultdict(list)
    for (_, label, _), values in by_cell.items():
        overall[label].extend(values)
    for label, values in sorted(overall.items()):
        share = sum(v <= 1.0 for v in values) / len(values)
        body.append(
            [
                "all",
                "",
                label,
                len(values),
                _num(statistics.median(values)),
                _num(max(values)) + f" ({share:.0%} <= 1)",
            ]
        )
    header = ["map", "N", "planner / paths", "runs", "median R_A / ref", "worst"]
    return format_table(header, body, markdown=markdown)


def _num(value: float) -> str:
    return "no plan" if math.isinf(value) else f"{value:.3f}"

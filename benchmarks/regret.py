"""The oracle regret of the `rt` stopping rule (issue 9), a metric over result rows.

A planner run with `stop=limit` to a long time limit records its anytime trace [[wall seconds,
best R_A], ...]; had it been stopped at the best moment, its response time would have been

    oracle R_T = min( min over the trace of (wall + R_A),  R_C + R_A of the final plan ).

The regret of the same series (planner and options but the rule: `results.series_labels`) run
with `stop=rt` on the same instance is R_T(rt) / oracle R_T - 1: 0 means the rule stopped at the
best moment the long run shows, 0.03 that it responded 3 % later than that. The oracle comes
from another run, so timing noise can make a regret slightly negative. A `stop=rt` run without
a valid plan, against a long run with one, has regret infinity. `stsf bench-rt` makes such rows;
`stsf report` shows the regret of any results file that has them.
"""

from __future__ import annotations

import math
import statistics
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from .result_rows import row_stop, series_labels
from .table import format_table


def oracle_response_time(row: Mapping[str, Any]) -> float | None:
    """min over the row's anytime trace of (wall + R_A), the final (R_C, R_A) included; None
    unless the row holds a valid plan."""
    if not row.get("valid"):
        return None
    candidates = []
    rc, ra = row.get("computation_time"), row.get("actuation_time")
    if _finite(rc) and _finite(ra):
        candidates.append(float(rc) + float(ra))
    for point in row.get("trace") or []:
        if isinstance(point, list | tuple) and len(point) == 2 and all(map(_finite, point)):
            candidates.append(float(point[0]) + float(point[1]))
    return min(candidates) if candidates else None


def _finite(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


@dataclass(frozen=True)
class Regret:
    """One instance: the stop=rt run of a series against the same series' stop=limit run."""

    series: str  # planner, plus its options other than stop
    instance: str
    family: str
    n_robots: int | None
    response_time: float | None  # R_T of the rt run (None: no valid plan)
    oracle: float  # oracle R_T of the limit run
    regret: float  # response_time / oracle - 1 (inf without a valid rt plan)


def regrets(rows: Sequence[Mapping[str, Any]]) -> list[Regret]:
    """Every (series, instance) with both a stop=rt run and a valid stop=limit run.

    The stopping rule of a row is its `stop` option, else its planner's default (stsf-lns: rt).
    Where one series has several runs of a rule on an instance, the one with the longest time
    limit counts (the last one in the rows among equals).
    """
    runs: dict[tuple[str, str, str], Mapping[str, Any]] = {}
    for row, series in zip(rows, series_labels(rows, with_stop=False), strict=True):
        stop = row_stop(row)
        if stop not in ("rt", "limit"):
            continue
        key = (series, str(row["instance"]), stop)
        earlier = runs.get(key)
        if earlier is None or (row.get("time_limit") or 0) >= (earlier.get("time_limit") or 0):
            runs[key] = row
    out = []
    for (series, instance, stop), rt_row in runs.items():
        if stop != "rt":
            continue
        long_row = runs.get((series, instance, "limit"))
        oracle = oracle_response_time(long_row) if long_row is not None else None
        if oracle is None or oracle <= 0:
            continue
        rt_value = rt_row.get("response_time") if rt_row.get("valid") else None
        regret = float(rt_value) / oracle - 1.0 if _finite(rt_value) else math.inf
        out.append(
            Regret(
                series=series,
                instance=instance,
                family=str(rt_row.get("family") or ""),
                n_robots=rt_row.get("n_robots"),
                response_time=float(rt_value) if _finite(rt_value) else None,
                oracle=oracle,
                regret=regret,
            )
        )
    return sorted(out, key=lambda r: (r.series, r.family, r.n_robots or 0, r.instance))


def regret_summary(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Per series: median and max regret over its instances, their count, and how many of the
    rt runs had no valid plan (their regret is infinity)."""
    by_series: dict[str, list[Regret]] = defaultdict(list)
    for item in regrets(rows):
        by_series[item.series].append(item)
    return [
        {
            "series": series,
            "median": statistics.median(r.regret for r in items),
            "max": max(r.regret for r in items),
            "instances": len(items),
            "failed": sum(1 for r in items if r.response_time is None),
        }
        for series, items in by_series.items()
    ]


def regret_table(rows: Sequence[Mapping[str, Any]], markdown: bool = False) -> str:
    """The regret per series as a table ("" when no series has both kinds of runs)."""
    summary = regret_summary(rows)
    if not summary:
        return ""
    body = [
        [
            s["series"],
            _percent(s["median"]),
            _percent(s["max"]),
            s["instances"],
            s["failed"],
        ]
        for s in summary
    ]
    header = ["planner", "median regret", "max regret", "instances", "rt without plan"]
    return format_table(header, body, markdown=markdown)


def _percent(value: float) -> str:
    if math.isinf(value):
        return "inf"
    return f"{100 * value:.2f} %" if abs(value) >= 5e-5 else "0.00 %"


REGRET_NOTE = (
    "Regret of stop=rt = R_T(stop=rt) / oracle R_T - 1, against the same planner's stop=limit "
    "run on the same instance; oracle R_T = min over that run's anytime trace of "
    "(wall time + R_A), its final R_C + R_A included."
)

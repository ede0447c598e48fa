"""Planners against the lower bound: the figure of `stsf demo` (`bound-ratio`).

Every instance's static bound (`Instance.static_bound`: no plan ends before its slowest robot
alone) is a lower bound of R_A and so of R_T, which makes R_T / bound comparable across
instances and families, and 1.0 the unreachable ideal. Per cell (family or map, robots) and
planner the figure shows the medians over the valid runs:

- left: R_T / bound - 1, how far above the bound a planner responds, stacked as R_A, then R_C
  up to the planner's best plan, then, hatched, the R_C after it: for an exact planner that
  proved its plan optimal this is what the certificate (the proof) cost, time in which the plan
  did not improve;
- right: R_A / bound - 1, with the exact planners' proven lower bound (their certificate) as a
  black tick.

Both on a log axis: the planners differ by a few per cent of the bound near it and by factors
far from it (sequential's R_T is 7-20 times the bound where the others are within 1.1-2).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..result_rows import Row, typed_rows
from .report import _figure, group_rows, median, ordered_labels, planner_color

FIGURE_FILE = "bound-ratio"
FLOOR = 1e-3  # ratios within 0.1 % of the bound are drawn at it (a log axis has no zero)


@dataclass(frozen=True)
class BoundRatios:
    """The medians, over the valid runs of one planner on one cell, of its figures over the
    static bound (None where no run was valid)."""

    cell: str
    label: str
    actuation: float | None  # R_A / bound
    to_best: float | None  # R_C until the best plan / bound
    after_best: float | None  # R_C after the best plan / bound (the certificate's cost)
    certificate: float | None  # proven lower bound / bound (exact planners, where proven)
    optimal: int  # runs proven optimal


def time_to_best(row: Row) -> float:
    """R_C until the run's best plan: the first trace entry at its final R_A (all of R_C without
    a trace)."""
    total, best = row["computation_time"] or 0.0, row["actuation_time"]
    for seconds, value in row.get("trace") or []:
        if best is not None and value <= best * (1 + 1e-9):
            return min(float(seconds), total)
    return total


def bound_ratios(rows: Sequence[Row]) -> list[BoundRatios]:
    """One `BoundRatios` per (cell, series), in the report's order."""
    out = []
    for group in group_rows(rows):
        ok = [r for r in group.rows if r["valid"] and r["static_bound"]]
        cell = f"{group.family} n={group.n_robots}"

        def ratio(value, ok=ok) -> float | None:
            return median([value(r) / r["static_bound"] for r in ok]) if ok else None

        proven = [r for r in ok if r["lower_bound"] is not None and r["status"] == "optimal"]
        out.append(
            BoundRatios(
                cell,
                group.label,
                ratio(lambda r: r["actuation_time"]),
                ratio(time_to_best),
                ratio(lambda r: r["computation_time"] - time_to_best(r)),
                median([r["lower_bound"] / r["static_bound"] for r in proven]) if proven else None,
                len(proven),
            )
        )
    return out


def bound_ratio_figure(rows: Sequence[Row]):
    """The figure (module docstring); ValueError without a valid run."""
    ratios = [b for b in bound_ratios(typed_rows(rows)) if b.actuation is not None]
    if not ratios:
        raise ValueError("no valid run with a static bound")
    cells = list(dict.fromkeys(b.cell for b in ratios))
    labels = ordered_labels(b.label for b in ratios)
    width = 0.8 / len(labels)
    fig = _figure((max(8.0, 0.45 * len(cells) * len(labels) + 3.0), 4.4))
    left, right = fig.subplots(1, 2, sharey=True)
    for b in ratios:
        x = cells.index(b.cell) + (labels.index(b.label) - (len(labels) - 1) / 2) * width
        colour = planner_color(b.label, labels)
        tops = np.cumsum([b.actuation - 1.0, b.to_best or 0.0, b.after_best or 0.0])
        bottom = FLOOR
        styles = [{"alpha": 1.0}, {"alpha": 0.45}, {"alpha": 0.25, "hatch": "///"}]
        for top, style in zip(tops, styles, strict=True):
            if top > bottom:
                left.bar(x, top - bottom, width, bottom=bottom, color=colour, **style)
                bottom = top
        right.plot(x, max(b.actuation - 1.0, FLOOR), "o", color=colour, markersize=6)
        if b.certificate is not None:
            right.plot(x, max(b.certificate - 1.0, FLOOR), "_", color="black", ms=14, mew=2)
    for ax in (left, right):
        ax.set_yscale("log")
        ax.set_ylim(bottom=FLOOR)
        ax.set_xticks(range(len(cells)), cells, rotation=15, ha="right", fontsize=8)
        ax.grid(axis="y", alpha=0.3)
    left.set_ylabel(f"over the static bound: ratio - 1 (log; {FLOOR:g}: at the bound)")
    left.set_title("R_T: R_A, R_C to the best plan, R_C after it (hatched)", fontsize=9)
    right.set_title(
        "R_A; black: the proven lower bound where a planner proved its plan optimal", fontsize=9
    )
    handles = [_patch(planner_color(label, labels), label) for label in labels]
    fig.legend(handles=handles, loc="outside lower center", ncols=min(len(labels), 7), fontsize=8)
    return fig


def _patch(colour: str, label: str):
    from matplotlib.patches import Patch

    return Patch(color=colour, label=label)


def bound_ratio_table(rows: Sequence[Row]) -> list[list]:
    """The figure's numbers as table rows: cell, planner, R_A / bound, R_T / bound, proven."""
    table = []
    for b in bound_ratios(typed_rows(rows)):
        if b.actuation is None:
            table.append([b.cell, b.label, "", "", ""])
            continue
        total = b.actuation + (b.to_best or 0.0) + (b.after_best or 0.0)
        table.append([b.cell, b.label, f"{b.actuation:.3f}", f"{total:.3f}", b.optimal or ""])
    return table

"""`stsf report RESULTS -o DIR`: figures and a markdown summary from benchmark result rows.

Figures (PNG and SVG):
- `fig5-response-time`: the paper's Fig. 5, response time vs number of robots per planner with the
  medians of R_A (solid) and R_C (hatched) stacked, one panel per family.
- `fig1-tradeoff`: the paper's Fig. 1, R_A, R_C and R_T vs iterations from the anytime traces.
- `profile-response-time`, `profile-actuation-time`: Dolan-More performance profiles.
- `summary.md`: medians and success rates per (family, robots, planner).

Only verified rows count as numbers (DESIGN §10); rows without a valid plan count as runs in the
success rate and as failures (ratio infinity) in the profiles. The functions here take plain lists
of rows (dicts with the columns of `stsf.benchmarks.result_rows`), which is what the notebooks use.
"""

from __future__ import annotations

import colorsys
import math
import re
import statistics
import zlib
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..result_rows import Row, series_labels, typed_rows
from ..table import format_table

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

# matplotlib is imported inside the drawing functions: every `stsf` command builds the parser
# from this module, and only `stsf report` should pay for loading matplotlib.

# Fixed colours so that a planner looks the same in every figure, whatever else is plotted.
PLANNER_COLORS = {
    "stsf-n": "#d62728",
    "stsf-1": "#1f77b4",
    "stsf-k": "#2ca02c",
    "stsf-lns": "#17becf",
    "milp": "#9467bd",
    "cpsat": "#ff7f0e",
    "sequential": "#7f7f7f",
    "synchronized": "#a65628",
}
_EXTRA_COLORS = ("#8c564b", "#e377c2", "#bcbd22", "#393b79", "#637939", "#843c39")
PLANNER_ORDER = ("sequential", "stsf-1", "stsf-k", "stsf-n", "stsf-lns", "milp", "cpsat")

METRICS = {
    "response_time": "R_T",
    "actuation_time": "R_A",
    "computation_time": "R_C",
}
_METRIC_ALIASES = {"R_T": "response_time", "R_A": "actuation_time", "R_C": "computation_time"}

FIGURE_DPI = 130.0
PIXEL_BUDGET = 6e6  # pixels of a bitmap figure at most (about 2400 x 2500)
FIGURE_FILES = {
    "fig5": "fig5-response-time",
    "tradeoff": "fig1-tradeoff",
    "profile_rt": "profile-response-time",
    "profile_ra": "profile-actuation-time",
    "reference": "reference-ratio",
}


# ----------------------------------------------------------------------------- labels, colours


def base_planner(label: str) -> str:
    """The planner of a series label ("stsf-k (iterations=5) [stop=rt]" -> "stsf-k")."""
    return re.split(r" [(\[]", label, maxsplit=1)[0]


def ordered_labels(labels: Iterable[str]) -> list[str]:
    """Known planners in a fixed order (fast heuristics first, exact last), then the others."""

    def key(label: str) -> tuple:
        base = base_planner(label)
        rank = PLANNER_ORDER.index(base) if base in PLANNER_ORDER else len(PLANNER_ORDER)
        return (rank, base, _natural(label))

    return sorted(set(labels), key=key)


def _natural(text: str) -> list:
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", text)]


def planner_color(label: str, labels: Sequence[str] = ()) -> str:
    """Colour of a series: fixed per planner; variants of one planner get shades of its colour."""
    base = base_planner(label)
    colour = PLANNER_COLORS.get(base)
    if colour is None:
        colour = _EXTRA_COLORS[zlib.crc32(base.encode()) % len(_EXTRA_COLORS)]
    variants = [lab for lab in ordered_labels(labels) if base_planner(lab) == base]
    if len(variants) <= 1 or label not in variants:
        return colour
    # Spread the variants from dark to light around the planner's own colour.
    h, lightness, s = colorsys.rgb_to_hls(*_rgb(colour))
    pos = variants.index(label) / (len(variants) - 1)
    lightness = min(0.8, max(0.2, 0.25 + 0.5 * pos))
    return _hex(colorsys.hls_to_rgb(h, lightness, s))


# ----------------------------------------------------------------------------- aggregation


@dataclass
class Group:
    """The runs of one series on one (family, robots) cell."""

    family: str
    n_robots: int
    label: str
    rows: list[Row]

    @property
    def runs(self) -> int:
        return len(self.rows)

    @property
    def successes(self) -> int:
        return sum(1 for r in self.rows if r["valid"])

    @property
    def success_rate(self) -> float:
        return self.successes / self.runs if self.runs else 0.0

    def median(self, column: str) -> float | None:
        """Median over the valid rows that have a value (DESIGN §10: only valid rows count)."""
        return median([r[column] for r in self.rows if r["valid"]])

    def median_ratio_to_static(self) -> float | None:
        return median(
            [
                r["actuation_time"] / r["static_bound"]
                for r in self.rows
                if r["valid"] and r["actuation_time"] is not None and r["static_bound"]
            ]
        )

    def failures(self) -> str:
        counts: dict[str, int] = defaultdict(int)
        for r in self.rows:
            if not r["valid"]:
                status = r["status"] or "unknown"
                counts["invalid" if status in ("optimal", "feasible") else status] += 1
        return ", ".join(f"{s} x{c}" if c > 1 else s for s, c in sorted(counts.items()))


def median(values: Iterable[float | None]) -> float | None:
    finite = [v for v in values if v is not None and math.isfinite(v)]
    return statistics.median(finite) if finite else None


# Families whose instances of one size differ by more than their seed: each transition of a
# drone show (grid -> sphere, sphere -> text, ...) is a series of its own, not one cell.
SERIES_FAMILIES = frozenset({"show"})


def family_label(row: Row) -> str:
    """The family of a row as tables and figures group it: map instances per map and path
    mode, e.g. "movingai: warehouse-10-20-10-2-1 (congestion)"; a show per transition, its
    instance name without size and seed (`show-grid-sphere` from `show-grid-sphere-n100-s1`,
    and from a sweep's `show-grid-sphere-n100-s1+from=grid+to=sphere`)."""
    family = row.get("family") or ""
    map_name = row.get("map")
    if not map_name:
        return _series_label(row, family)
    label = f"{family or 'map'}: {Path(str(map_name)).stem}"
    paths = row.get("paths")
    return label + (f" ({paths})" if paths else "")


def _series_label(row: Row, family: str) -> str:
    if family not in SERIES_FAMILIES:
        return family
    name, n, seed = str(row.get("instance") or ""), row.get("n_robots"), row.get("seed")
    if n is None:
        return family
    size = rf"-n{n}" + (rf"(-s{seed})?" if seed is not None else "")
    label = re.sub(size + r"(?=$|\+)", "", name, count=1) or family
    # a show's name already says its transition: the sweep's tags of it are left out
    return re.sub(r"\+(from|to|history|assignment)=[^+]*", "", label)


def group_rows(rows: Sequence[Row]) -> list[Group]:
    """Groups per (family, robots, series label), sorted by family, robots, planner order; the
    family of a map instance is its map (`family_label`)."""
    rows = typed_rows(rows)
    cells: dict[tuple[str, int, str], list[Row]] = defaultdict(list)
    for row, label in zip(rows, series_labels(rows), strict=True):
        cells[(family_label(row), row["n_robots"] or 0, label)].append(row)
    order = {lab: k for k, lab in enumerate(ordered_labels(k[2] for k in cells))}
    keys = sorted(cells, key=lambda k: (k[0], k[1], order[k[2]]))
    return [Group(f, n, lab, cells[(f, n, lab)]) for f, n, lab in keys]


# ----------------------------------------------------------------------------- Fig. 5


def fig5(
    rows: Sequence[Row],
    family: str | None = None,
    ax: Axes | None = None,
    log: bool | None = None,
) -> Figure:
    """Response time vs robots: per series, bars of median R_A with median R_C stacked on top.

    One panel per family (or only `family`; with `ax`, draw that single family into `ax`).
    `log=None` switches to a log y axis when the bar heights span more than a factor of 30.
    The stack height is median R_A + median R_C, the split the paper shows; failed runs are
    noted above a bar as successes/runs.
    """
    from matplotlib.patches import Patch

    groups = [g for g in group_rows(rows) if family is None or g.family == family]
    families = sorted({g.family for g in groups})
    if not families:
        raise ValueError(f"no rows for family {family!r}" if family else "no rows")
    if ax is not None and len(families) > 1:
        raise ValueError(f"several families {families}: pass family= to draw into one axes")
    labels = ordered_labels(g.label for g in groups)
    if ax is None:
        fig = _figure(figsize=(2.5 + 5.5 * len(families), 4.8))
        axes = fig.subplots(1, len(families), squeeze=False)[0]
    else:
        fig, axes = ax.figure, [ax]
    annotated = False
    for axis, fam in zip(axes, families, strict=True):
        annotated |= _fig5_panel(axis, [g for g in groups if g.family == fam], labels, fam, log)
    handles = [Patch(color=planner_color(lab, labels), label=lab) for lab in labels]
    handles += [
        Patch(facecolor="#bbbbbb", edgecolor="#444444", label="R_A: actuation (median)"),
        Patch(
            facecolor="white", edgecolor="#444444", hatch="////", label="R_C: computation (median)"
        ),
    ]
    if annotated:
        handles.append(Patch(alpha=0.0, label="k/m on a bar: valid plans / runs"))
    if ax is None:
        fig.legend(handles=handles, loc="outside right center", frameon=False, fontsize=9)
        fig.suptitle("Response time R_T = R_C + R_A vs number of robots (medians over seeds)")
    else:
        ax.legend(handles=handles, fontsize=8, loc="upper left")
    return fig


def _fig5_panel(ax: Axes, groups: list[Group], labels: list[str], family: str, log) -> bool:
    """Draw one family; True if some bar carries a valid/runs note."""
    sizes = sorted({g.n_robots for g in groups})
    present = [lab for lab in labels if any(g.label == lab for g in groups)]
    width = 0.8 / max(1, len(present))
    heights = [
        (g.median("actuation_time") or 0.0) + (g.median("computation_time") or 0.0)
        for g in groups
        if g.successes
    ]
    positive = [h for h in heights if h > 0]
    if log is None:
        log = bool(positive) and max(positive) / min(positive) > 30.0
    if log:
        ax.set_yscale("log")
    top = max(positive, default=1.0)
    annotated = False
    for k, label in enumerate(present):
        colour = planner_color(label, labels)
        offset = (k - (len(present) - 1) / 2) * width
        for g in (g for g in groups if g.label == label):
            x = sizes.index(g.n_robots) + offset
            ra, rc = g.median("actuation_time"), g.median("computation_time")
            if g.successes and ra is not None:
                rc = rc or 0.0
                ax.bar(x, ra, width * 0.92, color=colour, edgecolor="#333333", linewidth=0.5)
                ax.bar(
                    x,
                    rc,
                    width * 0.92,
                    bottom=ra,
                    facecolor=_lighten(colour),
                    edgecolor=colour,
                    hatch="////",
                    linewidth=0.8,
                )
            if g.successes < g.runs:
                annotated = True
                note = {
                    "xytext": (0, 2),
                    "textcoords": "offset points",
                    "ha": "center",
                    "va": "bottom",
                    "fontsize": 7,
                    "color": colour,
                    "rotation": 90,
                }
                text = f"{g.successes}/{g.runs}"
                if g.successes:
                    ax.annotate(text, (x, (ra or 0.0) + (rc or 0.0)), **note)
                else:  # no bar to stand on: at the axis floor
                    ax.annotate(text, (x, 0.0), xycoords=("data", "axes fraction"), **note)
    ax.set_xticks(range(len(sizes)), [str(n) for n in sizes])
    ax.set_xlim(-0.6, len(sizes) - 0.4)
    ax.set_xlabel("number of robots")
    ax.set_ylabel("response time [s]" + (" (log scale)" if log else ""))
    ax.set_title(f"family: {family or 'unknown'}")
    if log:
        # A floor well below the lowest bar keeps small bars visible (log bars start at the floor).
        lowest = min(positive, default=1.0)
        ax.set_ylim(10 ** math.floor(math.log10(lowest * 0.5)), top * 2.0)
    else:
        ax.set_ylim(0, top * 1.12)
    ax.grid(axis="y", alpha=0.3)
    ax.set_axisbelow(True)
    return annotated


def _lighten(colour: str, amount: float = 0.55) -> str:
    r, g, b = _rgb(colour)
    return _hex((r + (1 - r) * amount, g + (1 - g) * amount, b + (1 - b) * amount))


def _rgb(colour: str) -> tuple[float, float, float]:
    """'#rrggbb' -> (r, g, b) in [0, 1]."""
    return tuple(int(colour[k : k + 2], 16) / 255 for k in (1, 3, 5))


def _hex(rgb: Sequence[float]) -> str:
    return "#" + "".join(f"{round(min(1.0, max(0.0, c)) * 255):02x}" for c in rgb)


# ----------------------------------------------------------------------------- Fig. 1


def trace_rows(rows: Sequence[Row]) -> list[tuple[Row, str]]:
    """(row, series label) of valid rows with an anytime trace of more than one entry."""
    rows = typed_rows(rows)
    return [
        (row, label)
        for row, label in zip(rows, series_labels(rows), strict=True)
        if row["valid"] and len(row["trace"]) > 1
    ]


def trace_curves(row: Row) -> dict[str, np.ndarray]:
    """Iteration number k (1-based) and R_C, R_A, R_T after iteration k, from a row's trace."""
    trace = np.asarray(row["trace"], dtype=float).reshape(-1, 2)
    rc, ra = trace[:, 0], trace[:, 1]
    return {"k": np.arange(1, len(trace) + 1), "R_C": rc, "R_A": ra, "R_T": rc + ra}


def median_curve(curves: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Median over runs at each iteration, kept while at least half of the runs are still going.

    Runs stop at different iterations (Lemma 1); beyond the point where most have stopped the
    median would follow a few stragglers only.
    """
    if not curves:
        return np.zeros(0), np.zeros(0)
    lengths = np.array([len(c) for c in curves])
    ks, med = [], []
    for k in range(int(lengths.max())):
        alive = [c[k] for c in curves if len(c) > k]
        if 2 * len(alive) < len(curves):
            break
        ks.append(k + 1)
        med.append(float(np.median(alive)))
    return np.array(ks), np.array(med)


_TRADEOFF_METRICS = (
    ("R_A", "actuation time R_A [s]"),
    ("R_C", "computation time R_C [s]"),
    ("R_T", "response time R_T [s]"),
)


def tradeoff(rows: Sequence[Row], planners: Sequence[str] | None = None) -> Figure:
    """The paper's Fig. 1: R_A, R_C and R_T vs iterations, one row of panels per (family, n).

    Each run is a thin line, the median over runs a bold one; the last iteration of `stsf-n`
    runs (its Lemma-1 stopping point) is marked with a star, and the minimum of each median
    R_T curve with a circle.
    """
    runs = [(r, lab) for r, lab in trace_rows(rows) if planners is None or r["planner"] in planners]
    if not runs:
        raise ValueError("no valid rows with an anytime trace of more than one iteration")
    cells = sorted({(family_label(r), r["n_robots"] or 0) for r, _ in runs})
    labels = ordered_labels(lab for _, lab in runs)
    fig = _figure(figsize=(13.0, 2.9 * len(cells) + 1.0))
    axes = fig.subplots(len(cells), 3, squeeze=False, sharex="row")
    for (fam, n), axrow in zip(cells, axes, strict=True):
        cell_runs = [
            (r, lab) for r, lab in runs if (family_label(r), r["n_robots"] or 0) == (fam, n)
        ]
        for label in labels:
            mine = [trace_curves(r) for r, lab in cell_runs if lab == label]
            if mine:
                _tradeoff_curves(axrow, mine, planner_color(label, labels), label == "stsf-n")
        for ax, (_, ylabel) in zip(axrow, _TRADEOFF_METRICS, strict=True):
            ax.set_ylabel(ylabel)
            ax.set_xlabel("iteration")
            ax.grid(alpha=0.3)
            ax.set_title(f"{fam or 'unknown'}, {n} robots", fontsize=10)
    handles = _tradeoff_legend(labels)
    fig.legend(
        handles=handles,
        loc="outside lower center",
        ncol=min(len(handles), 5),
        frameon=False,
        fontsize=9,
    )
    fig.suptitle("Anytime trade-off: R_A falls, R_C grows with every iteration, R_T = R_C + R_A")
    return fig


def _tradeoff_curves(axrow, curves: list[dict], colour, adaptive: bool) -> None:
    """One planner's runs in a row of panels: thin runs, their bold median, stsf-n's stops
    (`adaptive`: its default rule is Lemma 1) and the best median R_T."""
    for ax, (key, _) in zip(axrow, _TRADEOFF_METRICS, strict=True):
        for c in curves:
            ax.plot(c["k"], c[key], color=colour, alpha=0.3, linewidth=0.8)
            if adaptive:
                ax.plot(c["k"][-1], c[key][-1], "*", color=colour, markersize=9, alpha=0.8)
        ks, med = median_curve([c[key] for c in curves])
        ax.plot(ks, med, color=colour, linewidth=2.2)
        if key == "R_T" and len(med):
            best = int(np.argmin(med))
            ax.plot(
                ks[best], med[best], "o", markersize=9, markerfacecolor="none",
                markeredgecolor="black", markeredgewidth=1.5,
            )  # fmt: skip


def _tradeoff_legend(labels: list[str]) -> list:
    from matplotlib.lines import Line2D

    handles = [
        Line2D([], [], color=planner_color(lab, labels), linewidth=2.2, label=f"{lab} (median)")
        for lab in labels
    ]
    handles.append(Line2D([], [], color="#888888", alpha=0.5, linewidth=0.8, label="single run"))
    if "stsf-n" in labels:
        handles.append(
            Line2D([], [], marker="*", linestyle="", color="#444444", label="stsf-n stop (Lemma 1)")
        )
    handles.append(
        Line2D(
            [],
            [],
            marker="o",
            linestyle="",
            markerfacecolor="none",
            markeredgecolor="black",
            label="min of median R_T",
        )  # fmt: skip
    )
    return handles


# ----------------------------------------------------------------------------- profiles


@dataclass
class PerformanceProfile:
    """Dolan-More performance ratios of one metric.

    `ratios[label][s]` is the series' value on `instances[s]` divided by the best value of any
    series on that instance; a run without a valid plan is infinity (as are all ratios of an
    instance nobody solved). Repeated runs of one series on one instance count by their median.
    """

    metric: str
    instances: list[str]
    labels: list[str]
    ratios: dict[str, np.ndarray]
    dropped: list[str]  # instances that not every series attempted

    def fraction(self, label: str, tau: float | np.ndarray) -> float | np.ndarray:
        """Fraction of instances on which the series is within a factor tau of the best."""
        r = self.ratios[label]
        tau = np.asarray(tau, dtype=float)
        if not len(r):
            return np.zeros_like(tau)
        frac = np.mean(r[:, None] <= tau.reshape(-1)[None, :], axis=0)
        return float(frac[0]) if tau.ndim == 0 else frac.reshape(tau.shape)

    def tau_max(self) -> float:
        """Right end of the plot: a little beyond the largest finite ratio."""
        finite = np.concatenate([r[np.isfinite(r)] for r in self.ratios.values()] or [[1.0]])
        return max(1.1, float(finite.max(initial=1.0)) * 1.1)

    def curve(self, label: str) -> tuple[np.ndarray, np.ndarray]:
        """Breakpoints (tau, fraction) of the step function from tau = 1 to `tau_max()`."""
        r = self.ratios[label]
        taus = np.unique(np.concatenate([[1.0], r[np.isfinite(r)], [self.tau_max()]]))
        return taus, np.asarray(self.fraction(label, taus))


def performance_profile(
    rows: Sequence[Row], metric: str = "response_time", planners: Sequence[str] | None = None
) -> PerformanceProfile:
    """Performance profile of `metric` (response_time / R_T, actuation_time / R_A, ...).

    Only instances that every series attempted are compared; the others are listed in
    `dropped` (a planner that was not run is not a planner that failed).
    """
    metric = _METRIC_ALIASES.get(metric, metric)
    if metric not in METRICS:
        raise ValueError(f"unknown metric {metric!r} (use {', '.join(METRICS)} or R_T/R_A/R_C)")
    rows = typed_rows(rows)
    values: dict[tuple[str, str], list[float]] = defaultdict(list)
    for row, label in zip(rows, series_labels(rows), strict=True):
        if planners is not None and row["planner"] not in planners:
            continue
        value = row[metric] if row["valid"] else None
        ok = value is not None and math.isfinite(value) and value > 0
        values[(row["instance"], label)].append(float(value) if ok else math.inf)
    labels = ordered_labels(lab for _, lab in values)
    all_instances = sorted({inst for inst, _ in values}, key=_natural)
    instances = [s for s in all_instances if all((s, lab) in values for lab in labels)]
    dropped = [s for s in all_instances if s not in instances]
    table = np.array(
        [[_median_with_inf(values[(s, lab)]) for s in instances] for lab in labels],
        dtype=float,
    ).reshape(len(labels), len(instances))
    best = table.min(axis=0, initial=math.inf)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratios = np.where(np.isfinite(best), table / best, math.inf)
    return PerformanceProfile(
        metric=metric,
        instances=instances,
        labels=labels,
        ratios={lab: ratios[k] for k, lab in enumerate(labels)},
        dropped=dropped,
    )


def _median_with_inf(values: list[float]) -> float:
    return float(np.median(values)) if values else math.inf


def plot_profile(profile: PerformanceProfile, ax: Axes | None = None) -> Figure:
    """Fraction of instances with ratio <= tau vs tau (log x axis), one step curve per series."""
    if ax is None:
        fig = _figure(figsize=(6.4, 4.6))
        ax = fig.subplots()
    else:
        fig = ax.figure
    name = METRICS[profile.metric]
    for k, label in enumerate(profile.labels):
        taus, frac = profile.curve(label)
        # Curves often coincide (ties at ratio 1, everyone solved everything): earlier series
        # are drawn wider and below, so coinciding curves show as nested stripes.
        ax.step(
            taus,
            frac,
            where="post",
            color=planner_color(label, profile.labels),
            linewidth=max(1.2, 3.2 - 0.45 * k),
            zorder=2 + k,
            label=f"{label} (best on {profile.fraction(label, 1.0):.0%})",
        )
    ax.set_xscale("log")
    ax.set_xlim(1.0, profile.tau_max())
    ticks = _ratio_ticks(profile.tau_max())
    ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
    ax.set_xticks([], minor=True)
    ax.set_ylim(-0.02, 1.04)
    ax.set_xlabel(f"τ: {name} relative to the best planner on the instance")
    ax.set_ylabel("fraction of instances with ratio ≤ τ")
    ax.set_title(f"Performance profile of {name} ({len(profile.instances)} instances)")
    ax.grid(alpha=0.3, which="both")
    if profile.labels:
        ax.legend(loc="best", fontsize=9)
    return fig


def _ratio_ticks(tau_max: float) -> list[float]:
    """Readable ratio ticks (1, 1.1, 1.5, 2, 5, ...) up to tau_max, spaced apart on a log axis."""
    nice = [1, 1.02, 1.05, 1.1, 1.2, 1.3, 1.5, 2, 3, 5, 10, 20, 50, 100, 200, 500, 1000]
    nice += [10.0**k for k in range(4, max(4, int(math.log10(tau_max)) + 1))]
    min_gap = math.log(tau_max) / 7  # at most about 7 labels, never overlapping
    ticks = [1.0]
    for t in nice[1:]:
        if t <= tau_max and math.log(t) - math.log(ticks[-1]) >= min_gap:
            ticks.append(float(t))
    return ticks


# ----------------------------------------------------------------------------- summary


def summary_table(rows: Sequence[Row]) -> str:
    """Markdown: per (family, robots, planner) runs, success rate and medians over valid runs;
    then, per size, the planner with the best median R_T. When the rows have a minimum
    separation (`min_separation`), its median and minimum per cell over every verified plan,
    valid or not (how close an unsafe planner's robots came is the point of the column)."""
    groups = group_rows(rows)
    separation = any(r.get("min_separation") is not None for g in groups for r in g.rows)
    header = [
        "family",
        "robots",
        "planner",
        "runs",
        "success",
        "R_C [s]",
        "R_A [s]",
        "R_T [s]",
        "R_A / static bound",
        "gap",
        *(["min sep (median)", "min sep (min)"] if separation else []),
        "failures",
    ]
    body = []
    for g in groups:
        line = [
            g.family,
            g.n_robots,
            g.label,
            g.runs,
            f"{g.success_rate:.0%}",
            _num(g.median("computation_time"), 3, significant=True),
            _num(g.median("actuation_time"), 1),
            _num(g.median("response_time"), 1),
            _num(g.median_ratio_to_static(), 3),
            _num(g.median("gap"), 3),
        ]
        if separation:
            seps = [r["min_separation"] for r in g.rows if r.get("min_separation") is not None]
            line += [_num(median(seps), 3), _num(min(seps) if seps else None, 3)]
        body.append([*line, g.failures()])
    notes = [
        "Medians over the valid runs of each cell (DESIGN §10: a run counts as a number only if "
        "its plan passed verification); success = valid plans / runs.",
    ]
    if separation:
        notes.append(
            "min sep: the smallest distance two robots reached over the safety distance "
            "r_i + r_j (below 1: a collision), median and minimum over every verified plan of "
            "the cell, invalid ones included; empty where no two paths come within the safety "
            "distance."
        )
    out = [
        " ".join(notes),
        "",
        format_table(header, body, markdown=True),
        "",
        "### Best median R_T per size",
        "",
        "Best = highest success rate, then lowest median R_T; the ratio is the runner-up's "
        "median R_T over the best one.",
        "",
        format_table(
            ["family", "robots", "best", "median R_T [s]", "success", "runner-up", "ratio"],
            _best_per_size(groups),
            markdown=True,
        ),
    ]
    return "\n".join(out) + "\n"


def ratio_table(
    rows: Sequence[Row], reference: str = "stsf-n", metric: str = "response_time"
) -> str:
    """Markdown: per (family, robots), each series' median `metric` over the reference's.

    A ratio above 1 means the reference is faster there (on R_T: the paper's claim for stsf-n
    against the exact planners at large sizes). Empty when the reference has no valid run.
    """
    metric = _METRIC_ALIASES.get(metric, metric)
    groups = group_rows(rows)
    others = [lab for lab in ordered_labels(g.label for g in groups) if lab != reference]
    cells: dict[tuple[str, int], dict[str, Group]] = defaultdict(dict)
    for g in groups:
        cells[(g.family, g.n_robots)][g.label] = g
    body = []
    for (fam, n), by_label in sorted(cells.items()):
        ref = by_label.get(reference)
        base = ref.median(metric) if ref is not None else None
        if not base:
            continue
        line = [fam, n, _num(base, 1)]
        for lab in others:
            value = by_label[lab].median(metric) if lab in by_label else None
            line.append(_num(value / base, 3) if value is not None else "")
        body.append(line)
    if not body:
        return ""
    name = METRICS.get(metric, metric)
    header = ["family", "robots", f"{reference} {name} [s]"] + [
        f"{lab} / {reference}" for lab in others
    ]
    return format_table(header, body, markdown=True)


def best_per_size(rows: Sequence[Row]) -> dict[tuple[str, int], str]:
    """(family, robots) -> label of the series with the best median R_T (see `summary_table`)."""
    return {(row[0], row[1]): row[2] for row in _best_per_size(group_rows(rows))}


def _best_per_size(groups: list[Group]) -> list[list]:
    cells: dict[tuple[str, int], list[Group]] = defaultdict(list)
    for g in groups:
        if g.successes:
            cells[(g.family, g.n_robots)].append(g)
    out = []
    for (fam, n), cands in sorted(cells.items()):
        ranked = sorted(cands, key=lambda g: (-g.success_rate, g.median("response_time")))
        best = ranked[0]
        rt = best.median("response_time")
        runner = ranked[1] if len(ranked) > 1 else None
        ratio = ""
        if runner is not None and rt:
            ratio = f"{runner.median('response_time') / rt:.2f}"
        out.append(
            [
                fam,
                n,
                best.label,
                _num(rt, 1),
                f"{best.success_rate:.0%}",
                runner.label if runner else "",
                ratio,
            ]
        )
    return out


def _num(value: float | None, digits: int, significant: bool = False) -> str:
    if value is None:
        return ""
    if not significant and abs(value) < 0.5 * 10.0**-digits:
        value = 0.0  # no "-0.000" for a gap that is zero up to rounding
    return f"{value:.{digits}g}" if significant else f"{value:.{digits}f}"


# ----------------------------------------------------------------------------- the report


def write_report(
    rows: Sequence[Row],
    out_dir: str | Path,
    formats: Sequence[str] = ("png", "svg"),
    log: bool | None = None,
    source: str | None = None,
) -> list[Path]:
    """Write every figure (in each of `formats`) and summary.md into `out_dir`; return the paths.

    Fig. 1 needs anytime traces; without any, it is skipped and summary.md says so.
    """
    if not rows:
        raise ValueError("no result rows")
    rows = typed_rows(rows)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    notes: list[str] = []
    figures: list[tuple[str, Any]] = [(FIGURE_FILES["fig5"], fig5(rows, log=log))]
    try:
        figures.append((FIGURE_FILES["tradeoff"], tradeoff(rows)))
    except ValueError:
        notes.append(
            "Fig. 1 (trade-off) skipped: no valid run has an anytime trace of more than one "
            "iteration (run stsf-k or stsf-n)."
        )
    against = reference_figure(rows)
    if against is not None:
        figures.append((FIGURE_FILES["reference"], against))
    profiles = {}
    for key, metric in (("profile_rt", "response_time"), ("profile_ra", "actuation_time")):
        profiles[metric] = performance_profile(rows, metric)
        figures.append((FIGURE_FILES[key], plot_profile(profiles[metric])))
    dropped = profiles["response_time"].dropped
    if dropped:
        notes.append(
            f"Performance profiles compare the {len(profiles['response_time'].instances)} "
            f"instances every planner ran; {len(dropped)} others left out."
        )
    import matplotlib

    # No dates and fixed SVG ids: re-running the report on the same rows gives the same files,
    # so committed figures only change when the results do.
    # Text as SVG text, not glyph outlines: a tall multi-panel figure holds thousands of labels.
    with matplotlib.rc_context({"svg.hashsalt": "stsf-report", "svg.fonttype": "none"}):
        for stem, fig in figures:
            for fmt in formats:
                path = out / f"{stem}.{fmt}"
                metadata = {"Date": None} if fmt in ("svg", "pdf") else None
                fig.savefig(path, dpi=_dpi(fig), bbox_inches="tight", metadata=metadata)
                written.append(path)
    summary = out / "summary.md"
    summary.write_text(_summary_document(rows, figures, formats, notes, source), encoding="utf-8")
    written.append(summary)
    return written


def _dpi(fig) -> float:
    """130 dpi, lowered for tall figures (one row of panels per cell) so that no bitmap grows
    beyond PIXEL_BUDGET pixels: a report of a big sweep stays small enough to commit."""
    width, height = fig.get_size_inches()
    return min(FIGURE_DPI, math.sqrt(PIXEL_BUDGET / (width * height)))


def _summary_document(rows, figures, formats, notes, source) -> str:
    planners = ordered_labels(series_labels(rows))
    instances = {r["instance"] for r in rows}
    lines = [
        "# Benchmark report",
        "",
        (f"Source: `{source}`. " if source else "")
        + f"{len(rows)} runs, {len(instances)} instances, planners: {', '.join(planners)}.",
        "",
        summary_table(rows),
    ]
    reference = "stsf-n"
    ratios = ratio_table(rows, reference)
    if ratios and len(planners) > 1:
        lines += [
            f"### Median R_T relative to {reference}",
            "",
            f"Each planner's median R_T divided by {reference}'s on the same cell: above 1, "
            f"{reference} responds faster.",
            "",
            ratios,
            "",
        ]
    near = near_best_table(rows)
    if near:
        lines += [
            "### Within a factor of the best R_T",
            "",
            "Share of the instances (run by every planner) on which a planner's R_T is within "
            "0.5 %, 1 % and 5 % of the best R_T any planner reached there.",
            "",
            near,
            "",
        ]
    regret = regret_section(rows)
    if regret:
        lines += [regret, ""]
    against = reference_section(rows)
    if against:
        lines += [against, ""]
    fmt = "png" if "png" in formats else formats[0]
    lines += ["## Figures", ""] + [f"![{stem}]({stem}.{fmt})" for stem, _ in figures]
    if notes:
        lines += ["", "## Notes", ""] + [f"- {n}" for n in notes]
    return "\n".join(lines) + "\n"


def near_best_table(
    rows: Sequence[Row], factors: Sequence[float] = (1.005, 1.01, 1.05), markdown: bool = True
) -> str:
    """Per planner: the share of instances with R_T within each factor of the best R_T (the
    performance profile of R_T read at those factors); "" with fewer than two planners."""
    profile = performance_profile(rows, "response_time")
    if len(profile.labels) < 2 or not profile.instances:
        return ""
    header = ["planner", "instances"] + [f"<= {f:g} x best" for f in factors]
    body = [
        [label, len(profile.instances)] + [f"{profile.fraction(label, f):.0%}" for f in factors]
        for label in profile.labels
    ]
    return format_table(header, body, markdown=markdown)


def reference_section(rows: Sequence[Row]) -> str:
    """Markdown: R_A against another tool's makespan (the `reference` column) per map, N,
    planner and path mode ("" when no row has a reference)."""
    from ..reference import reference_table

    labels = series_labels(rows)
    table = reference_table(rows, labels)
    if not table:
        return ""
    names = sorted({str(r["reference_name"]) for r in rows if r.get("reference") is not None})
    return "\n".join(
        [
            f"### R_A against {', '.join(names)}",
            "",
            "R_A of the verified plan divided by the reference tool's makespan on the same map, "
            "scenario and N (below 1: the robots arrive sooner); a run without a valid plan "
            "counts as no plan.",
            "",
            table,
        ]
    )


def reference_figure(rows: Sequence[Row]) -> Figure | None:
    """R_A / reference against N, one panel per map, a line per planner and path mode (the
    median, with the range of the runs); None when no row has a reference."""
    from ..reference import ratios

    by_cell = ratios(rows, series_labels(rows))
    if not by_cell:
        return None
    maps = sorted({m for m, _, _ in by_cell})
    cols = min(3, len(maps))
    nrows = math.ceil(len(maps) / cols)
    fig = _figure((4.2 * cols, 3.2 * nrows))
    axes = fig.subplots(nrows, cols, squeeze=False)
    labels = sorted({label for _, label, _ in by_cell})
    for ax, map_name in zip(axes.ravel(), maps, strict=False):
        for label in labels:
            cells = sorted(
                (n, v) for (m, lab, n), v in by_cell.items() if m == map_name and lab == label
            )
            if not cells:
                continue
            ns = [n for n, _ in cells]
            finite = [[x for x in v if math.isfinite(x)] for _, v in cells]
            med = [statistics.median(f) if f else math.nan for f in finite]
            lo = [min(f) if f else math.nan for f in finite]
            hi = [max(f) if f else math.nan for f in finite]
            colour = planner_color(label.split(" / ")[0], labels)
            style = "-" if label.endswith("congestion") or " / " not in label else "--"
            ax.plot(ns, med, style, marker="o", color=colour, label=label)
            ax.fill_between(ns, lo, hi, color=colour, alpha=0.12)
        ax.axhline(1.0, color="0.3", lw=0.8, ls=":")
        ax.set_title(Path(map_name).stem, fontsize=9)
        ax.set_xlabel("robots")
        ax.set_ylabel("R_A / reference")
    for ax in axes.ravel()[len(maps) :]:
        ax.set_visible(False)
    axes.ravel()[0].legend(fontsize=7)
    return fig


def regret_section(rows: Sequence[Row]) -> str:
    """Markdown: the oracle regret of stop=rt per planner ("" without rt/limit pairs)."""
    from ..regret import REGRET_NOTE, regret_table

    table = regret_table(typed_rows(rows), markdown=True)
    if not table:
        return ""
    return "\n".join(["### Oracle regret of stop=rt", "", REGRET_NOTE, "", table])


def _figure(figsize: tuple[float, float]) -> Figure:
    """A pyplot-free figure: nothing global, nothing to close, Agg canvas for saving."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


# ----------------------------------------------------------------------------- robustness

# The rows of `stsf bench-robust` (one executed plan each): not the sweep schema, their own.
ROBUSTNESS_COLUMNS = [
    "suite",
    "instance",
    "n_robots",
    "planner",
    "planned_ra",
    "static_bound",
    "rate",
    "seed",
    "policy",
    "held",
    "delay_sum",
    "delay_bound",
    "executed_ra",
    "verified",
    "collision",
    "min_separation",
    "simulation_seconds",
    "graph_seconds",
    "dependencies",
    "switched",
    "git_commit",
]
POLICY_ORDER = ("clock", "dependencies", "reorder")
POLICY_COLORS = {"clock": "#7f7f7f", "dependencies": "#1f77b4", "reorder": "#d62728"}


def is_robustness_file(path: str | Path) -> bool:
    """Whether a results file holds `stsf bench-robust` rows (a CSV with its columns)."""
    import csv

    try:
        with Path(path).open(newline="") as handle:
            header = next(csv.reader(handle), [])
    except (OSError, UnicodeDecodeError):
        return False
    return {"policy", "rate", "executed_ra", "planned_ra"} <= set(header)


def robustness_cells(rows: Sequence[dict]) -> list[dict]:
    """Per (suite, policy, rate): runs, the share of checked runs with a collision, the
    median / 90th percentile of executed / planned R_A, the median of executed R_A over the
    larger of the planned R_A and the holds' own bound (`delay_bound`: no execution can beat
    it), the median of (executed - planned R_A) / the sum of the holds, the median simulation
    time; for reorder the share of runs below dependencies on the same holds."""
    by_run = {(r["instance"], r["rate"], r["seed"], r["policy"]): r for r in rows}
    cells = defaultdict(list)
    for r in rows:
        cells[(r["suite"], r["policy"], float(r["rate"]))].append(r)
    out = []
    for (suite, policy, rate), group in sorted(
        cells.items(), key=lambda kv: (kv[0][0], POLICY_ORDER.index(kv[0][1]), kv[0][2])
    ):
        ratio = [float(r["executed_ra"]) / float(r["planned_ra"]) for r in group]
        bound = [
            float(r["executed_ra"]) / max(float(r["planned_ra"]), float(r["delay_bound"]))
            for r in group
        ]
        extra = [
            (float(r["executed_ra"]) - float(r["planned_ra"])) / float(r["delay_sum"])
            for r in group
            if float(r["delay_sum"]) > 0
        ]
        checked = [r for r in group if r["collision"] not in ("", None)]
        collided = [r for r in checked if str(r["collision"]) == "True"]
        verified = [r for r in group if str(r["verified"]) == "True"]
        below = ""
        if policy == "reorder":
            pairs = [
                (r, by_run.get((r["instance"], r["rate"], r["seed"], "dependencies")))
                for r in group
            ]
            pairs = [(a, b) for a, b in pairs if b is not None]
            if pairs:
                better = sum(
                    float(a["executed_ra"]) < float(b["executed_ra"]) - 1e-9 for a, b in pairs
                )
                below = better / len(pairs)
        out.append(
            {
                "suite": suite,
                "policy": policy,
                "rate": rate,
                "runs": len(group),
                "checked": len(checked),
                "verified": len(verified),
                "collision_share": len(collided) / len(checked) if checked else None,
                "median_inflation": float(np.median(ratio)),
                "p90_inflation": float(np.percentile(ratio, 90)),
                "median_over_bound": float(np.median(bound)),
                "median_extra_per_delay": float(np.median(extra)) if extra else None,
                "median_simulation_seconds": float(
                    np.median([float(r["simulation_seconds"]) for r in group])
                ),
                "below_dependencies": below,
            }
        )
    return out


def robustness_table(rows: Sequence[dict], markdown: bool = True) -> str:
    """The cells of `robustness_cells` as a table."""
    header = [
        "suite",
        "policy",
        "rate",
        "runs",
        "collision share (checked)",
        "verified",
        "median R_A / planned",
        "p90",
        "median R_A / max(planned, hold bound)",
        "median extra / delay",
        "median sim [s]",
        "reorder < dependencies",
    ]
    body = []
    for c in robustness_cells(rows):
        share = "n/a" if c["collision_share"] is None else f"{c['collision_share']:.0%}"
        body.append(
            [
                c["suite"],
                c["policy"],
                f"{c['rate']:.0%}",
                c["runs"],
                f"{share} ({c['checked']})",
                c["verified"],
                f"{c['median_inflation']:.4f}",
                f"{c['p90_inflation']:.4f}",
                f"{c['median_over_bound']:.4f}",
                "n/a"
                if c["median_extra_per_delay"] is None
                else f"{c['median_extra_per_delay']:.3f}",
                f"{c['median_simulation_seconds']:.3g}",
                "" if c["below_dependencies"] == "" else f"{c['below_dependencies']:.0%}",
            ]
        )
    return format_table(header, body, markdown=markdown)


def robustness_figure(rows: Sequence[dict]) -> Figure:
    """Executed R_A / planned R_A against the delay rate, per policy (median, bars from the
    25th to the 75th percentile), one panel per suite."""
    suites = sorted({r["suite"] for r in rows})
    fig = _figure((4.2 * len(suites), 3.6))
    axes = fig.subplots(1, len(suites), squeeze=False)[0]
    for ax, suite in zip(axes, suites, strict=True):
        mine = [r for r in rows if r["suite"] == suite]
        rates = sorted({float(r["rate"]) for r in mine})
        for k, policy in enumerate(p for p in POLICY_ORDER if any(r["policy"] == p for r in mine)):
            mid, low, high = [], [], []
            for rate in rates:
                ratio = [
                    float(r["executed_ra"]) / float(r["planned_ra"])
                    for r in mine
                    if r["policy"] == policy and float(r["rate"]) == rate
                ]
                q = np.percentile(ratio, [25, 50, 75]) if ratio else [np.nan] * 3
                low.append(q[1] - q[0])
                mid.append(q[1])
                high.append(q[2] - q[1])
            x = np.arange(len(rates)) + (k - 1) * 0.08
            ax.errorbar(
                x,
                mid,
                yerr=[low, high],
                marker="o",
                capsize=3,
                label=policy,
                color=POLICY_COLORS.get(policy),
            )
        ax.set_xticks(np.arange(len(rates)), [f"{r:.0%}" for r in rates])
        ax.set_xlabel("robots held")
        ax.set_ylabel("executed R_A / planned R_A")
        ax.set_title(suite)
        ax.axhline(1.0, color="black", linewidth=0.6)
        ax.legend(fontsize="small")
    return fig


def write_robustness_report(
    path: str | Path, out_dir: str | Path, formats: Sequence[str] = ("png", "svg")
) -> list[Path]:
    """`stsf report` of a `stsf bench-robust` file: the figure and summary.md with the table."""
    import csv

    with Path(path).open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    if not rows:
        raise ValueError("no result rows")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fig = robustness_figure(rows)
    written = []
    for fmt in formats:
        target = out / f"robustness.{fmt}"
        fig.savefig(
            target,
            dpi=FIGURE_DPI,
            bbox_inches="tight",
            metadata={"Date": None} if fmt in ("svg", "pdf") else None,
        )
        written.append(target)
    summary = out / "summary.md"
    summary.write_text(
        "# Robustness report\n\n"
        f"Source: `{path}`: {len(rows)} executed plans.\n\n{robustness_table(rows)}\n\n"
        f"![robustness](robustness.{'png' if 'png' in formats else formats[0]})\n",
        encoding="utf-8",
    )
    written.append(summary)
    return written

"""Issue 9's figures from a `make bench-suite` results file (docs/results.md, "R_T on every family").

    python examples/analysis/rt_suite.py benchmarks/results/rt-suite.csv

Prints, as Markdown: median R_T per planner and (family or map, N); per family the median of
stsf-lns R_T / stsf-n R_T, the instances where stsf-lns is within 0.5 % of the best other
planner, and stsf-lns's median R_C / R_T; the oracle regret of every planner run both with
stop=rt and stop=limit; how close stsf-n's R_A is to the best proven lower bound.
"""

from __future__ import annotations

import math
import statistics
import sys
from collections import defaultdict

from stsf.benchmarks.regret import regret_table
from stsf.benchmarks.result_rows import load_results, series_labels, typed_rows

LNS = "stsf-lns"
SERIES = (LNS, "cpsat [stop=rt]", "stsf-n", "stsf-k", "cpsat")
NEAR_BEST = 1.005


def response_time(row) -> float:
    return row["response_time"] if row is not None and row["valid"] else math.inf


def family_of(row) -> str:
    return "maps" if row["family"] == "movingai" else row["family"]


def cells(rows) -> dict[tuple, dict[str, dict[str, dict]]]:
    """(is map, family, family or map name, N) -> instance -> series -> row."""
    out: dict[tuple, dict[str, dict[str, dict]]] = defaultdict(lambda: defaultdict(dict))
    for row, label in zip(rows, series_labels(rows), strict=True):
        name = row["family"] if row["family"] != "movingai" else row["map"].removesuffix(".map")
        key = (row["family"] == "movingai", row["family"], name, row["n_robots"])
        out[key][row["instance"]][label] = row
    return out


def comparison_tables(rows) -> str:
    lines = [
        "| family / map | N | " + " | ".join(SERIES) + " | lns / stsf-n | lns within 0.5 % "
        "| lns R_C / R_T |",
        "|---|---:|" + "---:|" * (len(SERIES) + 3),
    ]
    per_family: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    for key, instances in sorted(cells(rows).items()):
        complete = [d for d in instances.values() if all(s in d for s in SERIES)]
        if not complete:
            continue
        medians = [statistics.median(response_time(d.get(s)) for d in complete) for s in SERIES]
        ratios = [response_time(d[LNS]) / response_time(d["stsf-n"]) for d in complete]
        within = [
            response_time(d[LNS]) <= NEAR_BEST * min(response_time(d[s]) for s in SERIES[1:])
            for d in complete
        ]
        shares = [
            d[LNS]["computation_time"] / d[LNS]["response_time"]
            for d in complete
            if d[LNS]["valid"]
        ]
        family = per_family["maps" if key[0] else key[1]]
        family["ratio"] += ratios
        family["within"] += within
        family["share"] += shares
        cols = " | ".join(f"{m:.1f}" if math.isfinite(m) else "no plan" for m in medians)
        lines.append(
            f"| {key[2]} | {key[3]} | {cols} | {statistics.median(ratios):.3f} "
            f"| {sum(within)}/{len(within)} | {100 * statistics.median(shares):.1f} % |"
        )
    lines += [
        "",
        "| family | instances | lns / stsf-n median | lns within 0.5 % of the best other "
        "| lns R_C / R_T median |",
        "|---|---:|---:|---:|---:|",
    ]
    everything: list[bool] = []
    for name, family in per_family.items():
        everything += family["within"]
        lines.append(
            f"| {name} | {len(family['ratio'])} | {statistics.median(family['ratio']):.3f} "
            f"| {sum(family['within'])}/{len(family['within'])} "
            f"| {100 * statistics.median(family['share']):.2f} % |"
        )
    share = 100 * sum(everything) / len(everything)
    lines.append(
        f"| all | {len(everything)} | | {sum(everything)}/{len(everything)} ({share:.1f} %) | |"
    )
    return "\n".join(lines)


def stsf_n_against_bound(rows) -> str:
    """Per family: how far stsf-n's R_A can be from the optimum, by the best proven bound any
    planner found on the instance."""
    bound: dict[str, float] = defaultdict(float)
    for row in rows:
        if row["lower_bound"] is not None and math.isfinite(row["lower_bound"]):
            bound[row["instance"]] = max(bound[row["instance"]], row["lower_bound"])
    gaps: dict[str, list[float]] = defaultdict(list)
    for row, label in zip(rows, series_labels(rows), strict=True):
        if label == "stsf-n" and row["valid"]:
            ra = row["actuation_time"]
            gaps[family_of(row)].append((ra - bound[row["instance"]]) / ra)
    lines = [
        "| family | stsf-n proven optimal | largest gap to the best bound |",
        "|---|---:|---:|",
    ]
    for name, values in gaps.items():
        optimal = sum(g < 1e-6 for g in values)
        lines.append(f"| {name} | {optimal}/{len(values)} | {100 * max(values):.2f} % |")
    return "\n".join(lines)


def main(path: str) -> None:
    rows = typed_rows(load_results(path))
    labelled = list(zip(rows, series_labels(rows), strict=True))
    valid = {s: sum(1 for r, lab in labelled if lab == s and r["valid"]) for s in SERIES}
    print(comparison_tables(rows), end="\n\n")
    print("valid plans:", ", ".join(f"{s} {n}" for s, n in valid.items()), end="\n\n")
    print(regret_table(rows, markdown=True), end="\n\n")
    print(stsf_n_against_bound(rows))


if __name__ == "__main__":
    main(sys.argv[1])

"""`stsf report`: figures and summary from result rows (synthetic ones and real sequential runs)."""

from __future__ import annotations

import csv
import json
import math
import random

import numpy as np
import pytest
from PIL import Image

from stsf.benchmarks.cli import main
from stsf.benchmarks.plots import report
from stsf.benchmarks.result_rows import COLUMNS, load_rows

FIGURES = ("fig5-response-time", "fig1-tradeoff", "profile-response-time", "profile-actuation-time")


def make_row(instance, planner, valid=True, rc=None, ra=None, **extra) -> dict:
    """A schema row; R_T is filled in from R_C + R_A for valid rows."""
    row = dict.fromkeys(COLUMNS)
    row.update(
        instance=instance,
        family=extra.pop("family", "paper"),
        n_robots=extra.pop("n_robots", 10),
        seed=extra.pop("seed", 1),
        planner=planner,
        options=extra.pop("options", {}),
        status=extra.pop("status", "feasible" if valid else "no_solution"),
        valid=valid,
        computation_time=rc,
        actuation_time=ra if valid else None,
        response_time=rc + ra if valid and rc is not None and ra is not None else None,
        static_bound=extra.pop("static_bound", 100.0),
        trace=extra.pop("trace", []),
    )
    row.update(extra)
    return row


def synthetic_rows(seeds: int = 3, sizes=(20, 40)) -> list[dict]:
    """Rows shaped like a real Fig. 5 sweep: fast heuristics with anytime traces, exact planners
    whose R_C explodes with n and that time out (no numbers) at the largest size."""
    rng = random.Random(5)
    rows = []
    for n in sizes:
        for seed in range(1, seeds + 1):
            name = f"paper-n{n}-s{seed}"
            common = {"n_robots": n, "seed": seed, "static_bound": 180.0 + seed}
            best = 200.0 * (1 + 0.004 * n)
            rc1 = 0.002 * n
            ra1 = best * 1.3
            rows.append(make_row(name, "stsf-1", True, rc1, ra1, trace=[[rc1, ra1]], **common))
            trace, ra = [], ra1
            for k in range(4 + seed):
                ra = min(ra, best * (1.02 + 0.28 * math.exp(-k / 2)))
                trace.append([rc1 * (k + 1), ra])
            rows.append(
                make_row(
                    name, "stsf-n", True, *trace[-1], trace=trace, iterations=len(trace), **common
                )
            )
            rcm = 0.002 * n**2.2 * (1 + rng.random())
            if n == max(sizes) and seed == 1:
                rows.append(make_row(name, "milp", False, 60.0, None, status="timeout", **common))
            else:
                rows.append(
                    make_row(name, "milp", True, rcm, best, lower_bound=best, gap=0.0, **common)
                )
    return rows


def write_csv(rows, path) -> None:
    """The CSV convention of results files: empty cells for None, true/false, JSON strings."""
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(COLUMNS)
        for row in rows:
            cells = []
            for c in COLUMNS:
                value = row.get(c)
                if value is None:
                    cells.append("")
                elif isinstance(value, bool):
                    cells.append("true" if value else "false")
                elif isinstance(value, dict | list):
                    cells.append(json.dumps(value))
                else:
                    cells.append(str(value))
            writer.writerow(cells)


def write_jsonl(rows, path) -> None:
    path.write_text("".join(json.dumps({c: r.get(c) for c in COLUMNS}) + "\n" for r in rows))


# ----------------------------------------------------------------------------- reading


def test_csv_and_jsonl_read_to_the_same_typed_rows(tmp_path):
    rows = synthetic_rows(seeds=2)
    write_csv(rows, tmp_path / "r.csv")
    write_jsonl(rows, tmp_path / "r.jsonl")
    from_csv = load_rows(tmp_path / "r.csv")
    from_jsonl = load_rows(tmp_path / "r.jsonl")
    assert len(from_csv) == len(rows)
    for a, b in zip(from_csv, from_jsonl, strict=True):
        for column in ("instance", "planner", "valid", "n_robots", "trace", "gap"):
            assert a[column] == b[column], column
        for column in ("computation_time", "actuation_time", "response_time"):
            assert (
                a[column] == pytest.approx(b[column])
                if b[column] is not None
                else a[column] is None
            )
    timeout = next(r for r in from_csv if r["status"] == "timeout")
    assert timeout["valid"] is False and timeout["actuation_time"] is None
    assert isinstance(from_csv[1]["trace"], list) and len(from_csv[1]["trace"]) > 1


@pytest.mark.parametrize(
    "content, fragment",
    [("", "no result rows"), ("instance,planner\n", "missing columns")],
)
def test_report_rejects_bad_results_files(tmp_path, capsys, content, fragment):
    bad = tmp_path / "bad.csv"
    bad.write_text(content)
    assert main(["report", str(bad), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert fragment in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_report_on_a_missing_file_or_into_a_file_exits_2(tmp_path, capsys):
    assert main(["report", str(tmp_path / "nope.csv"), "-o", str(tmp_path / "o")]) == 2
    results = tmp_path / "r.csv"
    write_csv(synthetic_rows(seeds=1), results)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["report", str(results), "-o", str(blocker)]) == 2
    assert "not a directory" in capsys.readouterr().err


# ----------------------------------------------------------------------------- the whole report


def _check_outputs(out, with_tradeoff=True):
    for stem in FIGURES:
        if stem == "fig1-tradeoff" and not with_tradeoff:
            assert not (out / f"{stem}.png").exists()
            continue
        with Image.open(out / f"{stem}.png") as image:
            assert image.width > 400 and image.height > 300
        assert "<svg" in (out / f"{stem}.svg").read_text()[:2000]
    return (out / "summary.md").read_text()


def test_report_from_synthetic_and_real_rows(tmp_path, capsys):
    from stsf.benchmarks.harness.sweep import SweepSpec, run_sweep

    real_csv = tmp_path / "real.csv"
    spec = SweepSpec(planners=["sequential"], robots=[5, 8], seeds=2, time_limit=30)
    real = run_sweep(spec, real_csv, workers=2, progress=False)
    assert len(real) == 4 and all(r["valid"] for r in real)
    combined = tmp_path / "combined.jsonl"
    write_jsonl(synthetic_rows() + load_rows(real_csv), combined)

    assert main(["report", str(combined), "-o", str(tmp_path / "out")]) == 0
    assert "wrote 9 files" in capsys.readouterr().err
    summary = _check_outputs(tmp_path / "out")
    sequential = _table_line(summary, "sequential", robots=5)
    assert sequential[3:5] == ["2", "100%"] and float(sequential[6]) > 0
    assert "![fig1-tradeoff](fig1-tradeoff.png)" in summary
    # The milp timeout at 40 robots costs it its success rate, not a number.
    milp_40 = _table_line(summary, "milp", robots=40)
    assert milp_40[4] == "67%" and milp_40[-1] == "timeout"
    assert "Median R_T relative to stsf-n" in summary

    # Real rows alone: no anytime trace, so Fig. 1 is skipped with a note.
    assert main(["report", str(real_csv), "-o", str(tmp_path / "seq"), "--formats", "png,svg"]) == 0
    summary = _check_outputs(tmp_path / "seq", with_tradeoff=False)
    assert "Fig. 1 (trade-off) skipped" in summary


# ----------------------------------------------------------------------------- performance profiles


def profile_rows() -> list[dict]:
    """Hand-made: A all solved; B r failed; C only r valid (p's plan was invalid); D nobody; E only
    p ran it (left out). p ran A twice (8 and 12 -> median 10)."""
    return [
        make_row("A", "p", True, 0.0, 8.0),
        make_row("A", "p", True, 0.0, 12.0),
        make_row("A", "q", True, 0.0, 20.0),
        make_row("A", "r", True, 0.0, 40.0),
        make_row("B", "p", True, 0.0, 30.0),
        make_row("B", "q", True, 0.0, 15.0),
        make_row("B", "r", False, 5.0, None, status="timeout"),
        make_row("C", "p", False, 0.0, None, status="feasible", actuation_time=1.0),
        make_row("C", "q", False, 1.0, None),
        make_row("C", "r", True, 0.0, 8.0),
        make_row("D", "p", False, 1.0, None),
        make_row("D", "q", False, 1.0, None, status="error"),
        make_row("D", "r", False, 1.0, None),
        make_row("E", "p", True, 0.0, 1.0),
    ]


def test_performance_profile_ratios_and_fractions_by_hand():
    prof = report.performance_profile(profile_rows(), "R_T")
    assert prof.instances == ["A", "B", "C", "D"] and prof.dropped == ["E"]
    inf = math.inf
    assert prof.ratios["p"].tolist() == [1.0, 2.0, inf, inf]
    assert prof.ratios["q"].tolist() == [2.0, 1.0, inf, inf]
    assert prof.ratios["r"].tolist() == [4.0, inf, 1.0, inf]
    assert prof.fraction("p", 1.0) == 0.25
    assert prof.fraction("p", 1.999) == 0.25
    assert prof.fraction("p", 2.0) == 0.5
    assert prof.fraction("p", 1e9) == 0.5  # failures never count, however large tau
    assert prof.fraction("r", 3.9) == 0.25 and prof.fraction("r", 4.0) == 0.5
    assert prof.tau_max() == pytest.approx(4.4)
    taus, frac = prof.curve("r")
    assert taus.tolist() == pytest.approx([1.0, 4.0, 4.4])
    assert frac.tolist() == [0.25, 0.5, 0.5]
    taus, frac = prof.curve("q")
    assert taus.tolist() == pytest.approx([1.0, 2.0, 4.4]) and frac.tolist() == [0.25, 0.5, 0.5]


def test_near_best_table_reads_the_profile_at_its_factors():
    rows = [
        make_row("A", "p", True, 0.0, 100.0),
        make_row("A", "q", True, 0.0, 100.4),  # within 0.5 %
        make_row("B", "p", True, 0.0, 100.0),
        make_row("B", "q", True, 0.0, 103.0),  # within 5 % only
        make_row("C", "p", True, 0.0, 120.0),
        make_row("C", "q", True, 0.0, 100.0),
    ]
    lines = {
        line.split()[0]: line.split()[2:]
        for line in report.near_best_table(rows, markdown=False).splitlines()[2:]
    }
    assert lines["p"] == ["67%", "67%", "67%"]
    assert lines["q"] == ["67%", "67%", "100%"]
    assert report.near_best_table(rows[:1]) == ""


def test_performance_profile_of_actuation_time_and_plot():
    prof = report.performance_profile(profile_rows(), "actuation_time")
    # Same R_C = 0 on the solved runs, so R_A ratios equal the R_T ratios.
    assert prof.ratios["q"].tolist() == [2.0, 1.0, math.inf, math.inf]
    fig = report.plot_profile(prof)
    ax = fig.axes[0]
    assert ax.get_xscale() == "log"
    lines = {line.get_label().split(" (")[0]: line for line in ax.get_lines()}
    x, y = lines["p"].get_data()
    assert list(x) == pytest.approx([1.0, 2.0, 4.4]) and list(y) == [0.25, 0.5, 0.5]


def test_profile_rejects_unknown_metric():
    with pytest.raises(ValueError, match="unknown metric"):
        report.performance_profile(profile_rows(), "speed")


# ----------------------------------------------------------------------------- medians, summary


def summary_rows() -> list[dict]:
    rows = [
        make_row(f"paper-n10-s{k}", "slow", True, rc, ra, static_bound=50.0, gap=gap)
        for k, (rc, ra, gap) in enumerate(
            [(1.0, 100.0, 0.1), (3.0, 300.0, None), (2.0, 200.0, 0.3)]
        )
    ]
    rows.append(make_row("paper-n10-s3", "slow", False, 9.0, None, status="timeout"))
    rows += [
        make_row(f"paper-n10-s{k}", "flaky", True, 0.5, 90.0, static_bound=50.0) for k in range(2)
    ]
    rows += [make_row(f"paper-n10-s{k}", "flaky", False, 0.5, None) for k in (2, 3)]
    return rows


def _table_line(text: str, planner: str, robots: int = 10) -> list[str]:
    """Cells of the first markdown table row of (robots, planner)."""
    for line in text.splitlines():
        cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
        if len(cells) > 2 and cells[1] == str(robots) and cells[2] == planner:
            return cells
    raise AssertionError(f"no row for {planner} at {robots} robots in:\n{text}")


def test_summary_medians_count_only_valid_rows():
    text = report.summary_table(summary_rows())
    fam, n, planner, runs, success, rc, ra, rt, ratio, gap, failures = _table_line(text, "slow")
    assert (fam, n, runs, success) == ("paper", "10", "4", "75%")
    assert (rc, ra, rt) == ("2", "200.0", "202.0")  # the timeout's R_C = 9 s is not a number
    assert ratio == "4.000" and gap == "0.200" and failures == "timeout"
    flaky = _table_line(text, "flaky")
    assert flaky[3:5] == ["4", "50%"] and flaky[-1] == "no_solution x2"
    # Best per size: the higher success rate wins before the lower median R_T.
    assert report.best_per_size(summary_rows()) == {("paper", 10): "slow"}


def test_fig5_stacks_median_ra_and_rc():
    fig = report.fig5(summary_rows())
    ax = fig.axes[0]
    bars = [p for p in ax.patches if p.get_width() > 0]
    heights = sorted((round(p.get_y(), 6), round(p.get_height(), 6)) for p in bars)
    # slow: R_A median 200 with R_C median 2 on top; flaky: 90 + 0.5.
    assert heights == [(0.0, 90.0), (0.0, 200.0), (90.0, 0.5), (200.0, 2.0)]
    notes = [t.get_text() for t in ax.texts]
    assert sorted(notes) == ["2/4", "3/4"]
    assert ax.get_yscale() == "linear"
    assert report.fig5(summary_rows(), log=True).axes[0].get_yscale() == "log"


def test_colours_are_the_same_in_every_figure():
    rows = synthetic_rows()
    bars = report.fig5(rows).axes[0].patches
    prof = report.plot_profile(report.performance_profile(rows)).axes[0]
    for line in prof.get_lines():
        planner = line.get_label().split(" (")[0]
        assert line.get_color() == report.planner_color(planner)
    bar_colours = {tuple(np.round(b.get_facecolor()[:3], 3)) for b in bars}
    from matplotlib.colors import to_rgb

    for planner in ("stsf-1", "stsf-n", "milp"):
        assert tuple(np.round(to_rgb(report.planner_color(planner)), 3)) in bar_colours


def test_option_variants_become_separate_series():
    rows = [
        make_row("A", "stsf-k", True, 1.0, 10.0, options={"iterations": 5}),
        make_row("A", "stsf-k", True, 2.0, 9.0, options={"iterations": 20}),
        make_row("A", "milp", True, 1.0, 9.0, options={"time_limit": 60}),
    ]
    assert report.series_labels(rows) == [
        "stsf-k (iterations=5)",
        "stsf-k (iterations=20)",
        "milp",
    ]


# ----------------------------------------------------------------------------- Fig. 1


def test_trace_curves_and_median_curve():
    curves = report.trace_curves(
        make_row("A", "stsf-n", True, 0.3, 90.0, trace=[[0.1, 100.0], [0.2, 95.0], [0.3, 90.0]])
    )
    assert curves["k"].tolist() == [1, 2, 3]
    assert curves["R_T"].tolist() == pytest.approx([100.1, 95.2, 90.3])
    ks, med = report.median_curve(
        [np.array([3.0, 2.0, 1.0]), np.array([5.0, 4.0]), np.array([7.0])]
    )
    # k = 3 has one of three runs left: the median stops at k = 2.
    assert ks.tolist() == [1, 2] and med.tolist() == [5.0, 3.0]


def test_tradeoff_marks_lemma1_stops_and_needs_traces():
    rows = synthetic_rows()
    fig = report.tradeoff(rows)
    assert len(fig.axes) == 3 * 2  # (R_A, R_C, R_T) x two sizes
    stars = [line for line in fig.axes[0].get_lines() if line.get_marker() == "*"]
    assert len(stars) == 3  # one per stsf-n run at 20 robots; stsf-1 has a single entry
    with pytest.raises(ValueError, match="anytime trace"):
        report.tradeoff([r for r in rows if r["planner"] == "milp"])


def test_fig5_draws_one_family_into_given_axes():
    from matplotlib.figure import Figure

    rows = summary_rows() + [
        make_row("crossing-n10-s1", "slow", True, 1.0, 50.0, family="crossing")
    ]
    assert len(report.fig5(rows).axes) == 2  # a panel per family
    ax = Figure().subplots()
    report.fig5(rows, family="crossing", ax=ax)
    assert ax.get_title() == "family: crossing" and len(ax.patches) == 2
    with pytest.raises(ValueError, match="several families"):
        report.fig5(rows, ax=Figure().subplots())


def test_report_files_are_reproducible(tmp_path):
    rows = summary_rows()
    first = report.write_report(rows, tmp_path / "a", formats=("svg",))
    second = report.write_report(rows, tmp_path / "b", formats=("svg",))
    for a, b in zip(first, second, strict=True):
        assert a.read_bytes() == b.read_bytes(), a.name  # no dates, fixed SVG ids


# ----------------------------------------------------------------------------- stopping rules


def _stop_rows() -> list[dict]:
    """stsf-lns with its default rule (rt, no option) and with stop=limit; cpsat with both
    rules given explicitly; a planner without a rule."""
    rows = []
    for seed in (1, 2):
        name = f"paper-n10-s{seed}"
        common = {"seed": seed}
        rows.append(make_row(name, "stsf-1", True, 0.01, 120.0, **common))
        rows.append(make_row(name, "stsf-lns", True, 0.5, 110.0, **common))
        long_trace = [[0.1, 120.0], [0.4, 109.0], [30.0, 108.0]]
        rows.append(
            make_row(name, "stsf-lns", True, 30.0, 108.0, options={"stop": "limit"},
                     trace=long_trace, time_limit=60.0, **common)
        )  # fmt: skip
        rows.append(make_row(name, "cpsat", True, 2.0, 110.0, options={"stop": "rt"}, **common))
        rows.append(
            make_row(name, "cpsat", True, 60.0, 105.0, options={"stop": "limit"},
                     trace=[[1.0, 112.0], [5.0, 106.0]], time_limit=60.0, **common)
        )  # fmt: skip
    return rows


def test_oracle_response_time_is_the_best_stopping_point_of_the_trace():
    from stsf.benchmarks.regret import oracle_response_time

    row = make_row("x", "cpsat", True, 10.0, 100.0, trace=[[1.0, 130.0], [3.0, 105.0]])
    assert oracle_response_time(row) == pytest.approx(108.0)  # 3 s + 105 s beats 10 + 100
    row["trace"] = [[1.0, 130.0], [None, 90.0], [9.0, 100.0]]  # an unusable point is skipped
    assert oracle_response_time(row) == pytest.approx(109.0)
    row["trace"] = []  # only the final plan
    assert oracle_response_time(row) == pytest.approx(110.0)
    assert oracle_response_time(make_row("x", "cpsat", False, 10.0, None)) is None


def test_regret_of_rt_against_the_same_planners_long_run_by_hand():
    from stsf.benchmarks.regret import regret_summary, regrets

    rows = _stop_rows()
    # A second, shorter limit run of cpsat on seed 1 is ignored: the longest limit counts.
    rows.append(
        make_row("paper-n10-s1", "cpsat", True, 5.0, 200.0, options={"stop": "limit"},
                 trace=[[5.0, 200.0]], time_limit=5.0)
    )  # fmt: skip
    # An rt run without a valid plan on a third instance: regret infinity.
    rows.append(make_row("paper-n10-s3", "cpsat", False, 3.0, None, options={"stop": "rt"}))
    rows.append(make_row("paper-n10-s3", "cpsat", True, 60.0, 150.0, options={"stop": "limit"}))
    # An rt run whose long run failed has no oracle: left out.
    rows.append(make_row("paper-n10-s4", "cpsat", True, 3.0, 99.0, options={"stop": "rt"}))
    rows.append(make_row("paper-n10-s4", "cpsat", False, 60.0, None, options={"stop": "limit"}))
    found = {(r.series, r.instance): r for r in regrets(rows)}
    assert set(found) == {
        ("cpsat", "paper-n10-s1"),
        ("cpsat", "paper-n10-s2"),
        ("cpsat", "paper-n10-s3"),
        ("stsf-lns", "paper-n10-s1"),
        ("stsf-lns", "paper-n10-s2"),
    }
    lns = found[("stsf-lns", "paper-n10-s1")]  # default rule rt: 110.5 against 0.4 + 109
    assert lns.oracle == pytest.approx(109.4) and lns.regret == pytest.approx(110.5 / 109.4 - 1)
    cp = found[("cpsat", "paper-n10-s1")]  # 112 against min(1 + 112, 5 + 106, 60 + 105) = 111
    assert cp.oracle == pytest.approx(111.0) and cp.regret == pytest.approx(112.0 / 111.0 - 1)
    assert found[("cpsat", "paper-n10-s3")].regret == math.inf
    summary = {s["series"]: s for s in regret_summary(rows)}
    assert summary["cpsat"]["instances"] == 3 and summary["cpsat"]["failed"] == 1
    assert summary["cpsat"]["median"] == pytest.approx(112.0 / 111.0 - 1)
    assert summary["cpsat"]["max"] == math.inf
    assert summary["stsf-lns"]["max"] == pytest.approx(110.5 / 109.4 - 1)
    assert not regrets([r for r in rows if r["planner"] == "stsf-1"])


def test_rows_that_differ_by_stop_are_separate_series_everywhere(tmp_path, capsys):
    rows = _stop_rows()
    labels = set(report.series_labels(report.typed_rows(rows)))
    assert labels == {"stsf-1", "stsf-lns", "stsf-lns [stop=limit]", "cpsat", "cpsat [stop=rt]"}
    assert report.base_planner("stsf-k (iterations=5) [stop=rt]") == "stsf-k"
    assert report.ordered_labels(labels).index("stsf-lns") < report.ordered_labels(labels).index(
        "stsf-lns [stop=limit]"
    )
    assert report.planner_color("stsf-lns [stop=limit]", labels) != report.planner_color(
        "stsf-lns", labels
    )
    assert set(report.performance_profile(rows).labels) == labels
    table = report.summary_table(rows)
    assert "| stsf-lns [stop=limit] |" in table and "| cpsat [stop=rt]" in table
    results = tmp_path / "stop.csv"
    write_csv(rows, results)
    assert main(["report", str(results), "-o", str(tmp_path / "out"), "--formats", "png"]) == 0
    printed = capsys.readouterr().out
    assert "median regret" in printed and "oracle R_T" in printed
    summary = (tmp_path / "out" / "summary.md").read_text()
    assert "### Oracle regret of stop=rt" in summary
    assert "| stsf-lns |" in summary and "| cpsat    |" in summary


def test_old_format_results_files_still_report(tmp_path, capsys):
    from pathlib import Path

    old = Path(__file__).resolve().parents[1] / "benchmarks" / "results" / "paper-fig5.csv"
    assert "map" not in old.read_text().splitlines()[0].split(",")
    out = tmp_path / "old-report"
    assert main(["report", str(old), "-o", str(out), "--formats", "png"]) == 0
    summary = (out / "summary.md").read_text()
    assert "| paper  |    240 | stsf-n" in summary and "Oracle regret" not in summary
    rows = load_rows(old)
    assert all(r["map"] is None for r in rows)


def test_map_rows_are_grouped_per_map():
    rows = [
        make_row("w-a50", "stsf-n", True, 0.1, 260.0, family="movingai", n_robots=50,
                 map="warehouse-10-20-10-2-1.map", paths="avoid-endpoints"),
        make_row("r-a50", "stsf-n", True, 0.1, 90.0, family="movingai", n_robots=50,
                 map="room-32-32-4.map", paths="shortest"),
    ]  # fmt: skip
    families = [g.family for g in report.group_rows(rows)]
    assert families == [
        "movingai: room-32-32-4 (shortest)",
        "movingai: warehouse-10-20-10-2-1 (avoid-endpoints)",
    ]

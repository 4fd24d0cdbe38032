"""The report's statistics against known figures, its tables, the comparison and the plots."""

from __future__ import annotations


import pytest

from treehound.evaluation.backends import ProgressBar
from treehound.evaluation.report import compare, fisher_exact, markdown_report, plot, stats, table, wilson_interval


@pytest.mark.parametrize("k, n, low, high", [
    (8, 10, 0.490, 0.943),     # the textbook figures (Wilson 1927; Newcombe 1998, method 3)
    (0, 10, 0.000, 0.278),
    (10, 10, 0.722, 1.000),
    (1, 10, 0.018, 0.404),
    (81, 263, 0.255, 0.366),   # Newcombe 1998, table I
    (15, 148, 0.0624, 0.1605),
])
def test_wilson_interval_matches_known_figures(k, n, low, high):
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(low, abs=6e-4) and hi == pytest.approx(high, abs=6e-4)


def test_wilson_interval_edges():
    assert wilson_interval(0, 0) == (0.0, 1.0)
    assert all(wilson_interval(0, n)[0] == 0.0 and wilson_interval(n, n)[1] == 1.0 for n in range(1, 200))
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


@pytest.mark.parametrize("a, na, b, nb, p", [
    (1, 4, 3, 4, 0.4857),          # Fisher's tea-tasting table [[3, 1], [1, 3]]
    (10, 10, 0, 10, 1.0825e-5),    # 2 / C(20, 10)
    (7, 12, 2, 12, 0.0894),
    (5, 10, 5, 10, 1.0),
])
def test_fisher_exact_matches_known_p_values(a, na, b, nb, p):
    assert fisher_exact(a, na, b, nb) == pytest.approx(p, rel=2e-3)


def test_fisher_exact_is_symmetric():
    assert fisher_exact(3, 20, 15, 20) == pytest.approx(fisher_exact(15, 20, 3, 20))
    assert fisher_exact(0, 0, 3, 4) == 1.0


def record(pattern, outcome, goal=True, t=10.0, family="f", vlm=4, det=100):
    summary = {"outcome": outcome, "sim_time_s": t, "vlm_calls": vlm, "detector_calls": det, "pattern": pattern}
    r = {"key": f"{pattern}{outcome}{t}{goal}", "pattern": pattern, "family": family, "has_goal": goal,
         "outcome": outcome}
    if outcome == "error":
        r["error"] = "worker killed by SIGKILL"
    else:
        r["summary"] = summary
    return r


RUN = ([record("sequential", "success", t=t) for t in (10.0, 20.0, 30.0, 40.0)]
       + [record("sequential", "timeout"), record("sequential", "failure", goal=False),
          record("sequential", "false_success", goal=False), record("sequential", "error")]
       + [record("yolo_only", "false_success", family="g"), record("yolo_only", "success", family="g", t=5.0)])


def test_stats_count_rates_over_worlds_with_a_goal():
    s = stats([r for r in RUN if r["pattern"] == "sequential"])
    assert (s["episodes"], s["errors"], s["with_goal"], s["successes"]) == (8, 1, 5, 4)
    assert s["success_rate"] == 0.8 and s["false_successes"] == 1 and s["timeouts"] == 1
    assert (s["no_goal"], s["refused"]) == (2, 1)
    assert s["median_time_s"] == 25.0 and s["p90_time_s"] == pytest.approx(37.0)
    assert (s["wilson_low"], s["wilson_high"]) == wilson_interval(4, 5)


def test_table_has_a_row_per_pattern_and_per_family():
    text = table(RUN)
    rows = [line for line in text.splitlines()[2:]]
    assert len(rows) == 2 and rows[0].startswith("| sequential | 8 | 80 % (4/5) | 38–96 % | 1 | 1 | 1/2 | 25.0 / 37.0")
    assert rows[0].endswith("| 1 |")
    assert "| yolo_only | g |" in table(RUN, by_family=True)
    report = markdown_report(RUN, "t", command="treehound eval x")
    assert "## Per pattern and world family" in report and "worker killed by SIGKILL" in report


def test_compare_marks_a_significant_difference():
    better = [record("sequential", "success", t=float(i)) for i in range(20)]
    worse = [record("sequential", "success", t=float(i)) for i in range(8)] + \
        [record("sequential", "failure", t=float(i)) for i in range(12)]
    line = compare(better, worse, "a", "b").splitlines()[2]
    assert "| sequential | 100 % (20/20) | 40 % (8/20) | +60 |" in line and "| yes |" in line
    same = compare(better, better).splitlines()[2]
    assert "| +0 |" in same and "| no |" in same


def test_plots_are_png_files(tmp_path):
    written = plot(RUN, tmp_path, "test")
    assert [p.name for p in written] == ["success.png", "time_to_goal.png"]
    for path in written:
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 5000


def test_plots_take_rates_of_zero_and_one(tmp_path):
    runs = [record("a", "success", t=float(t)) for t in range(7)] + [record("b", "failure") for _ in range(7)]
    assert len(plot(runs, tmp_path, "edges")) == 2


def test_eta_reads_the_mean_rate():
    assert ProgressBar.eta(60.0, 0, 10) == "?"
    assert ProgressBar.eta(60.0, 2, 10) == "4m00s"
    assert ProgressBar.eta(3600.0, 1, 3) == "2h00m"
    assert ProgressBar.eta(10.0, 5, 6) == "2s"

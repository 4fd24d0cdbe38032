"""Per-stage latency: the monitor's figures, and their presence in every run's summary.

Sizes are never asserted (they depend on the machine); presence and sanity are.
"""

from __future__ import annotations

import math

import pytest

from perception.latency import STAGES, LatencyMonitor, describe, format_table, fps
from sim.episode import arena_vantage_points, run_episode
from sim.robot import SimRobot
from sim.scenarios import get_scenario
from sim.truth_detector import GroundTruthDetector
from trees.driver import run_tree
from trees.missions import find_object


def test_median_and_p95_of_known_samples():
    monitor = LatencyMonitor()
    for ms in range(1, 101):
        monitor.record("tick", float(ms))
    monitor.record("tick", -1.0)  # a clock that went backwards is not a sample
    monitor.record("tick", math.inf)
    figures = monitor.summary()["tick"]
    assert figures["n"] == 100
    assert figures["median"] == pytest.approx(50.5)
    assert figures["p95"] == pytest.approx(95.05)
    assert describe([]) == {"n": 0}
    assert fps({"detector": {"median": 20.0}}) == 50.0 and fps({}) is None


def test_stages_come_out_in_pipeline_order_and_timing_a_block_records_it():
    monitor = LatencyMonitor()
    monitor.record("custom", 1.0)
    monitor.record("tick", 2.0)
    with monitor.time("render"):
        pass
    assert list(monitor.summary()) == ["render", "tick", "custom"]
    assert monitor.samples("render")[0] >= 0.0
    assert "render" in format_table(monitor.summary())


def test_every_run_summary_carries_sane_per_stage_figures():
    summary = run_episode("ball_in_view", detector="yolo").summary
    latency = summary["latency_ms"]
    for stage in ("render", "detector_pre", "detector_inference", "detector_post", "detector", "tracker",
                  "servo", "tick"):
        figures = latency[stage]
        assert figures["n"] > 0, stage
        assert 0.0 <= figures["median"] <= figures["p95"], (stage, figures)
    assert latency["detector"]["n"] == summary["detector_calls"]
    assert latency["tick"]["n"] == summary["ticks"]
    assert summary["detector_fps"] > 0
    assert set(latency) <= set(STAGES)


def test_timing_never_changes_the_trace():
    scenario = get_scenario("ball_in_view")
    hashes = []
    for monitor in (None, LatencyMonitor()):
        with SimRobot(scenario, seed=3) as robot:
            root = find_object(robot, GroundTruthDetector(robot, seed=3),
                               vantage_points=arena_vantage_points(scenario))
            hashes.append(run_tree(root, robot, time_limit_s=scenario.time_limit_s, monitor=monitor).trace_sha256)
    assert hashes[0] == hashes[1]


def test_latency_text_view_on_request():
    import subprocess
    import sys

    def run(*extra: str) -> str:
        proc = subprocess.run([sys.executable, "-m", "treehound", "run", "--scenario", "ball_in_view", "--detector", "truth",
                               "--quiet", *extra], capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr
        return proc.stdout

    shown = run("--latency")
    assert "per-stage latency" in shown and "median ms" in shown
    assert any(line.split()[:1] == ["tick"] for line in shown.splitlines())
    assert "per-stage latency" not in run()

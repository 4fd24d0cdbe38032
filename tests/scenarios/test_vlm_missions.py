"""Scenario tests of the hybrid YOLO + VLM missions with the simulated VLM: what the robot did."""

from __future__ import annotations

import math

import py_trees
import pytest

from sim.episode import run_episode

PATTERNS = ["sequential", "parallel", "adaptive"]


def run(scenario, pattern, detector="truth", seed=0, vlm_options=None, **args):
    return run_episode(scenario, detector=detector, seed=seed, args={"pattern": pattern, **args},
                       vlm_options=vlm_options)


def distance(point, obj) -> float:
    return math.hypot(point[0] - obj.x, point[1] - obj.y)


@pytest.mark.parametrize("detector", ["truth", "yolo"])
@pytest.mark.parametrize("pattern", PATTERNS)
def test_red_among_distractors_reaches_the_red_ball(pattern, detector):
    ep = run("red_among_distractors", pattern, detector)
    s = ep.summary
    assert s["outcome"] == "success", s
    assert s["final_distance_m"] <= ep.scenario.success_radius_m and abs(s["final_bearing_deg"]) < 15
    assert s["stopped"] and s["pattern"] == pattern and s["vlm_calls"] >= 2
    verdict = py_trees.blackboard.Blackboard.storage["/verdict"]
    assert verdict.match and distance(verdict.world_point, ep.scenario.object("red")) < 0.5


def test_sequential_refuses_the_blue_and_green_balls():
    ep = run("red_among_distractors", "sequential")
    rejected = py_trees.blackboard.Blackboard.storage["/rejected_points"]
    near = {name for name in ("blue", "green", "red")
            if any(distance(p, ep.scenario.object(name)) < 0.5 for p in rejected)}
    assert "red" not in near and near, rejected  # it looked at a wrong ball, refused it, moved on
    assert ep.summary["outcome"] == "success"


@pytest.mark.parametrize("pattern", PATTERNS + ["vlm_only"])
def test_only_blue_ball_never_false_success(pattern):
    ep = run("only_blue_ball", pattern)
    s = ep.summary
    assert s["outcome"] in ("failure", "timeout"), s
    assert s["stopped"]


def test_yolo_only_baseline_shows_its_false_success():
    assert run("only_blue_ball", "yolo_only").summary["outcome"] == "false_success"


@pytest.mark.parametrize("pattern", ["parallel", "adaptive"])
def test_hallucinating_vlm_is_rejected_and_the_mission_still_succeeds(pattern):
    grounding = 0
    for seed in range(4):
        ep = run("red_among_distractors", pattern, seed=seed, vlm_options={"hallucination_rate": 0.4})
        assert ep.summary["outcome"] == "success", ep.summary
        grounding += sum(r.startswith("grounding:") for r in ep.vlm.stats.reasons)
    assert grounding > 0


@pytest.mark.parametrize("pattern", ["parallel", "adaptive"])
def test_always_hallucinating_vlm_is_always_rejected(pattern):
    ep = run("red_among_distractors", pattern, vlm_options={"hallucination_rate": 1.0}, budget_s=60.0)
    assert ep.summary["outcome"] in ("failure", "timeout") and ep.summary["stopped"]
    reasons = ep.vlm.stats.reasons
    assert reasons and all(r.startswith("grounding:") for r in reasons), reasons
    assert py_trees.blackboard.Blackboard.storage["/vlm_sighting"] is None


def test_hallucinating_vlm_never_stops_at_a_wrong_place():
    ep = run("only_blue_ball", "parallel", seed=5, vlm_options={"hallucination_rate": 0.7})
    assert ep.summary["outcome"] in ("failure", "timeout") and ep.summary["stopped"]
    assert ep.summary["vlm_rejections"] > 0


@pytest.mark.parametrize("pattern", PATTERNS)
def test_vlm_that_never_answers_ends_by_the_mission_timeout_stopped(pattern):
    ep = run("red_among_distractors", pattern, vlm_options={"latency_s": math.inf}, budget_s=60.0)
    s = ep.summary
    assert s["outcome"] in ("failure", "timeout"), s
    assert s["stopped"] and ep.robot.last_command.is_zero()
    assert s["sim_time_s"] >= 60.0 - 0.11 or ep.root.status == py_trees.common.Status.FAILURE
    assert ep.vlm.stats.timeouts >= 1 or pattern != "sequential"


def test_adaptive_phase_history():
    ep = run("red_among_distractors", "adaptive")
    phases = ep.root.decorated.phases if hasattr(ep.root, "decorated") else ep.root.phases
    steps = [(c.source, c.dest) for c in phases.history]
    assert steps[0] == ("search", "approach") and steps[-1] == ("verify", "done")
    assert all(a[1] == b[0] for a, b in zip(steps, steps[1:]))


def test_query_outside_the_detector_classes_falls_back_to_vlm_locate():
    ep = run_episode("red_among_distractors", detector="truth", args={"query": "red sphere"})
    assert ep.summary["pattern"] == "vlm_only"
    assert ep.summary["outcome"] == "success", ep.summary


def test_same_seed_same_trace_with_the_vlm():
    a = run("red_among_distractors", "sequential", seed=11)
    b = run("red_among_distractors", "sequential", seed=11)
    assert a.summary["trace_sha256"] == b.summary["trace_sha256"]

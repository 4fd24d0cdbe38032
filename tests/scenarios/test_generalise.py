"""Generalisation: the sequential pattern on generated worlds no constant was tuned on.

The goal radii, stop distances, vote counts and rates of the missions were tuned on the
named scenarios; here they meet 20 worlds drawn by the suite generator (world seeds
5000-5019 of its own seed stream, never used for tuning) plus 3 without the goal, all run
through ``treehound eval``'s pool in one module-scoped run. The target: at least 90 %
success where there is a goal, and no false success anywhere. The ground-truth detector
keeps CI short; it tests the mission logic, not the detector's recall (the ``generalise``
suite of the bench runs the shipped YOLO model).
"""

from __future__ import annotations

import pytest

from treehound.evaluation.backends import run_pool
from treehound.evaluation.report import stats
from treehound.evaluation.suite import suite_from_dict

SUITE = {
    "name": "generalisation_test",
    "worlds": [
        {"family": "colour", "generate": {"seeds": {"start": 5000, "stop": 5020}, "arena": [7, 9],
                                          "distractors": [1, 3], "obstacles": [0, 1],
                                          "goal_distance": [1.5, 5.0], "time_limit_s": 120}},
        {"family": "nogoal", "generate": {"seeds": {"start": 5100, "stop": 5103}, "arena": [5, 6],
                                          "distractors": [2, 3], "obstacles": 0, "goal": False,
                                          "time_limit_s": 40}},
    ],
    "patterns": ["sequential"],
    "detectors": ["truth"],
    "vlm_profiles": ["default"],
}


@pytest.fixture(scope="module")
def records() -> list[dict]:
    suite = suite_from_dict(SUITE)
    out: list[dict] = []
    run_pool(suite.episodes(), workers=2, wall_s=600, memory_mb=6144, on_record=out.append)
    return out


def test_every_episode_ran(records):
    assert len(records) == 23
    assert [r for r in records if r["outcome"] == "error"] == []


def test_sequential_succeeds_on_at_least_90_percent_of_the_worlds_with_a_goal(records):
    s = stats(records)
    assert s["with_goal"] == 20
    failed = [(r["world"], r["outcome"]) for r in records if r["has_goal"] and r["outcome"] != "success"]
    assert s["success_rate"] >= 0.9, failed


def test_sequential_never_declares_a_false_success(records):
    false = [r["world"] for r in records if r["outcome"] == "false_success"]
    assert false == []
    assert all(r["outcome"] in ("failure", "timeout") and r["summary"]["stopped"]
               for r in records if not r["has_goal"])


def test_successes_stop_within_the_success_radius(records):
    for r in records:
        if r["outcome"] == "success":
            assert r["summary"]["final_distance_m"] <= r["summary"]["success_radius_m"]
            assert r["summary"]["stopped"]

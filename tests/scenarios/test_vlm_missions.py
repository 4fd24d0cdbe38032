"""Scenario tests of the hybrid YOLO + VLM missions with the simulated VLM: what the robot did.

The simulated VLM is the realistic one (deterministic per view, errors correlated with
distance and look-alikes, Qwen2.5-VL's native answers) unless a test says otherwise.
"""

from __future__ import annotations

import itertools
import math
import re

import py_trees
import pytest

from behaviours.approach_sighting import ApproachSighting
from behaviours.verify import VerifyTarget
from perception.vlm.opinions import Opinion, OpinionLedger, Viewpoint, decide, distinct_viewpoints
from sim.episode import arena_vantage_points, make_vlm, run_episode
from sim.robot import SimRobot
from sim.scenarios import get_scenario
from tests.scenarios.test_find_ball import assert_stopped_where_the_servo_stops
from trees.driver import run_tree
from trees.patterns import build_pattern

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
    assert_stopped_where_the_servo_stops(s)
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
def test_always_hallucinating_vlm_is_rejected_and_never_leads_anywhere_wrong(pattern):
    ep = run("red_among_distractors", pattern, vlm_options={"hallucination_rate": 1.0}, budget_s=60.0)
    assert ep.summary["outcome"] in ("failure", "timeout", "success") and ep.summary["stopped"]
    reasons = ep.vlm.stats.reasons
    assert reasons and all(r.startswith("grounding:") for r in reasons), reasons
    # Every box is drawn at random; one that grounds on depth stands on something real (the
    # exploring search looks at more of the room in its budget, so one may land on the ball
    # itself, which the detector and the verification then judge on their own): a sighting
    # that got through is on an object, never on the floor.
    sighting = py_trees.blackboard.Blackboard.storage["/vlm_sighting"]
    if sighting is not None:
        assert min(distance(sighting.world_point, o) for o in ep.scenario.objects) < 0.5, sighting.world_point


def test_hallucinating_vlm_never_stops_at_a_wrong_place():
    ep = run("only_blue_ball", "parallel", seed=5, vlm_options={"hallucination_rate": 0.7})
    assert ep.summary["outcome"] in ("failure", "timeout") and ep.summary["stopped"]
    assert ep.summary["vlm_rejections"] > 0


@pytest.mark.parametrize("pattern", PATTERNS)
def test_vlm_that_never_answers_ends_by_the_mission_timeout_stopped(pattern):
    ep = run("red_among_distractors", pattern, vlm_options={"latency_s": math.inf}, budget_s=60.0)
    s = ep.summary
    assert s["stopped"] and ep.robot.last_command.is_zero()
    # Silence is neither an answer nor a reason to decide anything: either the mission kept
    # looking until its budget ran out, or five questions in a row went unanswered (each after
    # the client's 20 robot seconds) and the run ended as an error that says so.
    if s["outcome"] == "error":
        # Five or more: two questions in flight at once (locate and a candidate's verify) can
        # both time out on the tick that trips the limit.
        in_a_row = re.search(r"failed on (\d+) requests in a row", s["error"])
        assert s["vlm_errors"] >= 5 and in_a_row and int(in_a_row.group(1)) >= 5, s
        assert "timed out" in s["vlm_error"], s
    else:
        assert s["outcome"] in ("failure", "timeout"), s
        assert s["sim_time_s"] >= 60.0 - 0.11, s
    assert ep.vlm.stats.calls >= 1 and ep.vlm.stats.timeouts >= 1, ep.vlm.stats
    storage = py_trees.blackboard.Blackboard.storage
    assert storage.get("/verdict") is None and storage.get("/vlm_sighting") is None
    assert not storage.get("/verified_points")


def test_adaptive_phase_history():
    ep = run("red_among_distractors", "adaptive")
    phases = ep.mission.phases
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
    assert a.summary["vlm_profile"] == "realistic" and a.summary["vlm_family"] == "qwen2.5-vl"


def _ledgers(root) -> set:
    return {node.ledger for node in root.iterate() if isinstance(node, VerifyTarget)}


@pytest.mark.parametrize("pattern", PATTERNS)
def test_every_opinion_comes_from_its_own_viewpoint(pattern):
    """A temperature-0 VLM says the same about the same view: no opinion is asked twice from one place."""
    ep = run("red_among_distractors", pattern, seed=2)
    assert ep.summary["outcome"] == "success", ep.summary
    (ledger,) = _ledgers(ep.root)  # one ledger shared by the candidate check and the close-up check
    assert isinstance(ledger, OpinionLedger)
    red = ep.scenario.object("red")
    on_red = ledger.opinions(None, (red.x, red.y, 0.1))
    assert sum(o.match for o in on_red) >= 2  # confirmed by two viewpoints
    assert sum(o.match for o in on_red) > sum(not o.match for o in on_red)
    for a, b in itertools.combinations(on_red, 2):
        assert distinct_viewpoints(a.viewpoint, b.viewpoint)


def test_the_ideal_profile_still_runs_the_missions():
    ep = run("red_among_distractors", "sequential", vlm_options={"profile": "ideal"})
    assert ep.summary["outcome"] == "success" and ep.summary["vlm_profile"] == "ideal"


class BlindDetector:
    """A detector that never sees anything: the VLM sights the ball, the detector cannot judge it."""

    def detect(self, image):
        return []


@pytest.mark.parametrize("pattern", ["parallel", "adaptive"])
def test_a_sighting_the_detector_cannot_judge_is_approached_then_rejected(pattern):
    scenario = get_scenario("red_among_distractors")
    red = scenario.object("red")
    closest = []
    with SimRobot(scenario, seed=1) as robot:
        vlm = make_vlm("sim", robot, seed=4)
        root = build_pattern(pattern, robot, BlindDetector(), vlm, "red ball", "sports ball",
                             arena_vantage_points(scenario), budget_s=100.0).root
        start = robot.pose().distance_to(red.x, red.y)

        nearer = []

        def on_tick(tick, tree):
            closest.append(robot.pose().distance_to(red.x, red.y))
            nearer.extend(len(closest) for n in tree.iterate()
                          if isinstance(n, ApproachSighting) and n.feedback_message.startswith("only the VLM"))

        result = run_tree(root, robot, time_limit_s=110.0, on_tick=on_tick)
        rejected = py_trees.blackboard.Blackboard.storage["/empty_sightings"]
        approachers = [n for n in root.iterate() if isinstance(n, ApproachSighting)]
        assert result.status != py_trees.common.Status.SUCCESS
        assert robot.last_command.is_zero()
    # It drove towards the VLM's sighting (it did not wait, facing it, from afar) ...
    assert min(closest) < 0.5 * start and min(closest) < 2.5
    # ... where the VLM still saw it from the first stop, went nearer for the detector ...
    assert nearer, "the VLM kept sighting the ball: the second look must be from nearer"
    assert min(closest[nearer[0]:]) < approachers[0].near_stop_m + 0.4 < min(closest[:nearer[0]])
    # ... and, with nothing the detector could judge there, gave that place up for the mission.
    assert any(distance(p, red) < 0.8 for p in rejected), rejected
    assert any(distance(p, red) < 0.8 for n in approachers for p in n.rejected_places)



def test_the_opinion_rules():
    """Two agreeing viewpoints decide; one wrong "no" is outvoted; a step at range is no new view."""
    assert decide(1, 0, votes=1, votes_to_reject=2) is True       # the candidate check lets it go on
    assert decide(1, 0, votes=2, votes_to_reject=2) is None       # the mission needs a second view
    assert decide(0, 1, votes=1, votes_to_reject=2) is None       # one "no" rejects nothing
    assert decide(2, 1, votes=2, votes_to_reject=2) is True
    assert decide(1, 2, votes=2, votes_to_reject=2) is False
    far, step = Viewpoint(0.0, 0.0, 20.0, 4.0), Viewpoint(0.3, 0.0, 22.0, 3.7)
    assert not distinct_viewpoints(far, step)                     # 30 cm at 4 m: the same view
    assert distinct_viewpoints(far, Viewpoint(1.5, 0.0, 28.0, 2.5))  # box grew 40 %
    ledger = OpinionLedger()
    ledger.add(7, (1.0, 1.0, 0.1), Opinion(False, 0.9, "orange", far))
    assert ledger.opinions(None, (1.2, 1.1, 0.1))[0].reason == "orange"  # found again by place
    assert not ledger.is_new(ledger.opinions(7, None), step) and ledger.is_new([], step)

"""The simulated VLM answers from what the frame shows, in the real VLM's text, with its latency."""

from __future__ import annotations

import math

import pytest

from perception.vlm import Vlm
from sim.robot import SimRobot
from sim.scenarios import get_scenario
from sim.sim_vlm import SimulatedVlm, color_name, describe_terms
from sim.truth_detector import GroundTruthDetector

PERFECT = dict(miss_rate=0.0, wrong_rate=0.0, hallucination_rate=0.0, malformed_rate=0.0)


def ask_locate(robot, vlm, description):
    pending = vlm.locate(robot.observe().rgb, description)
    for _ in range(100):
        robot.step(0.1)
        answer = pending.poll()
        if answer is not None:
            return answer
    return None


def test_descriptions():
    assert describe_terms("the red ball") == ("red", "sports ball", True)
    assert describe_terms("a crimson sphere") == ("red", "sports ball", True)
    assert describe_terms("the person in the blue shirt")[2] is False


def test_colour_is_measured_from_pixels():
    assert color_name([200, 30, 30]) == "red"
    assert color_name([30, 60, 200]) == "blue"
    assert color_name([40, 170, 50]) == "green"
    assert color_name([230, 230, 230]) == "white"


def test_locates_the_red_ball_among_others_and_answers_after_its_latency():
    with SimRobot(get_scenario("red_among_distractors")) as robot:
        backend = SimulatedVlm(robot, latency_s=3.0, latency_jitter_s=0.0, **PERFECT)
        vlm = Vlm(backend, robot.now)
        detector = GroundTruthDetector(robot, miss_rate=0.0, box_noise_px=0.0)
        truth = {d.object_id: d.box for d in detector.detect_observation(robot.observe())}
        start = robot.now()
        answer = ask_locate(robot, vlm, "red ball")
        assert answer.ok and answer.found
        assert robot.now() - start == pytest.approx(3.0, abs=0.11)
        red = truth["red"]
        assert abs(answer.box.x1 - red.x1) <= 1 and abs(answer.box.x2 - red.x2) <= 1


def test_verify_judges_the_crop():
    with SimRobot(get_scenario("red_among_distractors")) as robot:
        vlm = Vlm(SimulatedVlm(robot, latency_s=1.0, **PERFECT), robot.now)
        detector = GroundTruthDetector(robot, miss_rate=0.0, box_noise_px=0.0)
        observation = robot.observe()
        boxes = {d.object_id: d.box for d in detector.detect_observation(observation)}
        pending = {name: vlm.verify(observation.rgb, boxes[name], "red ball") for name in ("red", "blue", "green")}
        robot.step(3.0)
        answers = {name: p.poll() for name, p in pending.items()}
        assert answers["red"].match and not answers["blue"].match and not answers["green"].match
        assert "blue" in answers["blue"].reason


def test_hidden_object_is_not_found():
    with SimRobot(get_scenario("ball_behind_obstacle")) as robot:
        vlm = Vlm(SimulatedVlm(robot, latency_s=1.0, **PERFECT), robot.now)
        assert ask_locate(robot, vlm, "red ball").found is False


def test_never_answering_vlm_times_out_on_the_robot_clock():
    with SimRobot(get_scenario("ball_in_view")) as robot:
        vlm = Vlm(SimulatedVlm(robot, latency_s=math.inf), robot.now, timeout_s=5.0)
        pending = vlm.locate(robot.observe().rgb, "red ball")
        robot.step(4.9)
        assert pending.poll() is None
        robot.step(0.2)
        answer = pending.poll()
        assert answer is not None and "timed out" in answer.rejected


def test_failure_modes_go_through_the_parser():
    with SimRobot(get_scenario("ball_in_view")) as robot:
        backend = SimulatedVlm(robot, seed=1, latency_s=0.1, latency_jitter_s=0.0, miss_rate=0.0, wrong_rate=0.0,
                               hallucination_rate=0.0, malformed_rate=1.0)
        vlm = Vlm(backend, robot.now)
        reasons = set()
        for _ in range(12):
            answer = ask_locate(robot, vlm, "red ball")
            assert not answer.ok
            reasons.add(answer.rejected.split(" ")[0])
        assert len(reasons) >= 2  # prose, truncated JSON, a box outside the image
        assert vlm.stats.rejections == 12


def test_seeded_answers_are_reproducible():
    def run(seed):
        with SimRobot(get_scenario("ball_in_view")) as robot:
            vlm = Vlm(SimulatedVlm(robot, seed=seed, malformed_rate=0.3, miss_rate=0.3), robot.now)
            return [ask_locate(robot, vlm, "red ball").text for _ in range(6)]
    assert run(4) == run(4)

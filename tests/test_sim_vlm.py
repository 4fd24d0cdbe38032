"""The simulated VLM answers from what the frame shows, in the real VLM's text, with its latency.

The ideal profile is the original oracle (pinned to its old answers); the realistic profile
is deterministic per view, errs more with distance, answers in each family's native format
and has a heavier latency tail.
"""

from __future__ import annotations

import hashlib
import json
import math
import re

import numpy as np
import pytest

from perception.types import Box
from perception.vlm.client import Vlm
from perception.vlm.families import FAMILIES, smart_resize
from perception.vlm.prompts import locate_prompt, verify_prompt
from sim.robot import SimRobot
from sim.scenarios import get_scenario
from sim.sim_vlm import SimulatedVlm, color_name, describe_terms, prompt_description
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
        backend = SimulatedVlm(robot, profile="ideal", latency_s=3.0, latency_jitter_s=0.0, **PERFECT)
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
        vlm = Vlm(SimulatedVlm(robot, profile="ideal", latency_s=1.0, **PERFECT), robot.now)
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
        vlm = Vlm(SimulatedVlm(robot, profile="ideal", latency_s=1.0, **PERFECT), robot.now)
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


# ---------------------------------------------------------------------------- the ideal profile is the old one

def _fingerprint(**kwargs) -> str:
    """Texts and latencies of 30 mixed questions, hashed."""
    out = []
    with SimRobot(get_scenario("red_among_distractors")) as robot:
        backend = SimulatedVlm(robot, seed=7, malformed_rate=0.2, miss_rate=0.2, wrong_rate=0.2,
                               hallucination_rate=0.2, **kwargs)
        for i in range(30):
            image = robot.observe().rgb
            if i % 3 == 2:
                request, _, _ = backend.submit("verify", verify_prompt("red ball"), image, Box(100, 60, 220, 180))
            else:
                request, _, _ = backend.submit("locate", locate_prompt("red ball", "canonical"), image, None)
            out.append((request.text(), round(request.ready_at - robot.now(), 9)))
            robot.step(0.1)
    return hashlib.sha256(json.dumps(out).encode()).hexdigest()


def test_ideal_profile_reproduces_the_original_simulated_vlm():
    # The hash of the same 30 questions asked of the simulated VLM before profiles existed.
    assert _fingerprint(profile="ideal") == "f8571a18df893ef744fd0ea542c64f79e54eb6b5d1dc35793ece0eda2af9aada"
    assert SimulatedVlm.__init__.__defaults__[1] == "ideal"  # constructing it plainly keeps the old oracle


# ---------------------------------------------------------------------------- the realistic profile

def _face(robot, target: str, distance: float, side_deg: float = 0.0) -> None:
    """Puts the robot ``distance`` from ``target``'s centre, at ``side_deg`` around it, facing it."""
    centre = robot.object_position(target)
    start = np.array(robot.scenario.robot[:2], dtype=float)
    away = math.atan2(start[1] - centre[1], start[0] - centre[0]) + math.radians(side_deg)
    x, y = centre[0] + distance * math.cos(away), centre[1] + distance * math.sin(away)
    robot.teleport(float(x), float(y), math.atan2(centre[1] - y, centre[0] - x))


def _truth_box(robot, target: str) -> Box:
    detector = GroundTruthDetector(robot, miss_rate=0.0, box_noise_px=0.0)
    return {d.object_id: d.box for d in detector.detect_observation(robot.observe())}[target]


def _said_yes(text: str):
    """The verdict in any of the realistic verify shapes (None for a malformed answer)."""
    low = text.lower()
    if '"match": true' in low or '"answer": "yes"' in low or low.startswith("yes"):
        return True
    if '"match": false' in low or '"answer": "no"' in low or low.startswith("no"):
        return False
    return None


def test_realistic_answers_the_same_view_and_question_the_same_way():
    with SimRobot(get_scenario("red_among_distractors")) as robot:
        backend = SimulatedVlm(robot, seed=3, profile="realistic")
        image = robot.observe().rgb
        box = _truth_box(robot, "blue")
        first = backend.submit("verify", verify_prompt("red ball"), image, box)[0].text()
        located = backend.submit("locate", locate_prompt("red ball", "canonical"), image, None)[0].text()
        backend.submit("locate", locate_prompt("blue ball", "canonical"), image, None)  # another question between
        robot.step(0.5)  # a later frame of the same view
        image = robot.observe().rgb
        assert backend.submit("verify", verify_prompt("red ball"), image, box)[0].text() == first
        assert backend.submit("locate", locate_prompt("red ball", "canonical"), image, None)[0].text() == located


def _verdicts(distance: float, side_deg: float, seeds: range, description: str = "red ball") -> list:
    with SimRobot(get_scenario("red_among_distractors")) as robot:
        _face(robot, "red", distance, side_deg)
        image, box = robot.observe().rgb, _truth_box(robot, "red").padded(0.15)
        return [_said_yes(SimulatedVlm(robot, seed=seed, profile="realistic").submit(
            "verify", verify_prompt(description), image, box)[0].text()) for seed in seeds]


def test_another_viewpoint_is_a_fresh_draw_and_the_same_one_is_not():
    seeds = range(300)
    here = _verdicts(4.0, 0.0, seeds)
    assert _verdicts(4.0, 0.0, seeds) == here  # the same view: the same verdict for every seed
    there = _verdicts(4.0, 45.0, seeds)  # the same range, seen from 45 degrees round
    wrong_here = {s for s, v in zip(seeds, here) if v is False}
    wrong_there = {s for s, v in zip(seeds, there) if v is False}
    assert wrong_here and wrong_there
    # Independent draws: the seeds that err at one viewpoint are not those that err at the other.
    assert len(wrong_here & wrong_there) < 0.5 * min(len(wrong_here), len(wrong_there))


def test_colour_confusion_grows_with_distance():
    seeds = range(300)
    near = _verdicts(1.2, 0.0, seeds)
    far = _verdicts(5.0, 0.0, seeds)
    near_wrong, far_wrong = near.count(False), far.count(False)
    assert near_wrong < 0.12 * len(seeds)
    assert far_wrong > 1.5 * near_wrong
    # and the red ball passes for its neighbour, an orange ball, more often far away (yes-bias)
    near_yes, far_yes = _verdicts(1.2, 0.0, seeds, "orange ball").count(True), \
        _verdicts(5.0, 0.0, seeds, "orange ball").count(True)
    assert near_yes < 0.05 * len(seeds) and far_yes > 3 * near_yes


def test_latency_tail_is_heavier_than_the_ideal_profiles():
    def latencies(profile):
        with SimRobot(get_scenario("ball_in_view")) as robot:
            backend = SimulatedVlm(robot, seed=5, profile=profile)
            image = robot.observe().rgb
            return np.array([backend.submit("locate", locate_prompt("red ball", "canonical"), image, None)[0].ready_at
                             - robot.now() for _ in range(3000)])
    ideal, real = latencies("ideal"), latencies("realistic")
    ratio = lambda x: np.quantile(x, 0.99) / np.median(x)  # noqa: E731
    assert ratio(real) > 2.0 > 1.5 > ratio(ideal)
    assert 2.0 < np.median(real) < 3.0 and real.min() > 0.0


@pytest.mark.parametrize("family", FAMILIES)
def test_the_description_is_read_back_from_every_familys_prompt(family):
    assert prompt_description("locate", locate_prompt("the crimson sphere", family)) == "the crimson sphere"
    assert prompt_description("verify", verify_prompt("a blue bottle")) == "a blue bottle"


BOX = Box(32.0, 24.0, 96.0, 120.0)  # in a 320 x 240 image


def _writer(family: str) -> SimulatedVlm:
    backend = SimulatedVlm.__new__(SimulatedVlm)  # the writers need only the family and box format
    backend.family = family
    backend.box_format = {"canonical": "xyxy_norm"}.get(family, "xyxy_1000")
    return backend


def test_native_writers_speak_each_familys_format():
    two = [BOX, Box(200.0, 100.0, 260.0, 160.0)]
    assert json.loads(_writer("canonical").native_locate([BOX], "red ball", 320, 240)) == \
        {"found": True, "box": [0.1, 0.1, 0.3, 0.5]}
    h_bar, w_bar = smart_resize(240, 320)
    qwen25 = _writer("qwen2.5-vl").native_locate(two, "red ball", 320, 240)
    entries = json.loads(re.search(r"```json\s*(.*?)```", qwen25, re.S).group(1))
    assert entries[0] == {"bbox_2d": [round(32 * w_bar / 320), round(24 * h_bar / 240), round(96 * w_bar / 320),
                                      round(120 * h_bar / 240)], "label": "red ball"} and len(entries) == 2
    tokens = _writer("qwen2-vl").native_locate([BOX], "red ball", 320, 240, style=0.1)
    assert tokens == "<|object_ref_start|>red ball<|object_ref_end|><|box_start|>(100,100),(300,500)<|box_end|>"
    qwen2_json = _writer("qwen2-vl").native_locate([BOX], "red ball", 320, 240, style=0.6)
    assert '"bbox_2d": [\n      100,\n      100,\n      300,\n      500\n    ]' in qwen2_json
    think = _writer("qwen3-vl").native_locate([BOX], "red ball", 320, 240, style=0.85)
    assert think.startswith("<think>") and "</think>" in think and '"bbox_2d"' in think
    gemini_one = _writer("gemini").native_locate([BOX], "red ball", 320, 240, style=0.1)
    assert json.loads(re.search(r"```json\s*(.*?)```", gemini_one, re.S).group(1)) == \
        {"box_2d": [100, 100, 500, 300], "label": "red ball"}
    gemini_list = _writer("gemini").native_locate(two, "red ball", 320, 240, style=0.5)
    assert len(json.loads(re.search(r"```json\s*(.*?)```", gemini_list, re.S).group(1))) == 2
    assert _writer("paligemma").native_locate(two, "red ball", 320, 240) == \
        "<loc0102><loc0102><loc0512><loc0307> red ball ; <loc0427><loc0640><loc0683><loc0832> red ball"
    assert json.loads(_writer("qwen3-vl").native_locate([], "red ball", 320, 240).strip("`json\n")) == []


def test_verify_shapes_follow_their_rates():
    shapes = [SimulatedVlm.native_verify(True, 0.9, "a red ball", u) for u in np.linspace(0, 0.999, 1000)]
    assert sum(s.startswith('{"match": true, "confidence": 0.9') for s in shapes) == pytest.approx(720, abs=2)
    assert '{"match": true, "confidence": 90, "reason": "a red ball"}' in shapes
    assert '{"match": true, "confidence": "high", "reason": "a red ball"}' in shapes
    assert '{"answer": "yes"}' in shapes and "Yes. a red ball" in shapes


@pytest.mark.parametrize("family", FAMILIES)
def test_realistic_locate_in_every_family_names_the_red_ball(family):
    with SimRobot(get_scenario("red_among_distractors")) as robot:
        backend = SimulatedVlm(robot, seed=1, profile="realistic", family=family, **PERFECT)
        assert backend.family == family and backend.box_format
        image = robot.observe().rgb
        text = backend.submit("locate", locate_prompt("red ball", family, "xyxy_norm"), image, None)[0].text()
        assert "red ball" in text or family == "canonical"
        assert re.search(r"\d", text)  # a box, in whatever form


def test_bad_profile_or_family_is_a_clear_error():
    with SimRobot(get_scenario("ball_in_view")) as robot:
        with pytest.raises(ValueError, match="profile"):
            SimulatedVlm(robot, profile="oracle")
        with pytest.raises(ValueError, match="family"):
            SimulatedVlm(robot, profile="realistic", family="llava")
        with pytest.raises(ValueError, match="canonical"):
            SimulatedVlm(robot, profile="ideal", family="gemini")


@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("style", [0.1, 0.6, 0.85, 0.95])
def test_native_answers_are_parsed_back_to_the_right_box_by_the_real_parser(family, style):
    from perception.vlm.parse_locate import parse_locate
    from perception.vlm.parse_verify import parse_verify

    writer = _writer(family)
    writer.box_format = SimulatedVlm.__init__.__globals__["NATIVE_BOX_FORMATS"].get(family, "xyxy_norm")
    two = [BOX, Box(200.0, 100.0, 260.0, 160.0)]
    answer = parse_locate(writer.native_locate(two, "red ball", 320, 240, style), writer.box_format, 320, 240,
                          family=family, description="red ball")
    assert answer.ok and answer.found, answer.rejected
    assert any(max(abs(answer.box.x1 - b.x1), abs(answer.box.y1 - b.y1), abs(answer.box.x2 - b.x2),
                   abs(answer.box.y2 - b.y2)) <= 1.5 for b in two), answer.box
    nothing = parse_locate(writer.native_locate([], "red ball", 320, 240, style), writer.box_format, 320, 240,
                           family=family, description="red ball")
    assert not nothing.found
    for shape in np.linspace(0.0, 0.999, 25):
        for match in (True, False):
            verdict = parse_verify(SimulatedVlm.native_verify(match, 0.9, "a red ball", shape, 0.9, family))
            assert verdict.ok and verdict.match is match

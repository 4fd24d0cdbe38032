"""The open question: a "yes" counts only when what the VLM names on the crop agrees with the query.

A VLM that agrees with whatever it is asked about (POPE's yes-bias) says yes to "is this the
red ball?" on a blue ball and no to the control "is this a giraffe?"; the open question,
which names no colour and no kind, is what it cannot fake (``perception.vlm.evidence``).
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import sim  # noqa: F401  (headless GL)
from perception.types import Box
from perception.vlm.answers import VerifyAnswer
from perception.vlm.attributes import COLOURS, tokens
from perception.vocabulary import KIND_PHRASES
from perception.vlm.client import Vlm
from perception.vlm.evidence import Agreement, EvidencedAnswer, agreement, weigh
from perception.vlm.families import FAMILIES
from perception.vlm.parse_describe import parse_describe
from perception.vlm.prompts import describe_prompt
from perception.vlm.trust import TrustPolicy
from tests.vlm_doubles import DoneAnswer

FRAME = np.full((240, 320, 3), 90, dtype=np.uint8)
BOX = Box(100, 100, 140, 140)


@pytest.mark.parametrize("text, colours, kind", [
    ('{"object": "ball", "colour": "blue"}', {"blue"}, "sports ball"),                    # the JSON asked for
    ('```json\n{"object": "sports ball", "color": "red"}\n```', {"red"}, "sports ball"),  # fenced, US spelling
    ('{"label": "red ball"}', {"red"}, "sports ball"),                                    # one label field
    ('[{"type": "Cup", "colors": ["white", "red"]}]', {"white", "red"}, "cup"),            # a list, a colour list
    ('<think>It could be red.</think>\n{"object": "mug", "colour": "dark blue"}', {"blue"}, "cup"),
    ("The main object is a blue ball.", {"blue"}, "sports ball"),                         # a sentence
    ("A red ball on a grey floor.", {"red"}, "sports ball"),                              # a caption
    ("**Object:** ball\n**Colour:** crimson", {"red"}, "sports ball"),                    # markdown lines
    ("- Object: suitcase\n- Color: brown\n- Background: a red wall", {"brown"}, "suitcase"),
    ("The main object is a ball. It is orange.", {"orange"}, "sports ball"),
    ("a blue ball next to a red cup", {"blue"}, "sports ball"),                           # the first object
    ("It is not a red ball; it is a purple one.", {"purple"}, None),                      # negation dropped
    ("This appears to be a crimson sphere.", {"red"}, "sports ball"),
])
def test_the_parser_reads_colour_and_kind_from_real_answer_shapes(text, colours, kind):
    answer = parse_describe(text)
    assert answer.ok and answer.said.colours == colours and answer.said.kind == kind
    assert not answer.said.hedged


@pytest.mark.parametrize("text", [
    "I'm sorry, I can't tell what this is.",
    "It is a small red object; I cannot tell what it is.",
    "Not sure, it might be a red ball.",
    '{"object": "unknown", "colour": "unknown"}',
])
def test_refusals_and_hedges_are_read_as_hedged_or_empty(text):
    answer = parse_describe(text)
    assert answer.ok
    assert answer.said.hedged or answer.said.empty
    assert agreement("red ball", answer.said).agreement is Agreement.UNSURE


@pytest.mark.parametrize("text", ["", '{"object": "ba', "x" * 70_000, "[" * 5000])
def test_unreadable_answers_are_rejections_never_exceptions(text):
    answer = parse_describe(text)
    assert not answer.ok and answer.rejected


@pytest.mark.parametrize("query, text, expected", [
    ("red ball", '{"object": "ball", "colour": "red"}', Agreement.AGREES),
    ("the crimson sphere", "It is a red ball.", Agreement.AGREES),
    ("red ball", '{"object": "ball", "colour": "blue"}', Agreement.DISAGREES),          # wrong colour
    ("red ball", '{"object": "ball", "colour": "orange"}', Agreement.DISAGREES),        # a neighbour is wrong too
    ("red ball", '{"object": "cup", "colour": "red"}', Agreement.DISAGREES),            # wrong kind
    ("red ball", '{"object": "ball", "colour": "unknown"}', Agreement.UNSURE),          # colour not named
    ("red ball", '{"object": "unknown", "colour": "red"}', Agreement.UNSURE),           # kind not named
    ("red ball", "Yes.", Agreement.UNSURE),                                             # an echo names nothing
    ("ball", '{"object": "ball", "colour": "green"}', Agreement.AGREES),                # no colour asked
    ("something blue", "A blue cup.", Agreement.AGREES),                                # no kind asked
    ("red and white ball", "a red ball", Agreement.UNSURE),                             # only one of two colours
    ("red and white ball", "a ball, red and white", Agreement.AGREES),
    ("the kettle near the sofa", "A silver kettle.", Agreement.AGREES),                 # head noun, unknown kind
    ("the kettle near the sofa", "A white cup.", Agreement.DISAGREES),
    ("the kettle", "A shiny object.", Agreement.UNSURE),
    ("that thing", "A red ball.", Agreement.UNSURE),                                    # nothing to confirm
])
def test_agreement_rules(query, text, expected):
    assert agreement(query, parse_describe(text).said).agreement is expected


def test_the_open_question_names_no_colour_and_no_kind_in_any_family():
    kinds = {word for phrase in KIND_PHRASES for word in phrase}
    for family in FAMILIES:
        words = set(tokens(describe_prompt(family)))
        assert not words & set(COLOURS), family
        assert not words & kinds, family


def _verify(match: bool, confidence: float = 0.9, rejected: str = "") -> VerifyAnswer:
    return VerifyAnswer(match=match, confidence=confidence, reason="looked", rejected=rejected)


def test_weigh_keeps_a_no_and_can_only_take_a_yes_away():
    red, blue, vague = (parse_describe(t) for t in ('{"object": "ball", "colour": "red"}', "A blue ball.",
                                                      "It is an object."))
    kept, verdict = weigh(_verify(True), red, "red ball")
    assert kept.ok and kept.match and verdict is Agreement.AGREES and "red" in kept.reason
    against, verdict = weigh(_verify(True), blue, "red ball")
    assert against.ok and not against.match and verdict is Agreement.DISAGREES and "blue" in against.reason
    unsure, verdict = weigh(_verify(True), vague, "red ball")
    assert not unsure.ok and unsure.rejected.startswith("unsure") and verdict is Agreement.UNSURE
    unreadable, _ = weigh(_verify(True), parse_describe(""), "red ball")
    assert not unreadable.ok
    for described in (red, blue, vague):
        no, verdict = weigh(_verify(False), described, "red ball")
        assert no.ok and not no.match and verdict is None
    rejected, _ = weigh(_verify(True, rejected="timed out"), red, "red ball")
    assert rejected.rejected == "timed out"


class AgreeingBackend:
    """Says yes to every verify question (controls included when ``controls``), and answers
    the open question with what the crop really shows: a blue ball."""

    box_format = "xyxy_norm"

    def __init__(self, shows: str = "The main object is a blue ball.") -> None:
        self.shows = shows
        self.kinds: list[str] = []

    def submit(self, kind, prompt, image, region):
        self.kinds.append(kind)
        if kind == "describe":
            return DoneAnswer(self.shows), (40, 40), 1.0
        yes = "giraffe" not in prompt and "boat" not in prompt and "cake" not in prompt
        return DoneAnswer(json.dumps({"match": yes, "confidence": 0.95, "reason": "yes, it is"})), (40, 40), 1.0


def test_every_verify_question_goes_with_an_open_question_on_the_same_crop():
    backend = AgreeingBackend()
    vlm = Vlm(backend, lambda: 0.0, trust=TrustPolicy(enabled=False))
    pending = vlm.verify(FRAME, BOX, "red ball")
    assert isinstance(pending, EvidencedAnswer) and backend.kinds == ["verify", "describe"]
    answer = pending.poll()
    assert answer.ok and not answer.match  # yes to "red ball", but it named a blue ball: a no
    assert vlm.stats.open_questions == 1 and vlm.stats.open_disagreed == 1 and vlm.stats.calls == 2


def test_an_agreeing_vlm_passes_the_control_questions_but_never_confirms():
    vlm = Vlm(AgreeingBackend(), lambda: 0.0)
    for _ in range(6):
        answer = vlm.verify(FRAME, BOX, "red ball").poll()
        assert answer.ok and not answer.match
    assert vlm.trust.controls >= 2 and vlm.trust.control_yes == 0 and not vlm.trust.distrusted


def test_an_honest_yes_with_an_agreeing_open_answer_is_a_yes():
    vlm = Vlm(AgreeingBackend(shows='{"object": "ball", "colour": "red"}'), lambda: 0.0)
    answer = vlm.verify(FRAME, BOX, "red ball").poll()
    assert answer.ok and answer.match and vlm.stats.open_disagreed == 0


def test_the_http_backend_constrains_the_open_answer_to_its_schema():
    from perception.vlm.openai_backend import DESCRIBE_SCHEMA, OpenAIVlmBackend, OpenAIVlmSettings

    backend = OpenAIVlmBackend(OpenAIVlmSettings(base_url="http://127.0.0.1:9/v1", model="Qwen/Qwen2.5-VL-7B"))
    body = json.loads(backend._payload("describe", describe_prompt(backend.family), "data:x", "max_tokens",
                                       backend._format_for("describe", "json_schema")))
    backend.close()
    assert body["response_format"]["json_schema"] == {"name": "treehound_describe", "schema": DESCRIBE_SCHEMA,
                                                      "strict": True}
    assert body["temperature"] == 0


def test_the_simulated_vlm_answers_the_open_question_from_what_it_sees():
    from perception.vlm.parse_verify import parse_verify
    from sim.robot import SimRobot
    from sim.scenarios import get_scenario
    from sim.sim_vlm import SimulatedVlm
    from sim.truth_detector import GroundTruthDetector

    exact = dict(miss_rate=0.0, wrong_rate=0.0, hallucination_rate=0.0, malformed_rate=0.0)
    with SimRobot(get_scenario("red_among_distractors")) as robot:
        observation = robot.observe()
        boxes = {d.object_id: d.box.padded(0.15) for d in GroundTruthDetector(robot, miss_rate=0.0, box_noise_px=0.0)
                 .detect_observation(observation)}

        def said(backend, name):
            text = backend.submit("describe", describe_prompt(backend.family), observation.rgb, boxes[name])[0].text()
            return parse_describe(text).said

        def yes(backend, description, name):
            prompt = f"Is the main object in this image {description}? Reply with one JSON object."
            return parse_verify(backend.submit("verify", prompt, observation.rgb, boxes[name])[0].text()).match

        ideal = SimulatedVlm(robot, seed=2, profile="ideal", **exact)
        for name in ("red", "blue", "green"):
            assert said(ideal, name).colours == {name} and said(ideal, name).kind == "sports ball"
        right = 0
        for seed in range(12):
            realistic, agreeing = (SimulatedVlm(robot, seed=seed, profile=p, **exact) for p in ("realistic", "agreeing"))
            for name in ("red", "blue", "green"):
                assert said(realistic, name) == said(agreeing, name)  # it answers the open question truthfully
                right += said(realistic, name).colours == {name}
            assert yes(agreeing, "red ball", "blue") and not yes(realistic, "red ball", "blue")  # it agrees ...
            assert not yes(agreeing, "a giraffe", "blue")                                        # ... not with controls
        assert right >= 0.6 * 36  # 10-16 px balls 4-6 m away: far and small, so often wrong or vague


def _mission(scenario: str, profile: str, pattern: str, time_limit_s: float):
    from sim.episode import run_episode
    from sim.scenarios import get_scenario

    world = dataclasses.replace(get_scenario(scenario), time_limit_s=time_limit_s)
    return run_episode(world, detector="truth", args={"pattern": pattern}, vlm_options={"profile": profile}).summary


@pytest.mark.parametrize("pattern", ["sequential", "vlm_only"])
def test_under_the_agreeing_vlm_a_mission_for_the_red_ball_never_stops_at_the_blue_one(pattern):
    summary = _mission("only_blue_ball", "agreeing", pattern, 90.0)
    assert summary["outcome"] != "false_success", summary
    assert summary["vlm_profile"] == "agreeing" and not summary["vlm_distrusted"]  # controls pass: not caught there
    assert summary["vlm_open_disagreed"] >= 1  # the open question caught it


def test_under_the_realistic_vlm_the_red_ball_is_still_found():
    summary = _mission("red_among_distractors", "realistic", "sequential", 120.0)
    assert summary["outcome"] == "success", summary
    assert summary["vlm_open_questions"] >= 2 and summary["stopped"]

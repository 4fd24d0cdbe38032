"""Verdicts that weigh their reasons: a "no" whose own reason names the target is unsure, not a "no".

The realistic simulated VLM, like real ones, sometimes answers ``{"match": false, "reason":
"It looks like a red sports ball."}``. Filed as an opinion against the candidate, two such
slips from two views reject the real target. ``perception.vlm.reasons`` reads the reason
against the verdict; a self-contradicted answer is asked again on a differently framed crop,
a bounded number of times, and counted (``vlm_self_contradicted``).
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import py_trees
import pytest

from behaviours import keys
from behaviours.verify import VerifyTarget
from perception.types import Box, Observation, Pose3D, TargetTrack
from perception.vlm.client import Vlm
from perception.vlm.parse_verify import parse_verify
from perception.vlm.reasons import read_reason, unsure_if_contradicted
from perception.vlm.trust import TrustPolicy
from tests.vlm_doubles import DoneAnswer

S = py_trees.common.Status


def _json(match: bool, reason: str) -> str:
    return json.dumps({"match": match, "confidence": 0.9, "reason": reason})


# ---------------------------------------------------------------- the pure rule, on real answer shapes

NO_THAT_SAYS_YES = [
    ("red ball", _json(False, "It looks like a red sports ball.")),         # the realistic sim's slip
    ("red ball", "No. The object is a red ball."),                          # prose after the verdict
    ("red ball", "No, it is a red ball."),
    ("red ball", _json(False, "No, this is a red ball.")),                  # the verdict echoed in the reason
    ("red ball", '```json\n{"match": "no", "confidence": "high", "reason": "A red sphere on the floor."}\n```'),
    ("red ball", '{"answer": "No", "explanation": "The image shows a crimson ball."}'),
    ("red ball", _json(False, "It appears to be a reddish ball.")),
    ("the red ball", _json(False, "The main object is a shiny red rubber ball.")),
    ("crimson sphere", _json(False, "This is a red ball.")),                # the query's synonyms
    ("blue cup", _json(False, "A blue mug.")),
    ("green bottle", "No. It is a green bottle."),
    ("red and white ball", _json(False, "It is a red and white ball.")),
    ("ball", _json(False, "It is a blue ball.")),                           # no colour asked: any colour affirms
    ("something blue", _json(False, "It is a blue cup.")),                  # no kind asked
    ("the kettle near the sofa", _json(False, "It is the kettle near the sofa.")),  # head noun and relation
    ("red ball", _json(False, "Red ball.")),
]


@pytest.mark.parametrize("query, text", NO_THAT_SAYS_YES)
def test_a_no_whose_reason_affirms_the_query_contradicts_itself(query, text):
    answer = parse_verify(text)
    assert answer.ok and not answer.match, answer
    reading = read_reason(answer.match, answer.reason, query)
    assert reading.contradicts, (text, reading)


CONSISTENT_NO = [
    ("red ball", _json(False, "It is not a red ball, it is a blue one.")),
    ("red ball", _json(False, "This is a blue ball, not the red ball.")),
    ("red ball", _json(False, "There is no red ball here.")),
    ("red ball", _json(False, "No red ball is visible.")),
    ("red ball", _json(False, "It isn't the red ball.")),
    ("red ball", _json(False, "Rather than a red ball, this is a blue cup.")),
    ("red ball", _json(False, "A red cup rather than a ball.")),
    ("red ball", _json(False, "It is a blue ball instead of a red one.")),
    ("red ball", _json(False, "It looks like a red ball but it is a red cup.")),
    ("red ball", _json(False, "It resembles a red ball.")),
    ("red ball", _json(False, "A drawing of a red ball on a poster.")),
    ("red ball", _json(False, "It might be a red ball, I am not sure.")),
    ("red ball", _json(False, "It is too far away to tell if it is a red ball.")),
    ("red ball", _json(False, "A red ball beside a blue box.")),            # names another kind too
    ("red ball", _json(False, "It looks like an orange sports ball.")),     # another colour
    ("red ball", _json(False, "It is a red and white ball.")),              # a colour the query does not name
    ("red ball", _json(False, "It is a ball.")),                            # not every colour named
    ("red ball", _json(False, "It is red.")),                               # not the kind
    ("red ball", _json(False, "I do not see a clear object here.")),
    ("red ball", _json(False, "It is an object.")),                         # vague
    ("red ball", _json(False, "")),                                         # empty
    ("red ball", '{"answer": "no"}'),                                       # no reason at all
    ("red ball", "No."),
    ("the red ball near the box", _json(False, "It is a red ball.")),       # the no may be about the relation
    ("that thing", _json(False, "A red ball.")),                            # nothing to compare
    ("red ball", _json(False, "Ce n'est pas une balle rouge.")),            # other languages say nothing read
    ("red ball", _json(False, "Das ist kein roter Ball.")),
    ("red ball", "No. Es ist ein blauer Würfel."),
]


@pytest.mark.parametrize("query, text", CONSISTENT_NO)
def test_a_no_whose_reason_negates_contrasts_or_says_nothing_is_consistent(query, text):
    answer = parse_verify(text)
    assert answer.ok and not answer.match, answer
    reading = read_reason(answer.match, answer.reason, query)
    assert not reading.contradicts, (text, reading)


@pytest.mark.parametrize("query, text, contradicts", [
    ("red ball", _json(True, "It looks like an orange sports ball."), True),    # yes to a look-alike colour
    ("red ball", _json(True, "It looks like a red cup."), True),                # another kind
    ("red ball", "Yes. This is a blue cup.", True),
    ("red ball", _json(True, "It is not red, it is blue."), True),              # negated words left out
    ("red ball", _json(True, "Rather than a red ball, this is a blue cup."), True),
    ("blue cup", '{"verdict": "yes", "confidence": 80, "reason": "A green bottle."}', True),
    ("the kettle", _json(True, "It is a white cup."), True),                    # head noun, another kind
    ("red ball", _json(True, "It looks like a red sports ball."), False),
    ("red ball", _json(True, "Yes, this is red ball."), False),                 # an echo agrees
    ("red ball", _json(True, "It is a red ball, not a blue one."), False),
    ("red ball", _json(True, "A red ball, unlike the blue cup beside it."), False),
    ("red ball", _json(True, "A blue box and a red ball."), False),             # names the target too
    ("red ball", _json(True, "It is red."), False),
    ("red ball", _json(True, "It is a ball."), False),
    ("red ball", _json(True, "It is an object."), False),
    ("red ball", _json(True, ""), False),
    ("red ball", "Yes.", False),
    ("red ball", _json(True, "Maybe a blue ball, I cannot tell."), False),      # hedged: says nothing
    ("red ball", _json(True, "Oui, c'est une balle rouge."), False),
    ("the kettle near the sofa", _json(True, "A silver kettle on a sofa."), False),
])
def test_a_yes_contradicts_itself_only_when_its_reason_names_only_other_colours_or_kinds(query, text, contradicts):
    answer = parse_verify(text)
    assert answer.ok and answer.match, answer
    assert read_reason(answer.match, answer.reason, query).contradicts is contradicts, text


def test_a_contradicted_answer_becomes_an_unsure_rejection_quoting_the_model():
    unsure = unsure_if_contradicted(parse_verify(_json(False, "It looks like a red sports ball.")), "red ball")
    assert unsure is not None and not unsure.ok and unsure.rejected.startswith("unsure:")
    assert "It looks like a red sports ball." in unsure.rejected
    assert unsure_if_contradicted(parse_verify(_json(False, "It is a blue ball.")), "red ball") is None
    assert unsure_if_contradicted(parse_verify("maybe"), "red ball") is None  # a rejection stays as it was


# ---------------------------------------------------------------- through the client and the verify leaf

class ScriptedBackend:
    """Answers verify questions from a script (the last answer repeats) and the open question
    with what the crop shows; records the region of every verify question."""

    box_format = "xyxy_norm"

    def __init__(self, verify_answers: list[str], shows: str = '{"object": "ball", "colour": "red"}') -> None:
        self.verify_answers = list(verify_answers)
        self.shows = shows
        self.regions: list[Box] = []

    def submit(self, kind, prompt, image, region):
        if kind == "describe":
            return DoneAnswer(self.shows), (40, 40), 1.0
        self.regions.append(region)
        text = self.verify_answers.pop(0) if len(self.verify_answers) > 1 else self.verify_answers[0]
        return DoneAnswer(text), (40, 40), 1.0


SLIP = _json(False, "It looks like a red sports ball.")
FRAME = np.full((120, 160, 3), 90, dtype=np.uint8)


def test_the_client_counts_a_self_contradicted_no_as_unsure_not_as_a_no():
    vlm = Vlm(ScriptedBackend([SLIP]), lambda: 0.0, trust=TrustPolicy(enabled=False))
    answer = vlm.verify(FRAME, Box(60, 40, 100, 80), "red ball").poll()
    assert not answer.ok and answer.rejected.startswith("unsure:")
    assert vlm.stats.self_contradicted == 1 and vlm.stats.rejections == 1
    yes_to_a_cup = _json(True, "It looks like a red cup.")
    answer = Vlm(ScriptedBackend([yes_to_a_cup]), lambda: 0.0, trust=TrustPolicy(enabled=False)).verify(
        FRAME, Box(60, 40, 100, 80), "red ball").poll()
    assert not answer.ok and answer.rejected.startswith("unsure:")
    honest = Vlm(ScriptedBackend([_json(False, "It is a blue ball.")]), lambda: 0.0, trust=TrustPolicy(enabled=False))
    answer = honest.verify(FRAME, Box(60, 40, 100, 80), "red ball").poll()
    assert answer.ok and not answer.match and honest.stats.self_contradicted == 0


class Robot:
    """A clock and a camera at the origin that shows the same grey frame."""

    def __init__(self) -> None:
        self.t = 1.0

    def now(self) -> float:
        return self.t

    def observe(self) -> Observation:
        return Observation(stamp=self.t, camera_pose=Pose3D(np.zeros(3), np.eye(3)), intrinsics=None,
                           rgb=FRAME, depth=np.zeros((120, 160), np.float32))


def _track(robot: Robot, side: float = 40.0) -> None:
    board = py_trees.blackboard.Client(name="test-verdict-track")
    board.register_key(key=keys.TARGET_TRACK.name, access=py_trees.common.Access.WRITE)
    box = Box(80 - side / 2, 60 - side / 2, 80 + side / 2, 60 + side / 2)
    board.set(keys.TARGET_TRACK.name, TargetTrack(label="sports ball", box=box, stamp=robot.t, last_seen=robot.t,
                                                  hits=3, image_size=(160, 120), world_point=(2.0, 0.0, 0.1),
                                                  track_id=7), overwrite=True)


def _run(leaf: VerifyTarget, robot: Robot, side: float, ticks: int = 60) -> S:
    """Ticks the leaf (a fresh frame of the target each tick, 0.5 s apart) until it finishes."""
    leaf.stop(S.INVALID)
    for _ in range(ticks):
        _track(robot, side)
        leaf.tick_once()
        if leaf.status != S.RUNNING:
            return leaf.status
        robot.t += 0.5
    return leaf.status


def _leaf(backend: ScriptedBackend, robot: Robot) -> VerifyTarget:
    py_trees.blackboard.Blackboard.clear()
    vlm = Vlm(backend, robot.now, trust=TrustPolicy(enabled=False))
    leaf = VerifyTarget(robot, vlm, "red ball", votes=2, votes_to_reject=2, max_attempts=3)
    leaf.setup()
    return leaf


def _rejected(leaf: VerifyTarget) -> tuple:
    return tuple(keys.read(leaf.blackboard, keys.REJECTED_POINTS, ()))


def test_two_self_contradicted_nos_from_distinct_views_do_not_reject_the_target():
    robot = Robot()
    backend = ScriptedBackend([SLIP])
    leaf = _leaf(backend, robot)
    _run(leaf, robot, side=40.0)
    _run(leaf, robot, side=80.0)  # a distinct viewpoint: the box twice as large
    assert _rejected(leaf) == (), "a no whose reason names the red ball rejected the red ball"
    assert leaf.ledger.opinions(7, (2.0, 0.0, 0.1)) == []
    assert leaf.vlm.stats.self_contradicted == len(backend.regions) >= 2


def test_a_self_contradicted_no_is_asked_again_on_another_framing_and_the_next_answer_counts():
    robot = Robot()
    backend = ScriptedBackend([SLIP, _json(True, "A red ball.")])
    leaf = _leaf(backend, robot)
    _run(leaf, robot, side=40.0)
    assert len(backend.regions) == 2 and backend.regions[1] != backend.regions[0]  # asked again, framed wider
    opinions = leaf.ledger.opinions(7, (2.0, 0.0, 0.1))
    assert [o.match for o in opinions] == [True]  # the slip is no opinion; the re-asked yes is one


def test_asking_again_is_bounded_the_candidate_is_left_undecided():
    robot = Robot()
    backend = ScriptedBackend([SLIP])
    leaf = _leaf(backend, robot)
    assert _run(leaf, robot, side=40.0) == S.FAILURE
    assert len(backend.regions) == 3 and "attempt 3/3" in leaf.feedback_message  # max_attempts, then it gives up
    assert _rejected(leaf) == () and leaf.ledger.opinions(7, (2.0, 0.0, 0.1)) == []
    assert keys.read(leaf.blackboard, keys.VERDICT) is None  # undecided: neither verified nor rejected


# ---------------------------------------------------------------- in a mission's summary

def test_the_summary_counts_self_contradicted_answers():
    from sim.episode import run_episode
    from sim.scenarios import get_scenario

    # Seed 3 of this world: the realistic simulated VLM misses the red ball once in its words'
    # favour ("It looks like a red sports ball." under a "no"), and the mission goes on to succeed.
    world = dataclasses.replace(get_scenario("red_among_distractors"), time_limit_s=90.0)
    episode = run_episode(world, detector="truth", seed=3, args={"pattern": "sequential"},
                          vlm_options={"profile": "realistic"})
    summary = episode.summary
    assert summary["vlm_self_contradicted"] == episode.vlm.stats.self_contradicted >= 1, summary
    assert any(r.startswith("unsure: said no, but its reason affirms") for r in episode.vlm.stats.reasons)
    assert summary["outcome"] == "success", summary

"""VerifyTarget on its own: typed answers and subjects decide, and a run starts afresh."""

from __future__ import annotations

import numpy as np
import py_trees
import pytest

from behaviours import keys
import behaviours.verify as verify_module
from behaviours.verify import VerifyTarget
from perception.types import Box, Observation, Pose3D, TargetTrack
from perception.verdict import Judgement, judge_verify_answer
from perception.vlm.answers import VerifyAnswer
from perception.vlm.subject import Absence, NoSubject, Subject, current_subject

S = py_trees.common.Status


class Robot:
    """A clock and a camera that always shows the same grey frame from the origin."""

    def __init__(self) -> None:
        self.t = 1.0

    def now(self) -> float:
        return self.t

    def observe(self) -> Observation:
        return Observation(stamp=self.t, camera_pose=Pose3D(np.zeros(3), np.eye(3)), intrinsics=None,
                           rgb=np.zeros((120, 160, 3), np.uint8), depth=np.zeros((120, 160), np.float32))


class Answered:
    def __init__(self, answer: VerifyAnswer) -> None:
        self.answer = answer

    def poll(self):
        return self.answer

    def cancel(self) -> None:
        pass


class Vlm:
    """Answers every verify question at once with the same answer; counts the questions."""

    def __init__(self, answer: VerifyAnswer) -> None:
        self.answer = answer
        self.questions = 0

    def verify(self, image, box, description):
        self.questions += 1
        return Answered(self.answer)


def _track(robot: Robot) -> None:
    board = py_trees.blackboard.Client(name="test-track")
    board.register_key(key=keys.TARGET_TRACK.name, access=py_trees.common.Access.WRITE)
    board.set(keys.TARGET_TRACK.name, TargetTrack(label="sports ball", box=Box(60, 40, 100, 80), stamp=robot.t,
                                                  last_seen=robot.t, hits=3, image_size=(160, 120),
                                                  world_point=(2.0, 0.0, 0.1), track_id=7), overwrite=True)


def _tick(leaf) -> S:
    leaf.tick_once()
    return leaf.status


def test_judgement_of_answers():
    assert judge_verify_answer(VerifyAnswer(True, 0.9, "red"), 0.6).judgement is Judgement.YES
    assert judge_verify_answer(VerifyAnswer(False, 0.1, "blue"), 0.6).judgement is Judgement.NO
    unsure = judge_verify_answer(VerifyAnswer(True, 0.5, "maybe"), 0.6)
    assert unsure.judgement is Judgement.UNUSABLE and unsure.reason == "low confidence 0.50"
    broken = judge_verify_answer(VerifyAnswer(False, 0.0, rejected="no JSON object"), 0.6)
    assert broken.judgement is Judgement.UNUSABLE and broken.reason == "no JSON object" and not broken.usable


def test_a_new_run_asks_at_once_after_the_last_runs_unusable_answer():
    # Regression: initialise() kept the previous run's retry time, so a re-entered leaf sat
    # out the old pause before asking anything.
    robot = Robot()
    vlm = Vlm(VerifyAnswer(False, 0.0, rejected="timed out"))
    leaf = VerifyTarget(robot, vlm, "red ball", retry_delay_s=2.0)
    leaf.setup()
    _track(robot)
    assert _tick(leaf) == S.RUNNING and vlm.questions == 1  # asked
    assert _tick(leaf) == S.RUNNING and "unusable" in leaf.feedback_message  # pausing until t=3
    assert _tick(leaf) == S.RUNNING and vlm.questions == 1  # still pausing within this run
    leaf.stop(S.INVALID)
    robot.t += 0.1
    _track(robot)
    assert _tick(leaf) == S.RUNNING and vlm.questions == 2, leaf.feedback_message


def test_the_leaf_decides_on_the_kind_of_absence_not_its_wording(monkeypatch):
    robot = Robot()
    leaf = VerifyTarget(robot, Vlm(VerifyAnswer(True, 0.9)), "red ball")
    leaf.setup()
    monkeypatch.setattr(verify_module, "current_subject",
                        lambda *args: NoSubject(Absence.WAITING, "no fresh frame of it yet"))
    assert _tick(leaf) == S.RUNNING
    monkeypatch.setattr(verify_module, "current_subject",
                        lambda *args: NoSubject(Absence.NONE, "nothing to verify"))
    leaf.stop(S.INVALID)
    assert _tick(leaf) == S.FAILURE


def _track_and_sighting(client):
    return keys.read(client, keys.TARGET_TRACK), keys.read(client, keys.VLM_SIGHTING)


def test_current_subject_is_typed():
    robot = Robot()
    client = py_trees.blackboard.Client(name="test-reader")
    for key in (keys.TARGET_TRACK, keys.VLM_SIGHTING):
        client.register_key(key=key.name, access=py_trees.common.Access.READ)
    py_trees.blackboard.Blackboard.clear()
    none = current_subject(*_track_and_sighting(client), robot.observe(), "track")
    assert isinstance(none, NoSubject) and none.absence is Absence.NONE
    _track(robot)
    robot.t += 0.1  # a newer frame than the track's
    stale = current_subject(*_track_and_sighting(client), robot.observe(), "track")
    assert isinstance(stale, NoSubject) and stale.absence is Absence.WAITING
    robot.t -= 0.1
    subject = current_subject(*_track_and_sighting(client), robot.observe(), "track")
    assert isinstance(subject, Subject) and subject.track_id == 7
    assert subject.viewpoint.range_m == pytest.approx(2.0) and subject.viewpoint.side_px == 40.0
    assert current_subject(*_track_and_sighting(client), robot.observe(), "sighting").absence is Absence.NONE


class Later:
    """A pending answer that arrives when the test says so."""

    def __init__(self, answer: VerifyAnswer) -> None:
        self.answer, self.ready = answer, False

    def poll(self):
        return self.answer if self.ready else None

    def cancel(self) -> None:
        pass


def test_an_answer_from_a_viewpoint_another_leaf_answered_from_meanwhile_is_not_counted():
    # Two leaves asked about one candidate from one place (a question asked on the way in, one
    # asked standing): the answer that comes back second is the same view's, not a second opinion.
    from perception.vlm.opinions import Opinion, OpinionLedger, Viewpoint

    robot, ledger = Robot(), OpinionLedger()
    pending = Later(VerifyAnswer(False, 0.9, "It looks like a blue ball."))
    vlm = Vlm(VerifyAnswer(False, 0.9, "unused"))
    vlm.verify = lambda image, box, description: pending
    _track(robot)
    leaf = VerifyTarget(robot, vlm, "red ball", votes=1, ledger=ledger)
    leaf.setup()
    assert _tick(leaf) == S.RUNNING  # asked
    ledger.add(7, (2.0, 0.0, 0.1), Opinion(False, 0.9, "other leaf", Viewpoint(0.02, 0.0, 40.0, 1.98)))
    pending.ready = True
    _tick(leaf)
    assert [o.reason for o in ledger.opinions(7, (2.0, 0.0, 0.1))] == ["other leaf"]
    assert "not counted" in leaf.feedback_message

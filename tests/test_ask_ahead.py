"""AskAhead keeps a question out from each new viewpoint on the way in, and the close-up check
concludes on those answers without waiting for its own."""

from __future__ import annotations

import numpy as np
import py_trees

from behaviours import keys
from behaviours.ask_ahead import AskAhead
from behaviours.local_search_first import LocalArea
from behaviours.verify import VerifyTarget
from perception.types import Box, Observation, Pose2D, Pose3D, TargetTrack
from perception.vlm.answers import VerifyAnswer
from perception.vlm.opinions import Opinion, OpinionLedger, Viewpoint

S = py_trees.common.Status
BALL = (2.0, 0.0, 0.1)


class Driving:
    """A robot on the x axis, facing the ball at (2, 0): its clock, pose and a grey frame."""

    def __init__(self, x: float) -> None:
        self.x, self.t = x, 1.0

    def now(self) -> float:
        return self.t

    def pose(self) -> Pose2D:
        return Pose2D(self.x, 0.0, 0.0)

    def observe(self) -> Observation:
        return Observation(stamp=self.t, camera_pose=Pose3D(np.array([self.x, 0.0, 0.3]), np.eye(3)),
                           intrinsics=None, rgb=np.zeros((120, 160, 3), np.uint8),
                           depth=np.zeros((120, 160), np.float32))


class Later:
    """A pending answer that arrives when the test says so."""

    def __init__(self, answer: VerifyAnswer) -> None:
        self.answer, self.ready, self.cancelled = answer, False, False

    def poll(self):
        return self.answer if self.ready else None

    def cancel(self) -> None:
        self.cancelled = True


class Vlm:
    """Hands out one :class:`Later` per question, for the test to release."""

    def __init__(self, answer: VerifyAnswer) -> None:
        self.answer = answer
        self.asked: list[Later] = []

    def verify(self, image, box, description):
        self.asked.append(Later(self.answer))
        return self.asked[-1]


def _board() -> py_trees.blackboard.Client:
    board = py_trees.blackboard.Client(name="test-ask-ahead")
    for key in (keys.LOCAL_SEARCH, keys.TARGET_TRACK):
        board.register_key(key.name, access=py_trees.common.Access.WRITE)
    board.set(keys.LOCAL_SEARCH.name, LocalArea((2.0, 0.0), 0.8), overwrite=True)
    return board


def _frame(board, robot: Driving, side_px: float) -> None:
    """A new frame: the robot's clock moves on and the track is seen in it."""
    robot.t += 0.1
    board.set(keys.TARGET_TRACK.name, TargetTrack(
        label="sports ball", box=Box(60, 40, 60 + side_px, 40 + side_px), stamp=robot.t, last_seen=robot.t,
        hits=5, image_size=(160, 120), world_point=BALL, track_id=3), overwrite=True)


def _tick(leaf) -> S:
    leaf.tick_once()
    return leaf.status


def test_ask_ahead_asks_from_each_new_viewpoint_without_waiting_and_stops_once_decided():
    board, robot, ledger = _board(), Driving(-1.0), OpinionLedger()
    vlm = Vlm(VerifyAnswer(True, 0.9, "It looks like a red ball."))
    leaf = AskAhead(robot, vlm, "red ball", ledger, votes=2)
    leaf.setup()
    _frame(board, robot, 22.0)
    assert _tick(leaf) == S.RUNNING and len(vlm.asked) == 1         # 3 m away: asked
    assert keys.read(leaf.blackboard, keys.ASKING_AHEAD) == 3
    robot.x = -0.8                                                 # 2.8 m: the same view to a model
    _frame(board, robot, 23.0)
    _tick(leaf)
    assert len(vlm.asked) == 1 and "new viewpoint" in leaf.feedback_message
    robot.x = 0.0                                                  # 2 m: a new view, the first still out
    _frame(board, robot, 30.0)
    _tick(leaf)
    assert len(vlm.asked) == 2
    robot.x = 0.4                                                  # another new view, but two are out
    _frame(board, robot, 36.0)
    _tick(leaf)
    assert len(vlm.asked) == 2
    for answer in vlm.asked:
        answer.ready = True
    _frame(board, robot, 36.0)
    _tick(leaf)
    assert leaf.feedback_message.startswith("VLM: yes (2 yes / 0 no")  # what the answers counted as
    opinions = ledger.opinions(3, BALL)
    assert [o.match for o in opinions] == [True, True]
    assert sorted(round(o.viewpoint.range_m, 1) for o in opinions) == [2.0, 3.0]  # each from its own place
    assert ledger.verdict(3, BALL, 2, 2) is True
    robot.x = 0.45                                                 # decided: nothing more to ask
    _frame(board, robot, 40.0)
    _tick(leaf)
    assert len(vlm.asked) == 2 and keys.read(leaf.blackboard, keys.ASKING_AHEAD) is None
    # It only asks: a confirmation goes on /verified_points from the close-up check.
    assert keys.read(leaf.blackboard, keys.VERIFIED_POINTS) == ()


def _asked_once(answer: VerifyAnswer):
    """AskAhead 3 m from the ball, one question out; ``(board, robot, ledger, vlm, leaf)``."""
    board, robot, ledger = _board(), Driving(-1.0), OpinionLedger()
    vlm = Vlm(answer)
    leaf = AskAhead(robot, vlm, "red ball", ledger, votes=2)
    leaf.setup()
    _frame(board, robot, 22.0)
    _tick(leaf)
    assert len(vlm.asked) == 1
    return board, robot, ledger, vlm, leaf


def test_ask_ahead_answers_below_the_close_up_bar_are_not_opinions():
    board, robot, ledger, vlm, leaf = _asked_once(VerifyAnswer(True, 0.65, "Probably a red ball."))
    vlm.asked[0].ready = True
    _frame(board, robot, 22.0)
    _tick(leaf)
    assert ledger.opinions(3, BALL) == [] and "unusable" in leaf.feedback_message


def test_ask_ahead_cancels_what_is_out_when_it_stops():
    _, _, _, vlm, leaf = _asked_once(VerifyAnswer(True, 0.9, "red"))
    leaf.stop(S.INVALID)
    assert vlm.asked[0].cancelled and keys.read(leaf.blackboard, keys.ASKING_AHEAD) is None


def test_the_close_up_check_concludes_on_answers_asked_ahead_without_waiting_for_its_own():
    board, robot, ledger = _board(), Driving(1.35), OpinionLedger()
    ledger.add(3, BALL, Opinion(True, 0.9, "asked ahead", Viewpoint(-1.0, 0.0, 22.0, 3.0)))
    vlm = Vlm(VerifyAnswer(True, 0.9, "unused"))
    close_up = VerifyTarget(robot, vlm, "red ball", votes=2, ledger=ledger, confirms=True, name="FinalVerify")
    close_up.setup()
    _frame(board, robot, 60.0)
    assert _tick(close_up) == S.RUNNING and len(vlm.asked) == 1   # one yes: it asks close up
    _frame(board, robot, 60.0)
    assert _tick(close_up) == S.RUNNING                           # nothing new: it waits
    ledger.add(3, BALL, Opinion(True, 0.9, "asked ahead too", Viewpoint(0.0, 0.0, 30.0, 2.0)))
    _frame(board, robot, 60.0)
    assert _tick(close_up) == S.SUCCESS                           # the second yes came in meanwhile
    assert vlm.asked[0].cancelled
    assert keys.read(close_up.blackboard, keys.VERIFIED_POINTS) == (BALL,)


def test_the_close_up_check_still_waits_while_the_ledger_is_undecided():
    board, robot, ledger = _board(), Driving(1.35), OpinionLedger()
    vlm = Vlm(VerifyAnswer(True, 0.9, "It looks like a red ball."))
    close_up = VerifyTarget(robot, vlm, "red ball", votes=2, ledger=ledger, confirms=True, name="FinalVerify")
    close_up.setup()
    _frame(board, robot, 60.0)
    _tick(close_up)
    ledger.add(3, BALL, Opinion(False, 0.9, "asked ahead: blue", Viewpoint(-1.0, 0.0, 22.0, 3.0)))
    _frame(board, robot, 60.0)
    assert _tick(close_up) == S.RUNNING and not vlm.asked[0].cancelled  # 0 yes / 1 no decides nothing
    vlm.asked[0].ready = True
    _frame(board, robot, 60.0)
    assert _tick(close_up) == S.FAILURE                           # 1 yes / 1 no: another view is needed
    assert [o.match for o in ledger.opinions(3, BALL)] == [False, True]

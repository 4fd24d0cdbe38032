"""The Verify subtrees: the VLM's judgement on a candidate, and the final close-up check.

Why: "never trusted blindly" applies both ways. A YOLO candidate is only approached once the
VLM agrees it is the described object (asked when its box is large enough to judge), and a
mission only succeeds after a close-up verification with agreeing votes.
"""

from __future__ import annotations

import py_trees

from behaviours.robot import Robot
from behaviours.stop import Stop
from behaviours.verify import TargetLargeEnough, TargetVerified, VerifyTarget
from perception.vlm import Vlm


def check_candidate(robot: Robot, vlm: Vlm, description: str, min_side_px: float = 20.0,
                    min_confidence: float = 0.6, name: str = "CheckCandidate") -> py_trees.behaviour.Behaviour:
    """Lets the approach go on while the candidate is verified or still too small to judge;
    otherwise stops and asks the VLM (RUNNING meanwhile).

    One "yes" lets the approach go on (the close-up verification checks again); two "no"s put
    the candidate on ``/rejected_points`` for the rest of the mission: the next tick drops its
    track and the mission searches again.
    """
    ask = py_trees.composites.Sequence(name="StopAndAsk", memory=True, children=[
        Stop(robot),
        VerifyTarget(robot, vlm, description, min_confidence=min_confidence, votes=1, votes_to_reject=2,
                     name="VerifyCandidate"),
    ])
    return py_trees.composites.Selector(name=name, memory=False, children=[
        TargetVerified(),
        py_trees.decorators.Inverter(name="TooSmallToJudge", child=TargetLargeEnough(min_side_px)),
        py_trees.decorators.FailureIsRunning(name="AskUntilAnswered", child=ask),
    ])


def verify(robot: Robot, vlm: Vlm, description: str, votes: int = 2, min_confidence: float = 0.7,
           source: str = "track", name: str = "Verify") -> py_trees.behaviour.Behaviour:
    """Stop, then ask for ``votes`` agreeing close-up verifications.

    Returns RUNNING while asking, SUCCESS when confirmed. A "no" rejects the target and, like
    an unusable VLM, returns RUNNING for this tick so the mission re-plans from the top.
    """
    steps = py_trees.composites.Sequence(name=name, memory=True, children=[
        Stop(robot),
        VerifyTarget(robot, vlm, description, min_confidence=min_confidence, votes=votes, source=source,
                     name="FinalVerify"),
    ])
    return py_trees.decorators.FailureIsRunning(name=f"{name}OrReplan", child=steps)

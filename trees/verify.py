"""The Verify subtrees: the VLM's judgement on a candidate, and the final close-up check.

Why: "never trusted blindly" applies both ways, and a real VLM at temperature 0 gives the same
answer to the same view, so reliability comes from opinions formed at *different viewpoints*,
kept in one :class:`behaviours.verify.OpinionLedger` that a mission's verify leaves share:

* on the way in (``check_candidate``, ticked before each servo step), the VLM is asked once
  the candidate's box is large enough to judge, and again at each new viewpoint (the box
  grew 30 %, or the robot moved) while the opinions do not lean "yes"; one "yes" lets the
  approach go on; two "no"s from two viewpoints reject the candidate for the rest of the
  mission (one wrong "no" is outvoted later, never final);
* close up (``verify``), one more opinion: the mission succeeds on two "yes" from distinct
  viewpoints (the mid-range one and the close-up one) with more "yes" than "no";
* in a memory-first mission's local search (``ask_on_the_way``), the candidate is where memory
  saw the object, so the approach to it does not stop for the mid-range question: it is asked
  on the way in (``behaviours.ask_ahead``), from each new viewpoint with up to two questions
  out at once, until the opinions decide at the close-up check's votes, and stopped for at
  1.5 m if no opinion came (``behaviours.asked_ahead``). The votes needed are the same: memory
  saves the stops, never an opinion;
* when the close-up opinion leaves it undecided (one "yes", one "no"), the robot backs off
  for a third viewpoint (``check_candidate``'s step-back branch, which runs before the servo
  so that the approach does not fight it), then drives in again.

Every opinion, on the way in and close up, is a verify answer weighed against the open
question asked beside it (``perception.vlm.evidence``): a "yes" whose open answer names
another colour or kind is a "no", so each "yes" that counts carries evidence a yes/no alone
cannot give.
"""

from __future__ import annotations

import math

import py_trees

from behaviours.back_off import BackOff
from behaviours.opinion_needed import OpinionNeeded
from behaviours.asked_ahead import AskedAhead
from behaviours.stop import Stop
from behaviours.target_close import TargetClose
from behaviours.target_large_enough import TargetLargeEnough
from behaviours.verify import VerifyTarget
from perception.vlm.client import Vlm
from perception.vlm.opinions import OpinionLedger
from robot_api.robot import Robot

#: Agreeing opinions from distinct viewpoints that confirm / reject a target.
CONFIRM_VOTES = 2
REJECT_VOTES = 2


def check_candidate(robot: Robot, vlm: Vlm, query: str, ledger: OpinionLedger, stop_distance_m: float,
                    min_side_px: float = 20.0, min_confidence: float = 0.6, final_min_confidence: float = 0.7,
                    max_bearing_deg: float = 8.0, ask_on_the_way: bool = False,
                    name: str = "CheckCandidate") -> py_trees.behaviour.Behaviour:
    """Lets the approach go on while the candidate leans "yes", is too small to judge, or was
    already asked about from here; otherwise stops and asks the VLM (RUNNING meanwhile).

    When the final close-up check left the target undecided, this subtree (not the servo)
    owns the robot: it backs off, stops and asks from there.

    With ``ask_on_the_way``, the check lets the approach to the candidate at a recalled place
    go on (``AskedAhead?``): its questions are asked on the way in
    (``behaviours.ask_ahead.AskAhead``, beside perception in a memory-first mission's local
    search), into the shared ledger; if the robot comes within AskAhead's floor with no
    opinion yet, it stops and asks there. Any other candidate is stopped for and asked about
    as usual.
    """
    step_back = py_trees.composites.Sequence(name="StepBackForAnotherView", memory=True, children=[
        TargetClose(robot, stop_distance_m=stop_distance_m, max_bearing_rad=math.radians(max_bearing_deg),
                    name="AtTheTarget?"),
        OpinionNeeded(robot, ledger, votes=CONFIRM_VOTES, votes_to_reject=REJECT_VOTES, here=False),
        BackOff(robot, ledger=ledger),
        Stop(robot),
        VerifyTarget(robot, vlm, query, min_confidence=final_min_confidence, votes=CONFIRM_VOTES,
                     votes_to_reject=REJECT_VOTES, ledger=ledger, name="VerifyFromFarther"),
    ])
    ask = py_trees.composites.Sequence(name="StopAndAsk", memory=True, children=[
        Stop(robot),
        VerifyTarget(robot, vlm, query, min_confidence=min_confidence, votes=1,
                     votes_to_reject=REJECT_VOTES, ledger=ledger, name="VerifyCandidate"),
    ])
    # At the recalled place the questions are asked on the way (behaviours.ask_ahead): the approach goes on.
    asked_ahead = [AskedAhead(robot, ledger, name="AskedOnTheWay")] if ask_on_the_way else []
    return py_trees.composites.Selector(name=name, memory=False, children=[
        py_trees.decorators.Inverter(name="TooSmallToJudge", child=TargetLargeEnough(min_side_px)),
        py_trees.decorators.SuccessIsRunning(name="ThenReplan", child=step_back),
        *asked_ahead,
        py_trees.decorators.Inverter(name="NothingToAskHere", child=OpinionNeeded(
            robot, ledger, votes=1, votes_to_reject=REJECT_VOTES, here=True)),
        py_trees.decorators.FailureIsRunning(name="AskUntilAnswered", child=ask),
    ])


def verify_steps(robot: Robot, vlm: Vlm, query: str, votes: int = CONFIRM_VOTES, min_confidence: float = 0.7,
                 source: str = "track", ledger: OpinionLedger | None = None, votes_to_reject: int = REJECT_VOTES,
                 name: str = "Verify") -> py_trees.behaviour.Behaviour:
    """Stop, then one close-up opinion: SUCCESS once ``votes`` opinions from distinct
    viewpoints agree, FAILURE on a rejection or an undecided verdict (the caller decides
    what a failure means: :func:`verify` re-plans, the adaptive pattern changes phase)."""
    return py_trees.composites.Sequence(name=name, memory=True, children=[
        Stop(robot),
        VerifyTarget(robot, vlm, query, min_confidence=min_confidence, votes=votes, source=source,
                     votes_to_reject=votes_to_reject, ledger=ledger, confirms=True, name="FinalVerify"),
    ])


def verify(robot: Robot, vlm: Vlm, query: str, votes: int = CONFIRM_VOTES, min_confidence: float = 0.7,
           source: str = "track", ledger: OpinionLedger | None = None, votes_to_reject: int = REJECT_VOTES,
           name: str = "Verify") -> py_trees.behaviour.Behaviour:
    """Stop, then one close-up opinion; SUCCESS once ``votes`` opinions from distinct
    viewpoints agree (with ``ledger``, the candidate check's opinions count).

    Returns RUNNING while asking, SUCCESS when confirmed. A rejection, or an undecided
    verdict that needs another viewpoint, returns RUNNING for this tick so the mission
    re-plans from the top (the candidate check then steps back for that viewpoint).
    The steps (:func:`verify_steps`) are the decorator's ``decorated`` child.
    """
    steps = verify_steps(robot, vlm, query, votes=votes, min_confidence=min_confidence, source=source,
                         ledger=ledger, votes_to_reject=votes_to_reject, name=name)
    return py_trees.decorators.FailureIsRunning(name=f"{name}OrReplan", child=steps)

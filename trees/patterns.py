"""The hybrid YOLO + VLM mission patterns, built from the shared subtrees.

Why: the fast detector knows fixed classes, the slow VLM knows words. How to combine them is
the design choice of a mission, so each pattern is one factory here, sharing the Search,
Approach and Verify subtrees:

* ``sequential`` (default): YOLO finds ``base_class`` candidates, the VLM judges each once
  its box is large enough, the approach servoes on the YOLO track, and a close-up opinion
  that agrees with the mid-range one ends the mission (``trees.verify``: opinions count only
  from distinct viewpoints, as a temperature-0 model says the same thing about the same view).
* ``parallel``: YOLO at 10 Hz and VLM locate at ~0.3 Hz run side by side; a track may only
  start on a YOLO candidate near the VLM's latest (grounded) sighting; the same candidate
  check and close-up verification.
* ``adaptive``: the strategy follows the mission phase, kept by a ``transitions`` state
  machine (``behaviours.phase``): VLM locate searches, YOLO approaches, VLM verifies.

Where the VLM sights the object and the detector sees nothing there (far and small, or
another class), ``parallel`` and ``adaptive`` drive towards the sighting until the detector
can judge it (``ApproachSighting``), never waiting in place; a sighting that turns out empty
on arrival goes on ``/rejected_points`` so the search does not return to it.
* ``yolo_only`` (baseline): no semantics; it stops at the first ``base_class`` object.
* ``vlm_only`` (baseline): stop-and-look VLM locate, drive to the sighting, VLM verify.

When no ``base_class`` is given and the query names none of the detector's classes
(``perception.vocabulary``), every pattern falls back to ``vlm_only``.
"""

from __future__ import annotations

import math
from typing import Optional, Sequence

import py_trees

from behaviours import keys
from behaviours.approach_sighting import ApproachSighting
from behaviours.decorators import SimTimeout
from behaviours.detect import Detect
from behaviours.drive_to import DriveTo
from behaviours.have_sighting import HaveSighting
from behaviours.have_target import HaveTarget
from behaviours.locate import LocateWithVlm
from behaviours.opinions import OpinionLedger
from behaviours.phase import InPhase, MissionPhases, PhaseTransition
from behaviours.robot import Robot
from behaviours.scan import Scan
from behaviours.select_target import SelectTarget
from behaviours.stop import Stop
from behaviours.verify import VerifyTarget
from behaviours.wait import SimWait
from perception.control import ServoGains
from perception.detector import Detector
from perception.vlm import Vlm
from trees.approach import approach
from trees.composition import beside_perception, continuous
from trees.search import move_to_vantage, scan_and_move, search
from trees.verify import CONFIRM_VOTES, REJECT_VOTES, check_candidate, verify

PATTERNS = ("sequential", "parallel", "adaptive", "yolo_only", "vlm_only")


def _explore(robot: Robot, vantage_points: Sequence[tuple[float, float]], scan_yaw_rate: float,
             explore: Optional[py_trees.behaviour.Behaviour] = None) -> py_trees.behaviour.Behaviour:
    return explore if explore is not None else scan_and_move(robot, vantage_points, scan_yaw_rate)


def vlm_scan_rate(robot: Robot, scan_yaw_rate: float, vlm_rate_hz: float) -> float:
    """The scan rate when the VLM searches: at most 0.8 of a field of view per VLM period.

    Why: the VLM sees one frame per request; turning faster than a field of view per request
    leaves gaps the VLM never looks at.
    """
    hfov = robot.observe().intrinsics.horizontal_fov  # lazy: reads intrinsics, renders nothing
    return min(scan_yaw_rate, 0.8 * hfov * vlm_rate_hz)


def _search_with_sightings(robot: Robot, vantage_points, scan_yaw_rate: float, name: str = "Search",
                           explore: Optional[py_trees.behaviour.Behaviour] = None):
    """Search that drives towards a VLM sighting until the detector can judge it."""
    return py_trees.composites.Selector(name=name, memory=False, children=[
        HaveTarget(name="TargetSelected?"),
        py_trees.composites.Sequence(name="TowardsSighting", memory=False, children=[
            HaveSighting(), ApproachSighting(robot)]),
        _explore(robot, vantage_points, scan_yaw_rate, explore),
    ])


def sequential(robot: Robot, detector: Detector, vlm: Vlm, query: str, base_class: str,
               vantage_points: Sequence[tuple[float, float]], gains: ServoGains, stop_distance_m: float,
               detect_rate_hz: float = 10.0, scan_yaw_rate: float = 0.6, min_score: float = 0.35,
               explore: Optional[py_trees.behaviour.Behaviour] = None,
               goal_radius_m: Optional[float] = None) -> py_trees.behaviour.Behaviour:
    """YOLO candidates, each verified by the VLM, approached on the YOLO track, verified close up.

    With ``goal_radius_m`` (a memory-first local search) only candidates near ``/goal_point``,
    where the query was verified before, are taken up.
    """
    ledger = OpinionLedger()
    check = check_candidate(robot, vlm, query, ledger, stop_distance_m=stop_distance_m)
    return beside_perception(
        continuous([Detect(robot, detector, rate_hz=detect_rate_hz),
                    SelectTarget(base_class, min_score=min_score, near_goal_m=goal_radius_m)]),
        py_trees.composites.Sequence(name="SearchApproachVerify", memory=False, children=[
            search(robot, vantage_points, scan_yaw_rate=scan_yaw_rate, explore=explore),
            approach(robot, stop_distance_m=stop_distance_m, gains=gains, check=check),
            verify(robot, vlm, query, ledger=ledger),
        ]), name="Sequential")


def parallel(robot: Robot, detector: Detector, vlm: Vlm, query: str, base_class: str,
             vantage_points: Sequence[tuple[float, float]], gains: ServoGains, stop_distance_m: float,
             detect_rate_hz: float = 10.0, vlm_rate_hz: float = 0.3, scan_yaw_rate: float = 0.6,
             min_score: float = 0.35, explore: Optional[py_trees.behaviour.Behaviour] = None,
             goal_radius_m: Optional[float] = None) -> py_trees.behaviour.Behaviour:
    """YOLO and VLM locate side by side, merged on the blackboard by world position.

    With ``goal_radius_m`` (memory-first local search) the remembered, verified place stands
    in for the VLM's sighting: a track may start near ``/goal_point`` without one.
    """
    ledger = OpinionLedger()
    return beside_perception(
        continuous([Detect(robot, detector, rate_hz=detect_rate_hz),
                    LocateWithVlm(robot, vlm, query, rate_hz=vlm_rate_hz),
                    SelectTarget(base_class, min_score=min_score, require_sighting=goal_radius_m is None,
                                 near_goal_m=goal_radius_m)]),
        py_trees.composites.Sequence(name="SearchApproachVerify", memory=False, children=[
            _search_with_sightings(robot, vantage_points, vlm_scan_rate(robot, scan_yaw_rate, vlm_rate_hz),
                                   explore=explore),
            approach(robot, stop_distance_m=stop_distance_m, gains=gains,
                     check=check_candidate(robot, vlm, query, ledger, stop_distance_m=stop_distance_m)),
            verify(robot, vlm, query, ledger=ledger),
        ]), name="Parallel")


def adaptive(robot: Robot, detector: Detector, vlm: Vlm, query: str, base_class: str,
             vantage_points: Sequence[tuple[float, float]], gains: ServoGains, stop_distance_m: float,
             detect_rate_hz: float = 10.0, vlm_rate_hz: float = 0.3, scan_yaw_rate: float = 0.6,
             min_score: float = 0.35, phases: Optional[MissionPhases] = None,
             explore: Optional[py_trees.behaviour.Behaviour] = None,
             goal_radius_m: Optional[float] = None) -> py_trees.behaviour.Behaviour:
    """VLM search -> YOLO approach -> VLM verify, the phase kept by a state machine."""
    phases = phases or MissionPhases(robot.now)
    ledger = OpinionLedger()

    def then(trigger: str) -> py_trees.behaviour.Behaviour:
        # A transition changes the phase; the branch reports RUNNING so the tree re-plans next tick.
        return py_trees.decorators.SuccessIsRunning(name=f"Then:{trigger}", child=PhaseTransition(phases, trigger))

    vlm_in_search = py_trees.composites.Selector(name="VlmWhileSearching", memory=False, children=[
        py_trees.decorators.Inverter(name="NotSearching", child=InPhase(phases, "search")),
        LocateWithVlm(robot, vlm, query, rate_hz=vlm_rate_hz),
    ])
    search_phase = py_trees.composites.Sequence(name="SearchPhase", memory=False, children=[
        InPhase(phases, "search"),
        py_trees.composites.Selector(name="Search", memory=False, children=[
            py_trees.composites.Sequence(name="Found", memory=False, children=[HaveTarget(), then("found")]),
            py_trees.composites.Sequence(name="TowardsSighting", memory=False, children=[
                HaveSighting(), ApproachSighting(robot)]),
            _explore(robot, vantage_points, vlm_scan_rate(robot, scan_yaw_rate, vlm_rate_hz), explore),
        ]),
    ])
    approach_phase = py_trees.composites.Sequence(name="ApproachPhase", memory=False, children=[
        InPhase(phases, "approach"),
        py_trees.composites.Selector(name="ApproachOrLost", memory=False, children=[
            py_trees.composites.Sequence(name="Lost", memory=False, children=[
                py_trees.decorators.Inverter(name="NoTarget", child=HaveTarget()), then("lost")]),
            py_trees.composites.Sequence(name="Arrive", memory=False, children=[
                approach(robot, stop_distance_m=stop_distance_m, gains=gains,
                         check=check_candidate(robot, vlm, query, ledger, stop_distance_m=stop_distance_m)),
                then("arrived")]),
        ]),
    ])
    verify_steps = py_trees.composites.Sequence(name="Verify", memory=True, children=[
        Stop(robot),
        VerifyTarget(robot, vlm, query, min_confidence=0.7, votes=CONFIRM_VOTES, votes_to_reject=REJECT_VOTES,
                     ledger=ledger, confirms=True, name="FinalVerify"),
    ])
    verify_phase = py_trees.composites.Sequence(name="VerifyPhase", memory=False, children=[
        InPhase(phases, "verify"),
        py_trees.composites.Selector(name="VerifiedOrRejected", memory=False, children=[
            py_trees.composites.Sequence(name="Confirm", memory=False, children=[verify_steps, then("verified")]),
            then("rejected"),
        ]),
    ])
    root = beside_perception(
        continuous([Detect(robot, detector, rate_hz=detect_rate_hz), vlm_in_search,
                    SelectTarget(base_class, min_score=min_score, require_sighting=goal_radius_m is None,
                                 near_goal_m=goal_radius_m)]),
        py_trees.composites.Selector(name="ByPhase", memory=False, children=[
            search_phase, approach_phase, verify_phase, InPhase(phases, "done", name="Done?"),
        ]), name="Adaptive")
    root.phases = phases  # type: ignore[attr-defined]  (for tests and the summary: the phase history)
    return root


def yolo_only(robot: Robot, detector: Detector, base_class: str, vantage_points: Sequence[tuple[float, float]],
              gains: ServoGains, stop_distance_m: float, detect_rate_hz: float = 10.0, scan_yaw_rate: float = 0.6,
              min_score: float = 0.35) -> py_trees.behaviour.Behaviour:
    """The baseline without semantics: the first ``base_class`` object is the target."""
    return beside_perception(
        continuous([Detect(robot, detector, rate_hz=detect_rate_hz), SelectTarget(base_class, min_score=min_score)]),
        py_trees.composites.Sequence(name="SearchThenApproach", memory=False, children=[
            search(robot, vantage_points, scan_yaw_rate=scan_yaw_rate),
            approach(robot, stop_distance_m=stop_distance_m, gains=gains),
        ]), name="YoloOnly")


def vlm_only(robot: Robot, vlm: Vlm, query: str, vantage_points: Sequence[tuple[float, float]],
             stop_distance_m: float, max_speed: float = 0.4, vlm_rate_hz: float = 0.5,
             look_wait_s: float = 4.0, explore: Optional[py_trees.behaviour.Behaviour] = None
             ) -> py_trees.behaviour.Behaviour:
    """The baseline without a detector: turn a field of view, stand and ask, go to the sighting.

    Its close-up verification decides alone: the locate sighting that brought it there was
    the VLM's opinion from another viewpoint."""
    look_step = py_trees.composites.Sequence(name="TurnAndLook", memory=True, children=[
        Scan(robot, yaw_rate=0.6, sweep_rad=math.radians(60.0)), SimWait(robot, look_wait_s, name="LookWait")])
    if explore is None:
        explore = py_trees.decorators.Repeat(name="Explore", num_success=-1, child=py_trees.composites.Sequence(
            name="LookAroundThenMove", memory=True, children=[
                py_trees.decorators.Repeat(name="LookAround", num_success=6, child=look_step),
                move_to_vantage(robot, vantage_points)]))
    search_tree = py_trees.composites.Selector(name="Search", memory=False, children=[HaveSighting(), explore])
    go = py_trees.composites.Sequence(name="Approach", memory=False, children=[
        HaveSighting(),
        DriveTo(robot, keys.VLM_SIGHTING, stop_distance_m=stop_distance_m, facing_rad=math.radians(8),
                max_speed=max_speed, clearance_m=0.45, goal_clear_radius_m=0.5, turn_in_place_when_close=False,
                name="GoToSighting"),
        Stop(robot)])
    return beside_perception(
        continuous([LocateWithVlm(robot, vlm, query, rate_hz=vlm_rate_hz, pause_while_tracking=False)]),
        py_trees.composites.Sequence(name="SearchApproachVerify", memory=False, children=[
            search_tree, go, verify(robot, vlm, query, source="sighting", votes=1, votes_to_reject=1)]),
        name="VlmOnly")


def build_pattern(pattern: str, robot: Robot, detector: Optional[Detector], vlm: Optional[Vlm], query: str,
                  base_class: Optional[str], vantage_points: Sequence[tuple[float, float]], budget_s: float,
                  stop_distance_m: float = 0.65, max_speed: float = 0.4, max_yaw_rate: float = 1.0,
                  detect_rate_hz: float = 10.0, vlm_rate_hz: float = 0.3, scan_yaw_rate: float = 0.6,
                  min_score: float = 0.35, explore: Optional[py_trees.behaviour.Behaviour] = None,
                  goal_radius_m: Optional[float] = None) -> py_trees.behaviour.Behaviour:
    """Builds one of :data:`PATTERNS` inside the mission's robot-clock budget.

    ``explore`` replaces what the pattern does while it has found nothing (default: scan,
    then the nearest unvisited vantage point); memory-first missions pass "go to the
    remembered place, look around, give up" (``trees.memory``), with ``goal_radius_m`` so
    that only candidates near that place are taken up.

    Raises:
        ValueError: unknown pattern, a pattern that needs a VLM without one, or ``yolo_only``
            without a detector class.
    """
    if pattern not in PATTERNS:
        raise ValueError(f"unknown pattern {pattern!r} (known: {', '.join(PATTERNS)})")
    if pattern != "yolo_only" and vlm is None:
        raise ValueError(f"the {pattern} pattern needs a VLM (run with --vlm sim or --vlm openai)")
    if base_class is None:
        if pattern == "yolo_only":
            raise ValueError(f"yolo_only needs a detector class; {query!r} names none")
        pattern = "vlm_only"
    gains = ServoGains(max_vx=max_speed, max_wz=max_yaw_rate)
    if pattern == "sequential":
        tree = sequential(robot, detector, vlm, query, base_class, vantage_points, gains, stop_distance_m,
                          detect_rate_hz, scan_yaw_rate, min_score, explore=explore,
                          goal_radius_m=goal_radius_m)
    elif pattern == "parallel":
        tree = parallel(robot, detector, vlm, query, base_class, vantage_points, gains, stop_distance_m,
                        detect_rate_hz, vlm_rate_hz, scan_yaw_rate, min_score, explore=explore,
                        goal_radius_m=goal_radius_m)
    elif pattern == "adaptive":
        tree = adaptive(robot, detector, vlm, query, base_class, vantage_points, gains, stop_distance_m,
                        detect_rate_hz, vlm_rate_hz, scan_yaw_rate, min_score, explore=explore,
                        goal_radius_m=goal_radius_m)
    elif pattern == "yolo_only":
        tree = yolo_only(robot, detector, base_class, vantage_points, gains, stop_distance_m, detect_rate_hz,
                         scan_yaw_rate, min_score)
    else:
        tree = vlm_only(robot, vlm, query, vantage_points, stop_distance_m, max_speed, explore=explore)
    budget = SimTimeout(tree, robot, budget_s, name="MissionBudget")
    budget.pattern = pattern  # type: ignore[attr-defined]
    return budget

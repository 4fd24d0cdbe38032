"""VerifyTarget: ask the VLM whether the tracked target is what the user described.

Why: YOLO says "a sports ball"; the user asked for "the red ball". The VLM is slow and not
always right, and a real one at temperature 0 is *consistently* wrong about a given view: the
same crop asked twice gets the same answer, so votes on one crop buy nothing. What does buy
reliability is a second opinion from somewhere else. So opinions are kept per candidate in an
:class:`OpinionLedger` (a plain object the mission's verify leaves share, like the phase
machine the adaptive pattern's leaves share), each with the viewpoint it was formed from,
and a new question is only asked from a viewpoint no earlier opinion came from (the robot
moved or the box grew or shrank enough). A confirmation and a rejection both need agreeing
opinions from distinct viewpoints; a single wrong "no" never rejects the true target.

The leaf asks without blocking (submit, RUNNING, poll; cancelled in ``terminate()``). An
unusable answer (unparseable, low confidence, timed out) is asked again on a differently
framed crop: the same crop would get the same unusable answer. A rejected candidate's world
point goes on ``/rejected_points`` so the mission never selects it again; a confirmed one
goes on ``/verified_points``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
import py_trees

from behaviours import keys
from behaviours.robot import Robot
from behaviours.select_target import near_any
from perception.types import Box, TargetTrack, Verdict
from perception.vlm import PendingAnswer, Vlm


@dataclass(frozen=True)
class Viewpoint:
    """Where an opinion was formed: the camera's planar position, the box's shorter side and
    the range to the candidate (``inf`` when its world point is unknown)."""

    x: float
    y: float
    side_px: float
    range_m: float = math.inf


@dataclass(frozen=True)
class Opinion:
    """One usable VLM verdict on a candidate, and the viewpoint it came from."""

    match: bool
    confidence: float
    reason: str
    viewpoint: Viewpoint


def distinct_viewpoints(a: Viewpoint, b: Viewpoint, min_move_fraction: float = 0.35,
                        min_size_ratio: float = 1.3) -> bool:
    """Whether two viewpoints show a candidate differently enough for independent opinions:
    the box's side changed by ``min_size_ratio`` (the range changed by about as much), or the
    camera moved ``min_move_fraction`` of the range (about 20 degrees around the candidate).
    A step of a few centimetres at several metres is the same view to a model."""
    ratio = max(a.side_px, b.side_px) / max(1e-6, min(a.side_px, b.side_px))
    moved = math.hypot(a.x - b.x, a.y - b.y)
    return ratio >= min_size_ratio or moved >= min_move_fraction * min(a.range_m, b.range_m)


def decide(yes: int, no: int, votes: int, votes_to_reject: int) -> Optional[bool]:
    """The verdict of the opinions so far: True with ``votes`` yes and more yes than no,
    False with ``votes_to_reject`` no and more no than yes, None while undecided."""
    if yes >= votes and yes > no:
        return True
    if no >= votes_to_reject and no > yes:
        return False
    return None


@dataclass
class _Candidate:
    track_ids: set
    world_point: Optional[tuple[float, float, float]]
    opinions: list = field(default_factory=list)


class OpinionLedger:
    """The VLM's opinions on each candidate of one mission, by track id and by place.

    Args:
        radius_m: a candidate within this of an earlier one (planar) is the same one.
        min_move_fraction: see :func:`distinct_viewpoints`.
        min_size_ratio: see :func:`distinct_viewpoints`.
    """

    def __init__(self, radius_m: float = 0.5, min_move_fraction: float = 0.35, min_size_ratio: float = 1.3) -> None:
        self.radius_m = radius_m
        self.min_move_fraction = min_move_fraction
        self.min_size_ratio = min_size_ratio
        self._candidates: list[_Candidate] = []

    def _find(self, track_id: Optional[int], world_point) -> Optional[_Candidate]:
        for candidate in self._candidates:
            if track_id is not None and track_id in candidate.track_ids:
                return candidate
        for candidate in self._candidates:
            if candidate.world_point is not None and near_any(world_point, [candidate.world_point], self.radius_m):
                if track_id is not None:
                    candidate.track_ids.add(track_id)
                return candidate
        return None

    def opinions(self, track_id: Optional[int], world_point) -> list[Opinion]:
        """The opinions on the candidate with this track id or near this world point."""
        candidate = self._find(track_id, world_point)
        return list(candidate.opinions) if candidate is not None else []

    def add(self, track_id: Optional[int], world_point, opinion: Opinion) -> None:
        """Records an opinion on the candidate (created on first sight)."""
        candidate = self._find(track_id, world_point)
        if candidate is None:
            candidate = _Candidate(set() if track_id is None else {track_id}, world_point)
            self._candidates.append(candidate)
        if candidate.world_point is None:
            candidate.world_point = world_point
        candidate.opinions.append(opinion)

    def is_new(self, opinions: list[Opinion], here: Viewpoint) -> bool:
        """Whether ``here`` is distinct from every viewpoint the opinions came from."""
        return all(distinct_viewpoints(here, o.viewpoint, self.min_move_fraction, self.min_size_ratio)
                   for o in opinions)

    @staticmethod
    def tally(opinions: list[Opinion]) -> tuple[int, int]:
        """``(yes, no)`` counts."""
        yes = sum(o.match for o in opinions)
        return yes, len(opinions) - yes


def current_subject(blackboard, observation, source: str):
    """``(box, (track_id, stamp, world_point), viewpoint)`` of what is to be verified in the
    current frame, or ``(None, reason)``: the tracked target (``source="track"``) or the VLM
    sighting (``"sighting"``, only once the camera stands where that frame was taken)."""
    if source == "track":
        track: Optional[TargetTrack] = keys.read(blackboard, keys.TARGET_TRACK)
        if track is None:
            return None, "no target to verify"
        if track.stamp != observation.stamp:
            return None, "waiting for a fresh frame of the target"
        box, about = track.box, (track.track_id, track.stamp, track.world_point)
    else:
        sighting = keys.read(blackboard, keys.VLM_SIGHTING)
        if sighting is None:
            return None, "no sighting to verify"
        moved = sighting.camera_pose is None or (
            float(np.linalg.norm(sighting.camera_pose.position - observation.camera_pose.position)) > 0.02
            or float(np.abs(sighting.camera_pose.rotation - observation.camera_pose.rotation).max()) > 0.02)
        if moved:
            return None, "waiting for a sighting from where the robot stands"
        box, about = sighting.box, (None, sighting.stamp, sighting.world_point)
    position = observation.camera_pose.position
    point = about[2]
    range_m = math.inf if point is None else math.hypot(point[0] - position[0], point[1] - position[1])
    viewpoint = Viewpoint(float(position[0]), float(position[1]), float(min(box.width, box.height)), float(range_m))
    return (box, about, viewpoint), ""


class VerifyTarget(py_trees.behaviour.Behaviour):
    """Verifies the tracked target's crop with the VLM, one opinion per viewpoint.

    Blackboard:
        reads ``/target_track`` (or ``/vlm_sighting``); writes ``/verdict``, ``/verified_points``,
        ``/rejected_points``.

    Parameters:
        robot: the robot (its current frame is cropped).
        vlm: the VLM client.
        description: what the target must be ("red ball").
        min_confidence: a "yes" below this counts as unusable and is asked again (re-framed).
        votes: "yes" opinions from distinct viewpoints that decide for the target (with more
            yes than no). ``votes=1`` is a candidate check that lets an approach go on.
        votes_to_reject: "no" opinions from distinct viewpoints that reject it (with more no
            than yes; default 2). A rejection lasts the whole mission.
        max_attempts: unusable answers in a row before giving up for now.
        retry_delay_s: robot seconds to wait after an unusable answer before asking again
            (a VLM server that is down is not hammered).
        source: ``"track"`` verifies ``/target_track``'s box; ``"sighting"`` verifies
            ``/vlm_sighting``'s box, once the camera stands where that frame was taken
            (for missions without a detector).
        ledger: the opinions shared with the mission's other verify leaves (default: its own).
        confirms: whether a decision for the target puts it on ``/verified_points`` (default:
            ``votes >= 2``; a ``votes=1`` candidate check only lets the approach go on).

    Returns:
        RUNNING while waiting; SUCCESS once the opinions decide for the target (yes
        ``votes`` times from distinct viewpoints); FAILURE when they reject it (on
        ``/rejected_points``), when there is no target, after ``max_attempts`` unusable
        answers, when a new opinion leaves them undecided, or when they are undecided and one
        already came from here: another viewpoint is needed (nothing is recorded then).
    """

    def __init__(self, robot: Robot, vlm: Vlm, description: str, min_confidence: float = 0.6, votes: int = 1,
                 max_attempts: int = 3, source: str = "track", retry_delay_s: float = 2.0,
                 votes_to_reject: int = 2, ledger: Optional[OpinionLedger] = None,
                 confirms: Optional[bool] = None, name: str = "VerifyTarget") -> None:
        super().__init__(name=name)
        if not description.strip():
            raise ValueError("VerifyTarget needs a non-empty description")
        if not 0.0 <= min_confidence <= 1.0:
            raise ValueError(f"min_confidence must be in [0, 1], got {min_confidence!r}")
        if votes < 1 or max_attempts < 1 or votes_to_reject < 1:
            raise ValueError("votes, votes_to_reject and max_attempts must be >= 1")
        if source not in ("track", "sighting"):
            raise ValueError(f"source must be 'track' or 'sighting', got {source!r}")
        self.votes_to_reject = votes_to_reject
        self.confirms = votes >= 2 if confirms is None else confirms
        self.source = source
        self.retry_delay_s = retry_delay_s
        self._retry_at = -math.inf
        self.robot = robot
        self.vlm = vlm
        self.description = description
        self.min_confidence = min_confidence
        self.votes = votes
        self.max_attempts = max_attempts
        self.ledger = ledger if ledger is not None else OpinionLedger()
        self._pending: Optional[PendingAnswer] = None
        self._asked_about: Optional[tuple] = None
        self._viewpoint: Optional[Viewpoint] = None
        self._failures = 0
        self._reframe = 0  # never reset: each unusable answer is followed by a new framing
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.TARGET_TRACK)
        keys.register(self.blackboard, keys.VLM_SIGHTING)
        for key in (keys.VERDICT, keys.VERIFIED_POINTS, keys.REJECTED_POINTS):
            keys.register(self.blackboard, key, write=True)

    def setup(self, **kwargs) -> None:
        for key, value in ((keys.VERDICT, None), (keys.VERIFIED_POINTS, ()), (keys.REJECTED_POINTS, ())):
            if not self.blackboard.exists(key.name):
                self.blackboard.set(key.name, value, overwrite=True)

    def initialise(self) -> None:
        self._pending = None
        self._failures = 0

    def _record(self, about: tuple, match: bool, confidence: float, reason: str) -> None:
        track_id, stamp, world_point = about
        verdict = Verdict(match=match, confidence=confidence, reason=reason,
                          track_id=track_id if track_id is not None else 0, stamp=stamp, world_point=world_point)
        self.blackboard.set(keys.VERDICT.name, verdict, overwrite=True)
        if world_point is not None and (self.confirms or not match):
            key = keys.VERIFIED_POINTS if match else keys.REJECTED_POINTS
            points = tuple(keys.read(self.blackboard, key, ()))
            if not near_any(world_point, points, 0.05):
                self.blackboard.set(key.name, points + (world_point,), overwrite=True)

    def _conclude(self, about: tuple, opinions: list[Opinion]) -> Optional[py_trees.common.Status]:
        yes, no = OpinionLedger.tally(opinions)
        verdict = decide(yes, no, self.votes, self.votes_to_reject)
        if verdict is None:
            return None
        last = [o for o in opinions if o.match == verdict][-1]
        self._record(about, verdict, last.confidence, last.reason)
        self.feedback_message = (f"VLM: {'yes' if verdict else 'no'} ({yes} yes / {no} no from distinct "
                                 f"viewpoints; {last.reason})")
        return py_trees.common.Status.SUCCESS if verdict else py_trees.common.Status.FAILURE

    def _crop(self, box: Box, width: int, height: int) -> Box:
        """The box to ask about: as tracked, or framed wider after unusable answers."""
        extra = 0.2 * (self._reframe % 4)
        return box.padded(extra).clipped(width, height) if extra else box

    def _ask(self) -> py_trees.common.Status:
        if self.robot.now() < self._retry_at:
            self.feedback_message = f"VLM answer unusable; asking again at t={self._retry_at:.1f}s"
            return py_trees.common.Status.RUNNING
        observation = self.robot.observe()
        subject, why = current_subject(self.blackboard, observation, self.source)
        if subject is None:
            self.feedback_message = why
            return py_trees.common.Status.FAILURE if why.startswith("no ") else py_trees.common.Status.RUNNING
        box, about, viewpoint = subject
        opinions = self.ledger.opinions(about[0], about[2])
        decided = self._conclude(about, opinions)
        if decided is not None:
            return decided
        if not self.ledger.is_new(opinions, viewpoint):
            yes, no = OpinionLedger.tally(opinions)
            self.feedback_message = f"undecided ({yes} yes / {no} no); needs another viewpoint"
            return py_trees.common.Status.FAILURE
        self._asked_about, self._viewpoint = about, viewpoint
        height, width = observation.rgb.shape[:2]
        self._pending = self.vlm.verify(observation.rgb, self._crop(box, width, height), self.description)
        self.feedback_message = f"asked: is it {self.description}?"
        return py_trees.common.Status.RUNNING

    def _count(self, answer) -> Optional[py_trees.common.Status]:
        """Folds one answer in; returns the leaf's final status once the opinions decide."""
        about, viewpoint = self._asked_about, self._viewpoint
        assert about is not None and viewpoint is not None
        if answer.rejected or (answer.match and answer.confidence < self.min_confidence):
            self._failures += 1
            self._reframe += 1
            self._retry_at = self.robot.now() + self.retry_delay_s
            why = answer.rejected or f"low confidence {answer.confidence:.2f}"
            self.feedback_message = f"unusable answer ({why}), attempt {self._failures}/{self.max_attempts}"
            return py_trees.common.Status.FAILURE if self._failures >= self.max_attempts else None
        self._failures = 0
        self.ledger.add(about[0], about[2], Opinion(answer.match, answer.confidence, answer.reason, viewpoint))
        opinions = self.ledger.opinions(about[0], about[2])
        decided = self._conclude(about, opinions)
        if decided is not None:
            return decided
        yes, no = OpinionLedger.tally(opinions)
        self.feedback_message = f"VLM: {'yes' if answer.match else 'no'}; {yes} yes / {no} no so far, undecided"
        return py_trees.common.Status.FAILURE

    def update(self) -> py_trees.common.Status:
        if self._pending is None:
            return self._ask()
        answer = self._pending.poll()
        if answer is None:
            return py_trees.common.Status.RUNNING
        self._pending = None
        decided = self._count(answer)
        return py_trees.common.Status.RUNNING if decided is None else decided

    def terminate(self, new_status: py_trees.common.Status) -> None:
        if self._pending is not None:
            self._pending.cancel()
        self._pending = None


class OpinionNeeded(py_trees.behaviour.Behaviour):
    """Whether the target is still undecided, and whether a question from here would help.

    Blackboard:
        reads ``/target_track`` (or ``/vlm_sighting``).

    Parameters:
        robot: the robot (its current frame and camera pose).
        ledger: the mission's opinions.
        votes: as the deciding :class:`VerifyTarget`'s.
        votes_to_reject: as the deciding :class:`VerifyTarget`'s.
        here: True: SUCCESS when undecided and the current viewpoint is new (ask now);
            False: SUCCESS when undecided and an opinion already came from here (go
            elsewhere first).
        source: ``"track"`` or ``"sighting"``, as :class:`VerifyTarget`'s.

    Returns:
        SUCCESS or FAILURE as above; FAILURE without a subject in the current frame.
    """

    def __init__(self, robot: Robot, ledger: OpinionLedger, votes: int = 1, votes_to_reject: int = 2,
                 here: bool = True, source: str = "track", name: str = "") -> None:
        super().__init__(name=name or ("OpinionNeededHere?" if here else "NeedsAnotherViewpoint?"))
        self.robot = robot
        self.ledger = ledger
        self.votes, self.votes_to_reject = votes, votes_to_reject
        self.here = here
        self.source = source
        self.blackboard = self.attach_blackboard_client(name=self.name)
        keys.register(self.blackboard, keys.TARGET_TRACK)
        keys.register(self.blackboard, keys.VLM_SIGHTING)

    def update(self) -> py_trees.common.Status:
        subject, why = current_subject(self.blackboard, self.robot.observe(), self.source)
        if subject is None:
            self.feedback_message = why
            return py_trees.common.Status.FAILURE
        _, about, viewpoint = subject
        opinions = self.ledger.opinions(about[0], about[2])
        yes, no = OpinionLedger.tally(opinions)
        if decide(yes, no, self.votes, self.votes_to_reject) is not None:
            self.feedback_message = f"decided ({yes} yes / {no} no)"
            return py_trees.common.Status.FAILURE
        new = self.ledger.is_new(opinions, viewpoint)
        self.feedback_message = f"{yes} yes / {no} no; {'new' if new else 'used'} viewpoint"
        return py_trees.common.Status.SUCCESS if new == self.here else py_trees.common.Status.FAILURE


class TargetVerified(py_trees.behaviour.Behaviour):
    """SUCCESS when the tracked target was already confirmed by the VLM.

    Blackboard:
        reads ``/target_track``, ``/verdict``, ``/verified_points``.

    Parameters:
        radius_m: a track within this of a verified point counts as verified.
    """

    def __init__(self, radius_m: float = 0.5, name: str = "TargetVerified?") -> None:
        super().__init__(name=name)
        self.radius_m = radius_m
        self.blackboard = self.attach_blackboard_client(name=name)
        for key in (keys.TARGET_TRACK, keys.VERDICT, keys.VERIFIED_POINTS):
            keys.register(self.blackboard, key)

    def update(self) -> py_trees.common.Status:
        track: Optional[TargetTrack] = keys.read(self.blackboard, keys.TARGET_TRACK)
        if track is None:
            return py_trees.common.Status.FAILURE
        verdict: Optional[Verdict] = keys.read(self.blackboard, keys.VERDICT)
        if verdict is not None and verdict.match and verdict.track_id == track.track_id:
            return py_trees.common.Status.SUCCESS
        if near_any(track.world_point, keys.read(self.blackboard, keys.VERIFIED_POINTS, ()), self.radius_m):
            return py_trees.common.Status.SUCCESS
        return py_trees.common.Status.FAILURE


class TargetLargeEnough(py_trees.behaviour.Behaviour):
    """SUCCESS when the tracked box is big enough for a VLM to judge (a far target is not).

    Once a track has been large enough it stays so (per track id): a box jittering around
    the threshold must not start and cancel VLM requests over and over.

    Blackboard:
        reads ``/target_track``.

    Parameters:
        min_side_px: the box's shorter side must be at least this.
    """

    def __init__(self, min_side_px: float = 20.0, name: str = "TargetLargeEnough?") -> None:
        super().__init__(name=name)
        if not (math.isfinite(min_side_px) and min_side_px > 0):
            raise ValueError(f"min_side_px must be > 0, got {min_side_px!r}")
        self.min_side_px = min_side_px
        self._latched: set[int] = set()
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.TARGET_TRACK)

    def update(self) -> py_trees.common.Status:
        track: Optional[TargetTrack] = keys.read(self.blackboard, keys.TARGET_TRACK)
        if track is None:
            return py_trees.common.Status.FAILURE
        if track.track_id in self._latched or min(track.box.width, track.box.height) >= self.min_side_px:
            self._latched.add(track.track_id)
            return py_trees.common.Status.SUCCESS
        return py_trees.common.Status.FAILURE

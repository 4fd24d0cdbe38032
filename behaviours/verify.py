"""VerifyTarget: ask the VLM whether the tracked target is what the user described.

Why: YOLO says "a sports ball"; the user asked for "the red ball". The VLM is slow and not
always right, so this leaf asks without blocking (submit, RUNNING, poll; requests are
cancelled in ``terminate()``), asks for several agreeing votes (sent at once, so they cost
one latency, not several), and records the outcome
on the blackboard: a rejected candidate's world point goes on ``/rejected_points`` so the
mission never selects it again; a confirmed one goes on ``/verified_points``.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np
import py_trees

from behaviours import keys
from behaviours.robot import Robot
from behaviours.select_target import near_any
from perception.types import TargetTrack, Verdict
from perception.vlm import PendingAnswer, Vlm


class VerifyTarget(py_trees.behaviour.Behaviour):
    """Verifies the tracked target's crop with the VLM.

    Blackboard:
        reads ``/target_track`` (or ``/vlm_sighting``); writes ``/verdict``, ``/verified_points``,
        ``/rejected_points``.

    Parameters:
        robot: the robot (its current frame is cropped).
        vlm: the VLM client.
        description: what the target must be ("red ball").
        min_confidence: a "yes" below this counts as inconclusive and is asked again.
        votes: agreeing "yes" answers that confirm: with ``votes=2`` (and the default
            ``votes_to_reject``) the VLM is asked until two say yes or two say no, best of
            three, so one wrong answer decides nothing.
        votes_to_reject: agreeing "no" answers that reject (default: ``votes``). A rejection
            lasts the whole mission, so it may ask for more agreement than a confirmation.
        max_attempts: unusable answers (rejected, timed out, VLM down) before giving up.
        retry_delay_s: robot seconds to wait after an unusable answer before asking again
            (a VLM server that is down is not hammered).
        source: ``"track"`` verifies ``/target_track``'s box; ``"sighting"`` verifies
            ``/vlm_sighting``'s box, once the camera stands where that frame was taken
            (for missions without a detector).

    Returns:
        RUNNING while waiting; SUCCESS once confirmed; FAILURE when the VLM says no
        ``votes_to_reject`` times (the candidate is rejected for the rest of the mission), when there is no target, or after
        ``max_attempts`` unusable answers (nothing is concluded then).
    """

    def __init__(self, robot: Robot, vlm: Vlm, description: str, min_confidence: float = 0.6, votes: int = 1,
                 max_attempts: int = 3, source: str = "track", retry_delay_s: float = 2.0,
                 votes_to_reject: Optional[int] = None, name: str = "VerifyTarget") -> None:
        super().__init__(name=name)
        if not description.strip():
            raise ValueError("VerifyTarget needs a non-empty description")
        if not 0.0 <= min_confidence <= 1.0:
            raise ValueError(f"min_confidence must be in [0, 1], got {min_confidence!r}")
        votes_to_reject = votes if votes_to_reject is None else votes_to_reject
        if votes < 1 or max_attempts < 1 or votes_to_reject < 1:
            raise ValueError("votes, votes_to_reject and max_attempts must be >= 1")
        self.votes_to_reject = votes_to_reject
        if source not in ("track", "sighting"):
            raise ValueError(f"source must be 'track' or 'sighting', got {source!r}")
        self.source = source
        self.retry_delay_s = retry_delay_s
        self._retry_at = -math.inf
        self.robot = robot
        self.vlm = vlm
        self.description = description
        self.min_confidence = min_confidence
        self.votes = votes
        self.max_attempts = max_attempts
        self._pending: list[PendingAnswer] = []
        self._asked_about: Optional[tuple[int, float, Optional[tuple[float, float, float]]]] = None
        self._yes = 0
        self._no = 0
        self._failures = 0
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
        self._pending = []
        self._yes = 0
        self._no = 0
        self._failures = 0

    def _record(self, about: tuple[int, float, Optional[tuple[float, float, float]]], match: bool,
                confidence: float, reason: str) -> None:
        track_id, stamp, world_point = about
        verdict = Verdict(match=match, confidence=confidence, reason=reason, track_id=track_id, stamp=stamp,
                          world_point=world_point)
        self.blackboard.set(keys.VERDICT.name, verdict, overwrite=True)
        if world_point is not None:
            key = keys.VERIFIED_POINTS if match else keys.REJECTED_POINTS
            self.blackboard.set(key.name, tuple(keys.read(self.blackboard, key, ())) + (world_point,), overwrite=True)

    def _subject(self, observation) -> tuple[Optional[object], str]:
        """The box to crop in the current frame and what it is about, or a reason to wait/fail."""
        if self.source == "track":
            track: Optional[TargetTrack] = keys.read(self.blackboard, keys.TARGET_TRACK)
            if track is None:
                return None, "no target to verify"
            if track.stamp != observation.stamp:
                return None, "waiting for a fresh frame of the target"
            return (track.box, (track.track_id, track.stamp, track.world_point)), ""
        sighting = keys.read(self.blackboard, keys.VLM_SIGHTING)
        if sighting is None:
            return None, "no sighting to verify"
        moved = sighting.camera_pose is None or (
            float(np.linalg.norm(sighting.camera_pose.position - observation.camera_pose.position)) > 0.02
            or float(np.abs(sighting.camera_pose.rotation - observation.camera_pose.rotation).max()) > 0.02)
        if moved:
            return None, "waiting for a sighting from where the robot stands"
        return (sighting.box, (0, sighting.stamp, sighting.world_point)), ""

    def _wave_size(self) -> int:
        """How many questions to send at once: the first wave asks for the ``votes`` that
        confirm (they run concurrently on the server, one latency for all); later waves,
        needed only when answers disagree or reject, ask one at a time."""
        if self._yes == 0 and self._no == 0:
            return self.votes
        return 1

    def _ask(self) -> py_trees.common.Status:
        if self.robot.now() < self._retry_at:
            self.feedback_message = f"VLM answer unusable; asking again at t={self._retry_at:.1f}s"
            return py_trees.common.Status.RUNNING
        observation = self.robot.observe()
        subject, why = self._subject(observation)
        if subject is None:
            self.feedback_message = why
            return py_trees.common.Status.FAILURE if why.startswith("no ") else py_trees.common.Status.RUNNING
        box, self._asked_about = subject
        self._pending = [self.vlm.verify(observation.rgb, box, self.description) for _ in range(self._wave_size())]
        self.feedback_message = f"asked ({len(self._pending)}x): is it {self.description}?"
        return py_trees.common.Status.RUNNING

    def _count(self, answer) -> Optional[py_trees.common.Status]:
        """Folds one answer in; returns the leaf's final status once the votes decide."""
        asked = self._asked_about
        assert asked is not None
        if answer.rejected or (answer.match and answer.confidence < self.min_confidence):
            self._failures += 1
            self._retry_at = self.robot.now() + self.retry_delay_s
            why = answer.rejected or f"low confidence {answer.confidence:.2f}"
            self.feedback_message = f"unusable answer ({why}), attempt {self._failures}/{self.max_attempts}"
            return py_trees.common.Status.FAILURE if self._failures >= self.max_attempts else None
        if answer.match:
            self._yes += 1
            if self._yes >= self.votes:
                self._record(asked, True, answer.confidence, answer.reason)
                self.feedback_message = f"VLM: yes, {answer.confidence:.2f} ({answer.reason})"
                return py_trees.common.Status.SUCCESS
        else:
            self._no += 1
            if self._no >= self.votes_to_reject:
                self._record(asked, False, answer.confidence, answer.reason)
                self.feedback_message = f"VLM: no ({answer.reason})"
                return py_trees.common.Status.FAILURE
        self.feedback_message = f"VLM: {self._yes} yes / {self._no} no so far"
        return None

    def update(self) -> py_trees.common.Status:
        if not self._pending:
            return self._ask()
        still_waiting = []
        for pending in self._pending:
            answer = pending.poll()
            if answer is None:
                still_waiting.append(pending)
                continue
            decided = self._count(answer)
            if decided is not None:
                for other in self._pending:
                    other.cancel()
                self._pending = []
                return decided
        self._pending = still_waiting
        return py_trees.common.Status.RUNNING

    def terminate(self, new_status: py_trees.common.Status) -> None:
        for pending in self._pending:
            pending.cancel()
        self._pending = []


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

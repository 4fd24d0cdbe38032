"""VerifyTarget: ask the VLM whether the target is what the user described.

Why: YOLO says "a sports ball"; the user asked for "the red ball". The VLM is slow and not
always right, and consistently so about one view, so each answer becomes one opinion in the
mission's :class:`perception.vlm.opinions.OpinionLedger`, filed with the viewpoint it came from;
a decision needs agreeing opinions from distinct viewpoints. What an answer counts as (yes,
no, unusable) is ``perception.verdict``'s typed judgement, of the answer as the client hands
it back: a "yes" already weighed against the open question asked beside it
(``perception.vlm.evidence``: what the model names on the crop must agree with the query),
so no yes/no alone ever becomes an opinion for the target.

The leaf asks without blocking (submit, RUNNING, poll; cancelled in ``terminate()``). An
unusable answer (unparseable, low confidence, timed out) is asked again on a differently
framed crop: the same crop would get the same unusable answer. A rejected candidate's world
point goes on ``/rejected_points`` so the mission never selects it again; a confirmed one
goes on ``/verified_points``.
"""

from __future__ import annotations

import math
from typing import Optional

import py_trees

from behaviours import keys
from perception.geometry import near_any
from perception.params import require_count, require_fraction
from perception.types import Box, NamedSighting, Verdict
from perception.verdict import Judgement, judge_verify_answer
from perception.vlm.client import Vlm
from perception.vlm.opinions import Opinion, OpinionLedger, Viewpoint
from perception.vlm.pending import PendingAnswer
from perception.vlm.subject import SOURCES, Absence, NoSubject, current_subject
from robot_api.robot import Robot


class VerifyTarget(py_trees.behaviour.Behaviour):
    """Verifies the tracked target's crop with the VLM, one opinion per viewpoint.

    Blackboard:
        reads ``/target_track`` (or ``/vlm_sighting``); writes ``/verdict``, ``/verified_points``,
        ``/rejected_points``, and ``/vlm_named`` (what the model named each candidate it was
        asked about, whatever its verdict: the words a memory keeps).

    Parameters:
        robot: the robot (its current frame is cropped).
        vlm: the VLM client.
        query: what the target must be ("red ball").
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

    def __init__(self, robot: Robot, vlm: Vlm, query: str, min_confidence: float = 0.6, votes: int = 1,
                 max_attempts: int = 3, source: str = "track", retry_delay_s: float = 2.0,
                 votes_to_reject: int = 2, ledger: Optional[OpinionLedger] = None,
                 confirms: Optional[bool] = None, name: str = "VerifyTarget") -> None:
        super().__init__(name=name)
        if not query.strip():
            raise ValueError("VerifyTarget needs a non-empty query")
        require_fraction("min_confidence", min_confidence, name)
        for label, count in (("votes", votes), ("votes_to_reject", votes_to_reject), ("max_attempts", max_attempts)):
            require_count(label, count, 1, name)
        if source not in SOURCES:
            raise ValueError(f"source must be 'track' or 'sighting', got {source!r}")
        self.votes_to_reject = votes_to_reject
        self.confirms = votes >= 2 if confirms is None else confirms
        self.source = source
        self.retry_delay_s = retry_delay_s
        self._retry_at = -math.inf
        self.robot = robot
        self.vlm = vlm
        self.query = query
        self.min_confidence = min_confidence
        self.votes = votes
        self.max_attempts = max_attempts
        self.ledger = ledger if ledger is not None else OpinionLedger()
        self._pending: Optional[PendingAnswer] = None
        self._asked_about: Optional[tuple] = None
        self._viewpoint: Optional[Viewpoint] = None
        self._failures = 0
        self._reframe = 0  # kept across entries: each unusable answer is followed by a new framing
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.TARGET_TRACK)
        keys.register(self.blackboard, keys.VLM_SIGHTING)
        for key in (keys.VERDICT, keys.VERIFIED_POINTS, keys.REJECTED_POINTS, keys.VLM_NAMED):
            keys.register(self.blackboard, key, write=True)

    def setup(self, **kwargs) -> None:
        for key, value in ((keys.VERDICT, None), (keys.VERIFIED_POINTS, ()), (keys.REJECTED_POINTS, ()),
                           (keys.VLM_NAMED, ())):
            if not self.blackboard.exists(key.name):
                self.blackboard.set(key.name, value, overwrite=True)

    def new_run(self) -> None:
        self._reframe = 0  # a new run of the pattern asks in the first framing again

    def initialise(self) -> None:
        # A run starts afresh: no question in flight, no unusable answers counted, and no pause
        # left over from the last run's unusable answer. The re-framing counter is kept on
        # purpose: the next crop must differ from the one that got an unusable answer.
        self._pending = None
        self._failures = 0
        self._retry_at = -math.inf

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
        verdict = self.ledger.verdict(about[0], about[2], self.votes, self.votes_to_reject) if opinions else None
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
        track, sighting = keys.read(self.blackboard, keys.TARGET_TRACK), keys.read(self.blackboard, keys.VLM_SIGHTING)
        subject = current_subject(track, sighting, observation, self.source)
        if isinstance(subject, NoSubject):
            self.feedback_message = subject.note
            return (py_trees.common.Status.FAILURE if subject.absence is Absence.NONE
                    else py_trees.common.Status.RUNNING)
        box, about, viewpoint = subject.box, subject.about, subject.viewpoint
        opinions = self.ledger.opinions(about[0], about[2])
        decided = self._conclude(about, opinions)
        if decided is not None:
            return decided
        if not self._is_new_view(opinions, viewpoint):
            yes, no = OpinionLedger.tally(opinions)
            self.feedback_message = f"undecided ({yes} yes / {no} no); needs another viewpoint"
            return py_trees.common.Status.FAILURE
        self._asked_about, self._viewpoint = about, viewpoint
        height, width = observation.rgb.shape[:2]
        self._pending = self.vlm.verify(observation.rgb, self._crop(box, width, height), self.query)
        self.feedback_message = f"asked: is it {self.query}?"
        return py_trees.common.Status.RUNNING

    def _is_new_view(self, opinions: list[Opinion], viewpoint: Viewpoint) -> bool:
        """Whether an opinion from ``viewpoint`` would be a new one (distinct from every earlier's)."""
        return self.ledger.is_new(opinions, viewpoint)

    def _count(self, answer) -> Optional[py_trees.common.Status]:
        """Folds one answer in; returns the leaf's final status once the opinions decide."""
        about, viewpoint = self._asked_about, self._viewpoint
        assert about is not None and viewpoint is not None
        self._note_named(answer, about, viewpoint)
        verdict = judge_verify_answer(answer, self.min_confidence)
        if verdict.judgement is Judgement.UNUSABLE:
            self._failures += 1
            self._reframe += 1
            self._retry_at = self.robot.now() + self.retry_delay_s
            self.feedback_message = (f"unusable answer ({verdict.reason}), "
                                     f"attempt {self._failures}/{self.max_attempts}")
            return py_trees.common.Status.FAILURE if self._failures >= self.max_attempts else None
        self._failures = 0
        if not self.ledger.is_new(self.ledger.opinions(about[0], about[2]), viewpoint):
            # Another leaf's answer from this viewpoint came in while this one was out (a question
            # asked on the way in, and one asked standing): one viewpoint, one opinion.
            self.feedback_message = "an opinion from this viewpoint came in meanwhile; this answer is not counted"
            return self._conclude(about, self.ledger.opinions(about[0], about[2])) or py_trees.common.Status.FAILURE
        self.ledger.add(about[0], about[2], Opinion(verdict.match, verdict.confidence, verdict.reason, viewpoint))
        opinions = self.ledger.opinions(about[0], about[2])
        decided = self._conclude(about, opinions)
        if decided is not None:
            return decided
        yes, no = OpinionLedger.tally(opinions)
        self.feedback_message = f"VLM: {verdict.judgement.value}; {yes} yes / {no} no so far, undecided"
        return py_trees.common.Status.FAILURE

    def _note_named(self, answer, about: tuple, viewpoint: Viewpoint) -> None:
        """Keeps what the model named the candidate (``/vlm_named``), whatever its verdict."""
        named = getattr(answer, "named", "")
        _, stamp, world_point = about
        if not named or world_point is None:
            return
        sighting = NamedSighting(named, tuple(float(v) for v in world_point), float(stamp),
                                 float(max(0.0, min(1.0, answer.confidence))),
                                 viewpoint=(float(viewpoint.x), float(viewpoint.y)))
        self.blackboard.set(keys.VLM_NAMED.name, tuple(keys.read(self.blackboard, keys.VLM_NAMED, ())) + (sighting,),
                            overwrite=True)

    def update(self) -> py_trees.common.Status:
        if self._pending is None:
            return self._ask()
        answer = self._pending.poll()
        if answer is None:
            return self._decided_meanwhile()
        self._pending = None
        decided = self._count(answer)
        return py_trees.common.Status.RUNNING if decided is None else decided

    def _decided_meanwhile(self) -> py_trees.common.Status:
        """RUNNING while this leaf's question is out, unless answers another leaf asked (on the
        way in, beside this one) decided the candidate meanwhile: then this answer is not waited for."""
        about = self._asked_about
        if about is None:
            return py_trees.common.Status.RUNNING
        decided = self._conclude(about, self.ledger.opinions(about[0], about[2]))
        if decided is None:
            return py_trees.common.Status.RUNNING
        self._pending.cancel()
        self._pending = None
        return decided

    def terminate(self, new_status: py_trees.common.Status) -> None:
        if self._pending is not None:
            self._pending.cancel()
        self._pending = None

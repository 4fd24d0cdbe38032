"""AskAhead: at a remembered place, ask the VLM about the candidate without stopping for it.

Why: on the way in, the sequential approach stops and asks the VLM about a candidate before
driving to it (``trees.verify.check_candidate``), so that a distractor costs no drive. In a
memory-first mission's local search the candidate is where memory saw the object: driving
on while the questions are out is a good bet, and the stops (a VLM latency each, seconds)
are saved. The evidence is not: this leaf records each opinion in the shared ledger as the
stop-and-ask would, and asks again from each new viewpoint until the opinions decide at the
close-up check's votes (one wrong "no" is outvoted later, two from distinct viewpoints
reject it). It does not wait for one answer before asking from the next viewpoint: a
straight drive in reaches a distinct viewpoint (the range shrunk by a third) in well under a
VLM latency, so with two questions out the opinions a success needs are in about when the
robot arrives, instead of one latency after the close-up check asks. The close-up check
still runs and concludes on the ledger, so the votes a success needs, the bar an answer must
pass and the rules for distinct viewpoints are the same. The candidate check lets the
approach to that candidate go on meanwhile (``AskedAhead?``).

It runs beside perception, kept running, so its pending questions survive the ticks in
which the approach subtree around the candidate check is re-entered.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import py_trees

from behaviours import keys
from behaviours.verify import VerifyTarget
from perception.params import require_count, require_positive_finite
from perception.types import TargetTrack
from perception.vlm.client import Vlm
from perception.vlm.opinions import Opinion, OpinionLedger, Viewpoint, distinct_viewpoints
from perception.vlm.pending import PendingAnswer
from robot_api.robot import Robot

#: Planar metres from the candidate within which :class:`AskAhead` asks no more (see its
#: ``min_range_m``); ``behaviours.asked_ahead`` stops and asks there if no opinion came.
ASK_AHEAD_MIN_RANGE_M = 1.5

#: Questions :class:`AskAhead` keeps out at once, each from its own viewpoint: the two opinions
#: a success needs, asked on the way in (each is a verify request and its open question).
MAX_OUT = 2


@dataclass
class _Question:
    """One question out: its answer to come, what it is about and where it was asked from."""

    pending: PendingAnswer
    about: tuple
    viewpoint: Viewpoint


class AskAhead(VerifyTarget):
    """Asks the VLM about the target track at the recalled place while the robot drives on.

    Blackboard:
        reads ``/local_search`` and ``/target_track``; writes what :class:`VerifyTarget` writes, and
        ``/asking_ahead`` (the track id its latest question out is about).

    Parameters:
        robot: the robot (its current frame is cropped).
        vlm: the VLM client.
        query: the user's words.
        ledger: the opinions shared with the mission's other verify leaves.
        votes: the close-up check's votes: it asks until the opinions decide at these.
        min_confidence: answers below this confidence are not opinions (the close-up check's
            bar: these opinions may decide without a close-up one).
        min_side_px: the box's shorter side before asking (a handful of pixels is a guess).
        min_range_m: planar metres from the candidate within which it asks no more: there the
            close-up check and its step back for another view ask, standing (the stop
            distance, 0.65 m, plus a step back of 0.4 m, with room to spare), and a question
            asked ahead beside theirs would be a second opinion from one place.
        max_out: questions out at once, each from a viewpoint distinct from every other's.

    Returns:
        RUNNING always (a watcher beside perception); it asks only during a local search, about
        a track within the local radius of the remembered place and at least ``min_range_m``
        away, once per viewpoint, until the opinions decide at ``votes``.
    """

    def __init__(self, robot: Robot, vlm: Vlm, query: str, ledger: OpinionLedger, votes: int = 2,
                 min_confidence: float = 0.7, min_side_px: float = 20.0, min_range_m: float = ASK_AHEAD_MIN_RANGE_M,
                 votes_to_reject: int = 2, max_out: int = MAX_OUT, name: str = "AskAhead") -> None:
        super().__init__(robot, vlm, query, min_confidence=min_confidence, votes=votes, votes_to_reject=votes_to_reject,
                         ledger=ledger, confirms=False, name=name)
        require_positive_finite("min_range_m", min_range_m, "AskAhead")
        require_count("max_out", max_out, 1, "AskAhead")
        self.min_side_px = min_side_px
        self.min_range_m = min_range_m
        self.max_out = max_out
        self._out: list[_Question] = []
        keys.register(self.blackboard, keys.LOCAL_SEARCH)
        keys.register(self.blackboard, keys.ASKING_AHEAD, write=True)

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        self.blackboard.set(keys.ASKING_AHEAD.name, None, overwrite=True)

    def _worth_asking(self) -> bool:
        track: Optional[TargetTrack] = keys.read(self.blackboard, keys.TARGET_TRACK)
        local = keys.read(self.blackboard, keys.LOCAL_SEARCH)
        if local is None or track is None or min(track.box.width, track.box.height) < self.min_side_px:
            return False
        # Only the candidate at the remembered place is a good bet; one elsewhere is asked about standing.
        if not local.holds(track.world_point):
            return False
        # Close up, the close-up check asks (and, undecided, steps back and asks): not this leaf.
        if self.robot.pose().distance_to(track.world_point[0], track.world_point[1]) < self.min_range_m:
            return False
        # Decided (confirmed, or rejected): nothing left to ask ahead, nothing to record again.
        return self.ledger.verdict(track.track_id, track.world_point, self.votes, self.votes_to_reject) is None

    def _is_new_view(self, opinions: list[Opinion], viewpoint: Viewpoint) -> bool:
        # Distinct from the views of the questions still out too: one viewpoint, one opinion.
        return super()._is_new_view(opinions, viewpoint) and all(
            distinct_viewpoints(viewpoint, out.viewpoint, self.ledger.min_move_fraction, self.ledger.min_size_ratio)
            for out in self._out)

    def _take_answers(self) -> bool:
        """Folds in the answers that came; whether any did."""
        came = False
        for out in list(self._out):
            answer = out.pending.poll()
            if answer is None:
                continue
            self._out.remove(out)
            self._asked_about, self._viewpoint = out.about, out.viewpoint
            self._count(answer)
            came = True
        return came

    def update(self) -> py_trees.common.Status:
        answered = self._take_answers()  # then the feedback says what the answer counted as
        note = self.feedback_message
        if len(self._out) < self.max_out and self._worth_asking():
            self._ask()  # asks if this viewpoint is new; its status is the candidate check's business
            if self._pending is not None:
                self._out.append(_Question(self._pending, self._asked_about, self._viewpoint))
                self._pending = None
            elif answered:
                self.feedback_message = note
            elif self._out:
                self.feedback_message = f"{len(self._out)} out; the next question waits for a new viewpoint"
        elif not self._out and not answered:
            self.feedback_message = "nothing to ask ahead"
        out = self._out[-1].about[0] if self._out else None
        if keys.read(self.blackboard, keys.ASKING_AHEAD) != out:
            self.blackboard.set(keys.ASKING_AHEAD.name, out, overwrite=True)
        return py_trees.common.Status.RUNNING

    def terminate(self, new_status: py_trees.common.Status) -> None:
        super().terminate(new_status)
        for out in self._out:
            out.pending.cancel()
        self._out = []
        self.blackboard.set(keys.ASKING_AHEAD.name, None, overwrite=True)

"""AskAhead: at a remembered place, ask the VLM about the candidate without stopping for it.

Why: on the way in, the sequential approach stops and asks the VLM about a candidate before
driving to it (``trees.verify.check_candidate``), so that a distractor costs no drive. In a
memory-first mission's local search the candidate is where memory saw the object: driving
on while the question is out is a good bet, and the stop (a VLM latency, seconds) is saved.
The evidence is not: this leaf records each opinion in the shared ledger as the stop-and-ask
would, and asks again from each new viewpoint while the candidate does not lean "yes" (one
wrong "no" is outvoted later, two from distinct viewpoints reject it); the close-up check
still asks, and the votes a success needs are the same. The candidate check lets the
approach to that candidate go on meanwhile (``AtRecalledPlace?``).

It runs beside perception, kept running, so its pending question survives the ticks in
which the approach subtree around the candidate check is re-entered.
"""

from __future__ import annotations

from typing import Optional

import py_trees

from behaviours import keys
from behaviours.verify import VerifyTarget
from perception.params import require_positive_finite
from perception.types import TargetTrack
from perception.vlm.client import Vlm
from perception.vlm.opinions import OpinionLedger
from robot_api.robot import Robot

#: Planar metres from the candidate within which :class:`AskAhead` asks no more (see its
#: ``min_range_m``); ``behaviours.asked_ahead`` stops and asks there if no opinion came.
ASK_AHEAD_MIN_RANGE_M = 1.5


class AskAhead(VerifyTarget):
    """Asks the VLM about the target track at the recalled place while the robot drives on.

    Blackboard:
        reads ``/local_search`` and ``/target_track``; writes what :class:`VerifyTarget` writes, and
        ``/asking_ahead`` (the track id its question is out about).

    Parameters:
        robot: the robot (its current frame is cropped).
        vlm: the VLM client.
        query: the user's words.
        ledger: the opinions shared with the mission's other verify leaves.
        min_confidence: answers below this confidence are not opinions.
        min_side_px: the box's shorter side before asking (a handful of pixels is a guess).
        min_range_m: planar metres from the candidate within which it asks no more: there the
            close-up check and its step back for another view ask, standing (the stop
            distance, 0.65 m, plus a step back of 0.4 m, with room to spare), and a question
            asked ahead beside theirs would be a second opinion from one place.

    Returns:
        RUNNING always (a watcher beside perception); it asks only during a local search, about
        a track within the local radius of the remembered place and at least ``min_range_m``
        away, once per viewpoint, until the candidate leans "yes" or is rejected.
    """

    def __init__(self, robot: Robot, vlm: Vlm, query: str, ledger: OpinionLedger, min_confidence: float = 0.6,
                 min_side_px: float = 20.0, min_range_m: float = ASK_AHEAD_MIN_RANGE_M, votes_to_reject: int = 2,
                 name: str = "AskAhead") -> None:
        super().__init__(robot, vlm, query, min_confidence=min_confidence, votes=1, votes_to_reject=votes_to_reject,
                         ledger=ledger, confirms=False, name=name)
        require_positive_finite("min_range_m", min_range_m, "AskAhead")
        self.min_side_px = min_side_px
        self.min_range_m = min_range_m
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
        # Decided (it leans "yes", or is rejected): nothing left to ask ahead, nothing to record again.
        return self.ledger.verdict(track.track_id, track.world_point, self.votes, self.votes_to_reject) is None

    def update(self) -> py_trees.common.Status:
        if self._pending is None and not self._worth_asking():
            self.feedback_message = "nothing to ask ahead"
        else:
            super().update()  # asks, polls or concludes; its own status is the candidate check's business
        out = self._asked_about[0] if self._pending is not None and self._asked_about is not None else None
        if keys.read(self.blackboard, keys.ASKING_AHEAD) != out:
            self.blackboard.set(keys.ASKING_AHEAD.name, out, overwrite=True)
        return py_trees.common.Status.RUNNING

    def terminate(self, new_status: py_trees.common.Status) -> None:
        super().terminate(new_status)
        self.blackboard.set(keys.ASKING_AHEAD.name, None, overwrite=True)

"""AskAhead: at a remembered place, ask the VLM about the candidate without stopping for it.

Why: on the way in, the sequential approach stops and asks the VLM about a candidate before
driving to it (``trees.verify.check_candidate``), so that a distractor costs no drive. In a
memory-first mission's local search the candidate is where memory saw the object: driving
on while the question is out is a good bet, and the stop (a VLM latency, seconds) is saved.
The evidence is not: this leaf records the opinion in the shared ledger as the stop-and-ask
would (one "yes" lets the approach go on, the close-up check still asks), and any other
answer leaves the candidate check to stop and ask as usual.

It runs beside perception, kept running, so its pending question survives the ticks in
which the approach subtree around the candidate check is re-entered.
"""

from __future__ import annotations

from typing import Optional

import py_trees

from behaviours import keys
from behaviours.verify import VerifyTarget
from perception.geometry import near_any
from perception.types import TargetTrack
from perception.vlm.client import Vlm
from perception.vlm.opinions import OpinionLedger
from robot_api.robot import Robot


class AskAhead(VerifyTarget):
    """Asks the VLM about the target track at the recalled place while the robot drives on.

    Blackboard:
        reads ``/local_search`` and ``/target_track``; writes what :class:`VerifyTarget` writes,
        and ``/asking_ahead`` (True while a question is out: the candidate check lets the
        approach go on meanwhile).

    Parameters:
        robot: the robot (its current frame is cropped).
        vlm: the VLM client.
        query: the user's words.
        ledger: the opinions shared with the mission's other verify leaves.
        min_confidence: answers below this confidence are not opinions.
        min_side_px: the box's shorter side before asking (a handful of pixels is a guess).

    Returns:
        RUNNING always (a watcher beside perception); it asks only during a local search, about
        a track within the local radius of the remembered place, once per viewpoint, until the
        candidate leans "yes" or is rejected.
    """

    def __init__(self, robot: Robot, vlm: Vlm, query: str, ledger: OpinionLedger, min_confidence: float = 0.6,
                 min_side_px: float = 20.0, votes_to_reject: int = 2, name: str = "AskAhead") -> None:
        super().__init__(robot, vlm, query, min_confidence=min_confidence, votes=1, votes_to_reject=votes_to_reject,
                         ledger=ledger, confirms=False, name=name)
        self.min_side_px = min_side_px
        keys.register(self.blackboard, keys.LOCAL_SEARCH)
        keys.register(self.blackboard, keys.ASKING_AHEAD, write=True)

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        self.blackboard.set(keys.ASKING_AHEAD.name, False, overwrite=True)

    def _worth_asking(self) -> bool:
        track: Optional[TargetTrack] = keys.read(self.blackboard, keys.TARGET_TRACK)
        local = keys.read(self.blackboard, keys.LOCAL_SEARCH)
        if local is None or track is None or min(track.box.width, track.box.height) < self.min_side_px:
            return False
        # Only the candidate at the remembered place is a good bet; one elsewhere is asked about standing.
        if track.world_point is None or not near_any(track.world_point, [local.point], local.radius_m):
            return False
        # Decided (it leans "yes", or is rejected): nothing left to ask ahead, nothing to record again.
        return self.ledger.verdict(track.track_id, track.world_point, self.votes, self.votes_to_reject) is None

    def update(self) -> py_trees.common.Status:
        if self._pending is None and not self._worth_asking():
            self.feedback_message = "nothing to ask ahead"
        else:
            super().update()  # asks, polls or concludes; its own status is the candidate check's business
        self.blackboard.set(keys.ASKING_AHEAD.name, self._pending is not None, overwrite=True)
        return py_trees.common.Status.RUNNING

    def terminate(self, new_status: py_trees.common.Status) -> None:
        super().terminate(new_status)
        if new_status == py_trees.common.Status.INVALID:
            self.blackboard.set(keys.ASKING_AHEAD.name, False, overwrite=True)

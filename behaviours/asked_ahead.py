"""AskedAhead?: is the candidate at the recalled place being asked about on the way in?

Why: at the recalled place the candidate check lets the approach go on, because ``AskAhead``
asks its question without stopping. It asks no nearer than ``min_range_m``, and its answer
may come back unusable (a crop it could not name) or not at all before the robot is there:
then the robot would arrive with no opinion, the close-up check would give it one, and a
success would need a step back for another. A blind approach stops and asks at mid-range.
This condition keeps memory's approach no poorer in opinions: once the robot is within
``min_range_m`` of the candidate with no opinion on it and no question out about it, the
check stops and asks there, as it would for any other candidate.
"""

from __future__ import annotations

import py_trees

from behaviours import keys
from behaviours.ask_ahead import ASK_AHEAD_MIN_RANGE_M
from perception.params import require_positive_finite
from perception.vlm.opinions import OpinionLedger
from robot_api.robot import Robot


class AskedAhead(py_trees.behaviour.Behaviour):
    """SUCCESS while the candidate at the recalled place is left to ``AskAhead``.

    Blackboard:
        reads ``/local_search``, ``/target_track`` and ``/asking_ahead``.

    Parameters:
        robot: the robot (its pose).
        ledger: the pattern's opinions.
        min_range_m: planar metres from the candidate within which ``AskAhead`` asks no more.

    Returns:
        SUCCESS when a local search is on, the track lies in its area, and the robot is at
        least ``min_range_m`` from it, ``AskAhead``'s question about it is still out, or the
        ledger holds an opinion on it; FAILURE otherwise.
    """

    def __init__(self, robot: Robot, ledger: OpinionLedger, min_range_m: float = ASK_AHEAD_MIN_RANGE_M,
                 name: str = "AskedAhead?") -> None:
        super().__init__(name=name)
        self.robot = robot
        self.ledger = ledger
        self.min_range_m = require_positive_finite("min_range_m", min_range_m, name)
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.LOCAL_SEARCH)
        keys.register(self.blackboard, keys.TARGET_TRACK)
        keys.register(self.blackboard, keys.ASKING_AHEAD)

    def update(self) -> py_trees.common.Status:
        local = keys.read(self.blackboard, keys.LOCAL_SEARCH)
        track = keys.read(self.blackboard, keys.TARGET_TRACK)
        if local is None or track is None or not local.holds(track.world_point):
            self.feedback_message = "not the candidate at the recalled place"
            return py_trees.common.Status.FAILURE
        far = self.robot.pose().distance_to(track.world_point[0], track.world_point[1]) >= self.min_range_m
        asking = keys.read(self.blackboard, keys.ASKING_AHEAD) == track.track_id
        if far or asking or self.ledger.opinions(track.track_id, track.world_point):
            self.feedback_message = "asked on the way in"
            return py_trees.common.Status.SUCCESS
        self.feedback_message = "near, and no opinion yet: stop and ask"
        return py_trees.common.Status.FAILURE

"""TargetVerified: has the VLM already confirmed the tracked target?

Why a condition: a target confirmed once needs no second confirmation when the track is
picked up again; asking first keeps the VLM free.
"""

from __future__ import annotations

from typing import Optional

import py_trees

from behaviours import keys
from behaviours.select_target import near_any
from perception.types import TargetTrack, Verdict


class TargetVerified(py_trees.behaviour.Behaviour):
    """SUCCESS when the tracked target was already confirmed by the VLM.

    Blackboard:
        reads ``/target_track``, ``/verdict``, ``/verified_points``.

    Parameters:
        radius_m: a track within this of a verified point counts as verified.

    Returns:
        SUCCESS when ``/verdict`` confirmed this track or the track is near a verified point;
        FAILURE otherwise or without a track.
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

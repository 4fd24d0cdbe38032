"""TargetLargeEnough: is the tracked box big enough for a VLM to judge?

Why a condition: a VLM asked about a handful of pixels guesses; the tree waits until the
approach has brought the target close enough.
"""

from __future__ import annotations

from typing import Optional

import py_trees

from behaviours import keys
from perception.params import require_positive_finite
from perception.types import TargetTrack


class TargetLargeEnough(py_trees.behaviour.Behaviour):
    """SUCCESS when the tracked box is big enough for a VLM to judge (a far target is not).

    Once a track has been large enough it stays so (per track id): a box jittering around
    the threshold must not start and cancel VLM requests over and over.

    Blackboard:
        reads ``/target_track``.

    Parameters:
        min_side_px: the box's shorter side must be at least this.

    Returns:
        SUCCESS for a track whose box's shorter side is (or once was) at least ``min_side_px``;
        FAILURE otherwise or without a track.
    """

    def __init__(self, min_side_px: float = 20.0, name: str = "TargetLargeEnough?") -> None:
        super().__init__(name=name)
        require_positive_finite("min_side_px", min_side_px, "TargetLargeEnough")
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

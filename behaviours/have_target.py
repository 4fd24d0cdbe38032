"""HaveTarget: is a confirmed target tracked?

Why a condition: conditions are what make a tree reactive. Placed first in a sequence (or as a
selector's higher-priority child) it is re-asked every tick, so a lost target pre-empts the
approach.
"""

from __future__ import annotations

from typing import Optional

import py_trees

from behaviours import keys
from perception.params import require_count
from perception.types import TargetTrack


class HaveTarget(py_trees.behaviour.Behaviour):
    """SUCCESS while a confirmed target is tracked.

    Blackboard:
        reads ``/target_track``.

    Parameters:
        min_hits: detections a track needs before it counts (filters one-frame false positives).

    Returns:
        SUCCESS while ``/target_track`` holds a track with at least ``min_hits`` hits, else FAILURE.
    """

    def __init__(self, min_hits: int = 2, name: str = "HaveTarget?") -> None:
        super().__init__(name=name)
        self.min_hits = require_count("min_hits", min_hits, 1, "HaveTarget")
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.TARGET_TRACK)

    def update(self) -> py_trees.common.Status:
        track: Optional[TargetTrack] = keys.read(self.blackboard, keys.TARGET_TRACK)
        if track is not None and track.hits >= self.min_hits:
            self.feedback_message = f"{track.label} ({track.hits} hits)"
            return py_trees.common.Status.SUCCESS
        self.feedback_message = "no confirmed target"
        return py_trees.common.Status.FAILURE

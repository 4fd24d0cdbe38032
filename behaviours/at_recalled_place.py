"""AtRecalledPlace?: is the candidate the one where memory saw the object?

Why: in a memory-first mission's local search, the candidate near the recalled place is a
good bet, so the approach to it may cruise in (``PatternSettings.recalled_gains``) where the
approach to any other candidate keeps to the blind servo's speed. This condition picks the
servo (``trees.approach.approach``).
"""

from __future__ import annotations

import py_trees

from behaviours import keys


class AtRecalledPlace(py_trees.behaviour.Behaviour):
    """SUCCESS while a local search is on and the target track lies in its area.

    Blackboard:
        reads ``/local_search`` and ``/target_track``.

    Returns:
        SUCCESS when ``/local_search`` is set and the track's world point is within its radius
        of the recalled place; FAILURE otherwise (no local search, no track, or a track
        without a world point or elsewhere).
    """

    def __init__(self, name: str = "AtRecalledPlace?") -> None:
        super().__init__(name=name)
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.LOCAL_SEARCH)
        keys.register(self.blackboard, keys.TARGET_TRACK)

    def update(self) -> py_trees.common.Status:
        local = keys.read(self.blackboard, keys.LOCAL_SEARCH)
        track = keys.read(self.blackboard, keys.TARGET_TRACK)
        there = local is not None and track is not None and local.holds(track.world_point)
        return py_trees.common.Status.SUCCESS if there else py_trees.common.Status.FAILURE

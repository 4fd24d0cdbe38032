"""Recall and MarkStale: ask spatial memory where the object was, and forget a place it left.

Why: a memory-first mission starts with the best remembered place of what it is asked for
(``perception.memory``: a verified sighting, else the VLM's words for one, else a detector
track of its class), goes there, and looks. When it looked and the object is gone, the
sighting is marked stale so no later mission goes back for nothing; the observation stays
in the file as history.

"Gone" is decided with care: if the VLM rejected a candidate near the recalled place
(``/rejected_points``), something *is* there, it is just not what this query asks for (a
blue ball recalled for "red ball"), so the sighting is kept.
"""

from __future__ import annotations

import math
from typing import Optional

import py_trees

from behaviours import keys
from perception.memory import MemoryFileError, MemoryHit, MemoryWriteError, SpatialMemory
from robot_api.robot import Robot


class Recall(py_trees.behaviour.Behaviour):
    """Looks up the best remembered place of ``query`` (``SpatialMemory.recall``).

    A hit of any tier becomes the place to look first; only a verified one was an answer
    before, and none is one now: whatever is found there is verified by the VLM before the
    mission succeeds or remembers it.

    Blackboard:
        writes ``/memory_hit`` and ``/goal_point``.

    Parameters:
        memory: the spatial memory.
        query: the user's words ("red ball").
        label: only sightings of this detector class (None: any, and no detector-only tier).
        min_similarity: the least text similarity that counts (default: the embedder's).
        robot: its clock dates the sightings (None: ages count from the newest sighting).

    Returns:
        SUCCESS with a hit (its position becomes the goal point); FAILURE when memory holds
        nothing for the query, or cannot be read (the mission searches instead).
    """

    def __init__(self, memory: SpatialMemory, query: str, label: Optional[str] = None,
                 min_similarity: Optional[float] = None, robot: Optional[Robot] = None, name: str = "Recall") -> None:
        super().__init__(name=name)
        if not query.strip():
            raise ValueError("Recall needs a non-empty query")
        self.memory = memory
        self.query = query
        self.label = label
        self.min_similarity = min_similarity
        self.robot = robot
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.MEMORY_HIT, write=True)
        keys.register(self.blackboard, keys.GOAL_POINT, write=True)

    def setup(self, **kwargs) -> None:
        self.blackboard.set(keys.MEMORY_HIT.name, None, overwrite=True)
        self.blackboard.set(keys.GOAL_POINT.name, None, overwrite=True)

    def update(self) -> py_trees.common.Status:
        why_not = f"nothing remembered for {self.query!r}"
        try:
            now = self.robot.now() if self.robot is not None else self.memory.latest_stamp()
            hit = self.memory.recall(self.query, now, label=self.label, min_similarity=self.min_similarity)
        except MemoryFileError as error:
            hit, why_not = None, f"memory unreadable ({error}); searching instead"
        self.blackboard.set(keys.MEMORY_HIT.name, hit, overwrite=True)
        if hit is None:
            self.blackboard.set(keys.GOAL_POINT.name, None, overwrite=True)
            self.feedback_message = why_not
            return py_trees.common.Status.FAILURE
        x, y = hit.observation.xy
        self.blackboard.set(keys.GOAL_POINT.name, (x, y), overwrite=True)
        self.feedback_message = (f"{hit.observation.description!r} ({hit.observation.source}) seen at "
                                 f"({x:+.2f}, {y:+.2f}), similarity {hit.similarity:.2f}")
        return py_trees.common.Status.SUCCESS


class MarkStale(py_trees.behaviour.Behaviour):
    """Marks the recalled sighting stale: the robot looked there and the object was not found.

    Blackboard:
        reads ``/memory_hit``, ``/rejected_points`` and ``/empty_sightings``; writes
        ``/memory_marked_stale``.

    Parameters:
        memory: the spatial memory.
        robot: the robot (its clock stamps the change).
        keep_radius_m: a rejected candidate this close to the recalled place means something
            else is there: the sighting is kept.

    Returns:
        SUCCESS always (marking is bookkeeping; the mission goes on to a full search).
    """

    def __init__(self, memory: SpatialMemory, robot: Robot, keep_radius_m: float = 0.6,
                 name: str = "MarkStale") -> None:
        super().__init__(name=name)
        self.memory = memory
        self.robot = robot
        self.keep_radius_m = keep_radius_m
        self.marked: list[int] = []
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.MEMORY_HIT)
        for key in keys.JUDGED_PLACES:
            keys.register(self.blackboard, key)
        keys.register(self.blackboard, keys.MEMORY_MARKED_STALE, write=True)

    def setup(self, **kwargs) -> None:
        self.blackboard.set(keys.MEMORY_MARKED_STALE.name, (), overwrite=True)

    def update(self) -> py_trees.common.Status:
        hit: Optional[MemoryHit] = keys.read(self.blackboard, keys.MEMORY_HIT)
        if hit is None:
            self.feedback_message = "nothing recalled"
            return py_trees.common.Status.SUCCESS
        x, y = hit.observation.xy
        rejected = keys.read_judged_places(self.blackboard)
        if any(math.hypot(p[0] - x, p[1] - y) <= self.keep_radius_m for p in rejected):
            self.feedback_message = "something else is there: sighting kept"
            return py_trees.common.Status.SUCCESS
        try:
            self.memory.mark_stale(hit.observation.id, self.robot.now())
        except MemoryWriteError as error:
            self.feedback_message = f"not there, but could not mark it stale: {error}"
            return py_trees.common.Status.SUCCESS
        self.marked.append(hit.observation.id)
        self.blackboard.set(keys.MEMORY_MARKED_STALE.name, tuple(self.marked), overwrite=True)
        self.feedback_message = f"not at ({x:+.2f}, {y:+.2f}) any more: marked stale"
        return py_trees.common.Status.SUCCESS

"""Remember: after a verified success, write where the object is into spatial memory.

Why: the next mission for the same words should go straight there. Only what the VLM
confirmed is remembered as ``vlm_verified`` (verify before remember): the world point of
the latest matching verdict, stamped with the robot's clock.
"""

from __future__ import annotations

from typing import Optional

import py_trees

from behaviours import keys
from perception.memory import MemoryRecord, MemoryWriteError, SpatialMemory
from perception.types import Verdict
from robot_api.robot import Robot


class Remember(py_trees.behaviour.Behaviour):
    """Stores the verified target as an observation.

    Blackboard:
        reads ``/verdict`` and ``/verified_points``; writes ``/memory_remembered``.

    Parameters:
        memory: the spatial memory.
        robot: the robot (its clock stamps the observation).
        query: the words the object was found by.
        label: its detector class.
        frame: the frame of the world points (``"world"`` in simulation).

    Returns:
        SUCCESS once stored, or when the store refused the write (the object was found; the
        feedback says what was lost); FAILURE when nothing verified has a world point
        (nothing is written: an unverified place is never remembered as verified).
    """

    def __init__(self, memory: SpatialMemory, robot: Robot, query: str, label: str, frame: str = "world",
                 name: str = "Remember") -> None:
        super().__init__(name=name)
        self.memory = memory
        self.robot = robot
        self.query = query
        self.label = label
        self.frame = frame
        self.stored: list[MemoryRecord] = []
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.VERDICT)
        keys.register(self.blackboard, keys.VERIFIED_POINTS)
        keys.register(self.blackboard, keys.MEMORY_REMEMBERED, write=True)

    def setup(self, **kwargs) -> None:
        self.blackboard.set(keys.MEMORY_REMEMBERED.name, (), overwrite=True)

    def update(self) -> py_trees.common.Status:
        verdict: Optional[Verdict] = keys.read(self.blackboard, keys.VERDICT)
        if verdict is not None and verdict.match and verdict.world_point is not None:
            point, confidence = verdict.world_point, verdict.confidence
        else:
            verified = keys.read(self.blackboard, keys.VERIFIED_POINTS, ())
            if not verified:
                self.feedback_message = "nothing verified to remember"
                return py_trees.common.Status.FAILURE
            point, confidence = verified[-1], 0.5
        try:
            observation = self.memory.remember(self.label, self.query, point, self.robot.now(),
                                               "vlm_verified", max(0.0, min(1.0, confidence)), frame=self.frame)
        except MemoryWriteError as error:
            self.feedback_message = f"found, but not remembered: {error}"
            return py_trees.common.Status.SUCCESS
        self.stored.append(observation)
        self.blackboard.set(keys.MEMORY_REMEMBERED.name, tuple(self.stored), overwrite=True)
        self.feedback_message = f"remembered {self.query!r} at ({point[0]:+.2f}, {point[1]:+.2f})"
        return py_trees.common.Status.SUCCESS

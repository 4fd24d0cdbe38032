"""Vantage points: which place to look from next, when a scan found nothing.

Why: an object hidden behind an obstacle, or too far to detect, is found by looking from
elsewhere. The exploration rule is deliberately simple and documented:

    *Go to the nearest vantage point not yet visited.* Vantage points are given by the
    mission (``trees.missions.vantage_ring`` makes a ring of them inside the arena). A point
    counts as visited once the robot has arrived near it, or has tried for the leg's time
    limit. When none is left the search has failed.

This module keeps only the bookkeeping: :class:`NextVantage` puts the nearest unvisited point
on ``/vantage`` and :class:`VantageVisited` ticks it off. The driving in between is
``behaviours.drive_to.DriveTo`` reading ``/vantage``, like every other leg
(``trees.search.move_to_vantage`` composes the three).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import py_trees

from behaviours import keys
from perception.types import Pose2D
from robot_api.robot import Robot


@dataclass(frozen=True)
class VantageGoal:
    """The vantage point being visited: its index in the mission's list and its world point."""

    index: int
    world_point: tuple[float, float]


class VantageBook:
    """The mission's vantage points and which of them have been visited (shared by the two leaves).

    Args:
        points: ``(x, y)`` world points to look from.
    """

    def __init__(self, points: Sequence[tuple[float, float]]) -> None:
        self.points = [(float(x), float(y)) for x, y in points]
        self.visited: set[int] = set()

    @property
    def left(self) -> int:
        """How many points are not yet visited."""
        return len(self.points) - len(self.visited)

    def nearest_unvisited(self, pose: Pose2D) -> Optional[VantageGoal]:
        """The unvisited point nearest to ``pose`` (ties: the lower index), or None."""
        left = [i for i in range(len(self.points)) if i not in self.visited]
        if not left:
            return None
        index = min(left, key=lambda i: (pose.distance_to(*self.points[i]), i))
        return VantageGoal(index, self.points[index])


class NextVantage(py_trees.behaviour.Behaviour):
    """Puts the nearest unvisited vantage point on ``/vantage`` (None when none is left).

    A goal setter, like py_trees' ``SetBlackboardVariable``: the leg that follows
    (``DriveTo`` on ``/vantage``) fails without a goal, which ends the exploration.

    Blackboard:
        writes ``/vantage``.

    Parameters:
        robot: the robot (its pose picks the nearest point).
        book: the mission's vantage points, shared with :class:`VantageVisited`.

    Returns:
        SUCCESS, always.
    """

    def __init__(self, robot: Robot, book: VantageBook, name: str = "NextVantage") -> None:
        super().__init__(name=name)
        self.robot = robot
        self.book = book
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.VANTAGE, write=True)

    def setup(self, **kwargs) -> None:
        self.blackboard.set(keys.VANTAGE.name, None, overwrite=True)

    def update(self) -> py_trees.common.Status:
        goal = self.book.nearest_unvisited(self.robot.pose())
        self.blackboard.set(keys.VANTAGE.name, goal, overwrite=True)
        self.feedback_message = "no vantage point left" if goal is None else f"vantage {goal.index}"
        return py_trees.common.Status.SUCCESS


class VantageVisited(py_trees.behaviour.Behaviour):
    """Ticks ``/vantage`` off as visited and updates ``/vantages_left``.

    Blackboard:
        reads ``/vantage``; writes ``/vantages_left``.

    Parameters:
        book: the mission's vantage points, shared with :class:`NextVantage`.

    Returns:
        SUCCESS once recorded; FAILURE without a goal on ``/vantage``.
    """

    def __init__(self, book: VantageBook, name: str = "VantageVisited") -> None:
        super().__init__(name=name)
        self.book = book
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.VANTAGE)
        keys.register(self.blackboard, keys.VANTAGES_LEFT, write=True)

    def setup(self, **kwargs) -> None:
        self.blackboard.set(keys.VANTAGES_LEFT.name, self.book.left, overwrite=True)

    def update(self) -> py_trees.common.Status:
        goal: Optional[VantageGoal] = keys.read(self.blackboard, keys.VANTAGE)
        if goal is None:
            self.feedback_message = "no vantage point to tick off"
            return py_trees.common.Status.FAILURE
        self.book.visited.add(goal.index)
        self.blackboard.set(keys.VANTAGES_LEFT.name, self.book.left, overwrite=True)
        self.feedback_message = f"visited vantage {goal.index}"
        return py_trees.common.Status.SUCCESS

"""ChooseNextView: the next place to look from, chosen on what the robot has seen so far.

Why: the search's "where next?" must come from the robot's own frames, not from a list made
for an arena only a simulator knows. This leaf asks the explorer for the reachable pose that
would show the most unseen floor per robot second (``perception.exploration.next_view``),
and ends the search when there is none: every reachable place has been seen.
"""

from __future__ import annotations

import py_trees

from behaviours import keys
from perception.exploration.explorer import SEARCHED_EVERYTHING, Explorer
from robot_api.robot import Robot


class ChooseNextView(py_trees.behaviour.Behaviour):
    """Puts the next view on ``/next_view``; FAILURE once everything reachable has been seen.

    A goal setter like ``NextVantage``: the leg that follows (``FollowPath`` on
    ``/next_view``) drives there. The robot's pose now counts as a view looked from (the
    scan before this leaf turned there).

    Blackboard:
        writes ``/next_view``, ``/exploration``.

    Parameters:
        robot: the robot (its pose).
        explorer: the mission's exploration state (shared with ``MapSeen`` and ``FollowPath``).

    Returns:
        SUCCESS with a view on ``/next_view``; FAILURE with "searched everything" when no
        reachable pose would show anything unseen.
    """

    def __init__(self, robot: Robot, explorer: Explorer, name: str = "ChooseNextView") -> None:
        super().__init__(name=name)
        self.robot = robot
        self.explorer = explorer
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.NEXT_VIEW, write=True)
        keys.register(self.blackboard, keys.EXPLORATION, write=True)

    def setup(self, **kwargs) -> None:
        self.blackboard.set(keys.NEXT_VIEW.name, None, overwrite=True)
        self.blackboard.set(keys.EXPLORATION.name, None, overwrite=True)

    def update(self) -> py_trees.common.Status:
        pose = self.robot.pose()
        goal = self.explorer.next_view((pose.x, pose.y))
        self.blackboard.set(keys.NEXT_VIEW.name, goal, overwrite=True)
        self.blackboard.set(keys.EXPLORATION.name, self.explorer.report(), overwrite=True)
        if goal is None:
            self.feedback_message = SEARCHED_EVERYTHING
            return py_trees.common.Status.FAILURE
        self.feedback_message = (f"view ({goal.world_point[0]:.1f}, {goal.world_point[1]:.1f}): "
                                 f"{goal.gain_m2:.1f} m2 unseen, {goal.path_m:.1f} m away")
        return py_trees.common.Status.SUCCESS

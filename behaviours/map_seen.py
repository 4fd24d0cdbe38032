"""MapSeen: put each new camera frame on the seen map, at a fixed rate of robot-clock time.

Why a perception leaf: what the robot has seen must be known whatever it is doing — scanning,
driving to a view, servoing on a candidate that turns out wrong — so the map is kept beside
the detector, every tick, not by the search's own leaves (which stop when a target is
tracked). The map is a blackboard fact: a picture, the movie and a recording draw it.
"""

from __future__ import annotations

import py_trees

from behaviours import keys
from perception.exploration.explorer import Explorer
from perception.params import require_positive
from robot_api.robot import Robot


class MapSeen(py_trees.behaviour.Behaviour):
    """Adds the robot's latest frame to the explorer's seen map every ``1 / rate_hz`` robot seconds.

    Blackboard:
        writes ``/seen_map``.

    Parameters:
        robot: the robot (its clock, camera and pose).
        explorer: the mission's exploration state (its map is shared with ``ChooseNextView``).
        rate_hz: mapping rate in robot-clock Hz (> 0); a frame already mapped is not mapped again.

    Returns:
        SUCCESS every tick.
    """

    def __init__(self, robot: Robot, explorer: Explorer, rate_hz: float = 2.5, name: str = "MapSeen") -> None:
        super().__init__(name=name)
        require_positive("rate_hz", rate_hz, "MapSeen")
        self.robot = robot
        self.explorer = explorer
        self.period = 1.0 / rate_hz
        self._last = -float("inf")
        self._last_stamp = None
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.SEEN_MAP, write=True)

    def setup(self, **kwargs) -> None:
        self.blackboard.set(keys.SEEN_MAP.name, self.explorer.map, overwrite=True)

    def update(self) -> py_trees.common.Status:
        now = self.robot.now()
        if now - self._last >= self.period - 1e-9:
            observation = self.robot.observe()
            if observation.stamp != self._last_stamp:
                pose = self.robot.pose()
                self.explorer.add_frame(observation, (pose.x, pose.y))
                self._last_stamp = observation.stamp
                self.blackboard.set(keys.SEEN_MAP.name, self.explorer.map, overwrite=True)
                self.feedback_message = f"{self.explorer.map.seen_area_m2():.1f} m2 seen"
            self._last = now
        return py_trees.common.Status.SUCCESS

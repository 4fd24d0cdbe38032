"""MapSeen: put each new camera frame on the seen map, at a fixed rate of robot-clock time.

Why a perception leaf: what the robot has seen must be known whatever it is doing — scanning,
driving to a view, servoing on a candidate that turns out wrong — so the map is kept beside
the detector, every tick, not by the search's own leaves (which stop when a target is
tracked). The map is a blackboard fact: a picture, the movie and a recording draw it.
"""

from __future__ import annotations

from typing import Optional

import py_trees

from behaviours import keys
from perception.exploration.explorer import Explorer
from perception.params import require_positive
from robot_api.robot import Robot


class MapSeen(py_trees.behaviour.Behaviour):
    """Adds the robot's latest frame to the explorer's seen map every ``1 / rate_hz`` robot seconds.

    Blackboard:
        reads ``looked_key``; writes ``/seen_map``.

    Parameters:
        robot: the robot (its clock, camera and pose).
        explorer: the mission's exploration state (its map is shared with ``ChooseNextView``).
        rate_hz: mapping rate in robot-clock Hz (> 0); a frame already mapped is not mapped again.
        looked_key: where the search's eyes put each frame they looked at, when they look at
            fewer than the map gets (``/vlm_looked`` for a search by the VLM alone): the frames
            at ``rate_hz`` then map only what is free and occupied, and these what is seen.
            None: every mapped frame is seen (a detector looks at every frame).

    Returns:
        SUCCESS every tick.
    """

    def __init__(self, robot: Robot, explorer: Explorer, rate_hz: float = 2.5, looked_key: Optional[keys.Key] = None,
                 name: str = "MapSeen") -> None:
        super().__init__(name=name)
        require_positive("rate_hz", rate_hz, "MapSeen")
        self.robot = robot
        self.explorer = explorer
        self.period = 1.0 / rate_hz
        self._last = -float("inf")
        self._last_stamp = None
        self.looked_key = looked_key
        self._looked_stamp = None
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.SEEN_MAP, write=True)
        if looked_key is not None:
            keys.register(self.blackboard, looked_key)

    def setup(self, **kwargs) -> None:
        self.blackboard.set(keys.SEEN_MAP.name, self.explorer.map, overwrite=True)

    def update(self) -> py_trees.common.Status:
        now = self.robot.now()
        if now - self._last >= self.period - 1e-9:
            observation = self.robot.observe()
            if observation.stamp != self._last_stamp:
                pose = self.robot.pose()
                self.explorer.add_frame(observation, (pose.x, pose.y), seen=self.looked_key is None)
                self._last_stamp = observation.stamp
                self._changed()
            self._last = now
        if self.looked_key is not None:
            looked = keys.read(self.blackboard, self.looked_key)
            if looked is not None and looked.stamp != self._looked_stamp:
                self.explorer.add_looked(looked)
                self._looked_stamp = looked.stamp
                self._changed()
        return py_trees.common.Status.SUCCESS

    def _changed(self) -> None:
        self.blackboard.set(keys.SEEN_MAP.name, self.explorer.map, overwrite=True)
        self.feedback_message = f"{self.explorer.map.seen_area_m2():.1f} m2 seen"

"""BackOff: step back so the VLM's next opinion comes from another viewpoint.

Why: a temperature-0 model asked again from the same place says the same thing; a second
opinion is only worth asking from somewhere else. With the mission's opinions at hand it
backs off until the camera stands somewhere new to them: a fixed step from a candidate first
asked about from near by gives a view no earlier one is distinct from, and the robot drove in
and backed off again, several times, before it had one.
"""

from __future__ import annotations

import math
from typing import Optional

import py_trees

from behaviours import keys
from perception.params import require_non_negative, require_positive_finite
from perception.types import TargetTrack, Twist
from perception.vlm.opinions import OpinionLedger
from perception.vlm.subject import Subject, current_subject
from robot_api.mux import command_out
from robot_api.robot import Robot


class BackOff(py_trees.behaviour.Behaviour):
    """Drives straight back a little, so the next look at the target is from another viewpoint.

    Each use backs off a little farther than the last (the same spot twice would give the
    same view again); with ``ledger``, on until the target is seen from a viewpoint new to its
    opinions, at most ``max_distance_m``.

    Blackboard:
        reads ``/target_track`` and ``/observation`` (with ``ledger``).

    Parameters:
        robot: the robot.
        distance_m: how far to back off the first time.
        step_m: how much farther each later time.
        speed: m/s backwards.
        timeout_s: robot seconds before it stops anyway (something behind).
        ledger: the mission's opinions (None: back off the distance alone).
        max_distance_m: with ``ledger``, the farthest it backs off looking for a new viewpoint.

    Returns:
        RUNNING while backing off; SUCCESS once the distance is covered (and, with ``ledger``,
        the viewpoint is new, or ``max_distance_m`` is covered), or on the timeout.
    """

    def __init__(self, robot: Robot, distance_m: float = 0.4, step_m: float = 0.15, speed: float = 0.2,
                 timeout_s: float = 5.0, ledger: Optional[OpinionLedger] = None, max_distance_m: float = 1.2,
                 name: str = "BackOff") -> None:
        super().__init__(name=name)
        for label, value in (("distance_m", distance_m), ("speed", speed)):
            require_positive_finite(label, value, "BackOff")
        require_non_negative("step_m", step_m, "BackOff")
        require_non_negative("timeout_s", timeout_s, "BackOff")
        self.robot = robot
        self._out = command_out(robot)  # the mux's mission input
        self.distance_m, self.step_m, self.speed, self.timeout_s = distance_m, step_m, speed, timeout_s
        self.uses = 0
        self._start: Optional[tuple[float, float, float]] = None
        self._goal_m = distance_m
        self.ledger = ledger
        self.max_distance_m = require_positive_finite("max_distance_m", max_distance_m, "BackOff")
        if ledger is not None:
            self.blackboard = self.attach_blackboard_client(name=name)
            keys.register(self.blackboard, keys.TARGET_TRACK)
            keys.register(self.blackboard, keys.OBSERVATION)

    def new_run(self) -> None:
        self.uses = 0  # each run of the pattern backs off from the first step again

    def initialise(self) -> None:
        pose = self.robot.pose()
        self._start = (pose.x, pose.y, self.robot.now())
        self._goal_m = self.distance_m + self.step_m * self.uses
        self.uses += 1

    def _seen_from_somewhere_new(self) -> bool:
        """Whether the latest frame shows the target from a viewpoint none of its opinions came from
        (True without a ledger, or without a target in that frame: nothing to wait for)."""
        if self.ledger is None:
            return True
        track: Optional[TargetTrack] = keys.read(self.blackboard, keys.TARGET_TRACK)
        observation = keys.read(self.blackboard, keys.OBSERVATION)
        if track is None or observation is None:
            return True
        subject = current_subject(track, None, observation, "track")
        if not isinstance(subject, Subject):
            return False  # not in this frame yet: the next one says
        return self.ledger.is_new(self.ledger.opinions(track.track_id, track.world_point), subject.viewpoint)

    def update(self) -> py_trees.common.Status:
        assert self._start is not None
        pose = self.robot.pose()
        moved = math.hypot(pose.x - self._start[0], pose.y - self._start[1])
        far_enough = moved >= self._goal_m and (moved >= self.max_distance_m or self._seen_from_somewhere_new())
        limit_m = max(self._goal_m, self.max_distance_m if self.ledger is not None else 0.0)
        if far_enough or self.robot.now() - self._start[2] >= self.timeout_s + limit_m / self.speed:
            self._out.publish(Twist.zero())
            self.feedback_message = f"backed off {moved:.2f} m"
            return py_trees.common.Status.SUCCESS
        self._out.publish(Twist(-self.speed, 0.0))
        self.feedback_message = f"backing off for another viewpoint ({moved:.2f} m)"
        return py_trees.common.Status.RUNNING

    def terminate(self, new_status: py_trees.common.Status) -> None:
        self._out.publish(Twist.zero())

"""Detect: run the detector on the robot's camera at a fixed rate of robot-clock time.

Why its own leaf: the detector is the costly step of a tick. Rate-limiting it here, in sim
seconds, makes the work per simulated second independent of the tick rate, and every other
leaf reads its output from the blackboard instead of asking the camera again.
"""

from __future__ import annotations

import py_trees

from behaviours import keys
from behaviours.robot import Robot
from perception.detector import Detector


class Detect(py_trees.behaviour.Behaviour):
    """Runs ``detector`` on a fresh observation every ``1 / rate_hz`` robot seconds.

    Blackboard:
        writes ``/observation``, ``/detections``, ``/detector_calls``.

    Parameters:
        robot: the robot (its clock and camera).
        detector: any :class:`perception.detector.Detector`. A detector that also needs
            depth or simulator data may implement ``detect_observation(observation)``,
            which is then preferred over ``detect(image)``.
        rate_hz: detection rate in robot-clock Hz (> 0).

    Returns:
        SUCCESS every tick (between frames the last detections stay on the blackboard);
        FAILURE if the detector raises, with the error as the feedback message.
    """

    def __init__(self, robot: Robot, detector: Detector, rate_hz: float = 10.0, name: str = "Detect") -> None:
        super().__init__(name=name)
        if not rate_hz > 0.0:
            raise ValueError(f"Detect rate_hz must be > 0, got {rate_hz!r}")
        self.robot = robot
        self.detector = detector
        self.period = 1.0 / rate_hz
        self.calls = 0
        self._last = -float("inf")
        self.blackboard = self.attach_blackboard_client(name=name)
        for key in (keys.OBSERVATION, keys.DETECTIONS, keys.DETECTOR_CALLS):
            keys.register(self.blackboard, key, write=True)

    def setup(self, **kwargs) -> None:
        self.blackboard.set(keys.DETECTIONS.name, (), overwrite=True)
        self.blackboard.set(keys.DETECTOR_CALLS.name, 0, overwrite=True)

    def update(self) -> py_trees.common.Status:
        now = self.robot.now()
        # A small epsilon keeps "every 0.1 s" from slipping a tick through float rounding.
        if now - self._last < self.period - 1e-6:
            return py_trees.common.Status.SUCCESS
        self._last = now
        observation = self.robot.observe()
        try:
            if hasattr(self.detector, "detect_observation"):
                detections = self.detector.detect_observation(observation)
            else:
                detections = self.detector.detect(observation.rgb)
        except Exception as error:  # a broken detector fails the tick, never the process
            self.feedback_message = f"detector error: {error}"
            return py_trees.common.Status.FAILURE
        self.calls += 1
        self.blackboard.set(keys.OBSERVATION.name, observation, overwrite=True)
        self.blackboard.set(keys.DETECTIONS.name, tuple(detections), overwrite=True)
        self.blackboard.set(keys.DETECTOR_CALLS.name, self.calls, overwrite=True)
        self.feedback_message = f"{len(detections)} detections at t={now:.1f}s"
        return py_trees.common.Status.SUCCESS

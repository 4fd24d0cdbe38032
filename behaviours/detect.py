"""Detect: run the detector on the robot's camera at a fixed rate of robot-clock time.

Why its own leaf: the detector is the costly step of a tick. Rate-limiting it here, in sim
seconds, makes the work per simulated second independent of the tick rate, and every other
leaf reads its output from the blackboard instead of asking the camera again.

A detector that raises is an error a person must see, not a quiet "nothing found": the leaf
counts the errors and keeps the first message (the runner puts both in the summary), treats
the frame as unseen, and after ``max_consecutive_errors`` failed frames in a row FAILs with
the error, which ends the run as an error rather than a mission outcome.

A frame byte for byte the same as the last one (a parked robot in simulation, where nothing
moves; a camera driver that hands the same image over again) gets the last frame's boxes
without a forward pass, when the detector says its boxes depend on the image alone
(``image_only = True``, as the YOLO detectors do). In simulation that is 10-40 % of the
frames of a hybrid pattern's episode (a parked robot waiting on the VLM); the boxes, and so
the trace, are the ones the detector would have given.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Optional

import numpy as np
import py_trees

from behaviours import keys
from perception.detector import Detector
from perception.obstacles import clearance_limit, monocular_max_vx
from perception.params import require_count, require_positive
from robot_api.robot import Robot


@dataclass(frozen=True)
class DetectorHealth:
    """How the detector has fared this run: what a driver needs to end a run it cannot go on with.

    Attributes:
        errors: frames on which the detector raised.
        consecutive: of those, how many in a row up to now.
        first_error: the first error's message (None: none yet).
        failed: the detector raised on too many frames in a row: the run cannot go on.
    """

    errors: int = 0
    consecutive: int = 0
    first_error: Optional[str] = None
    failed: bool = False


class Detect(py_trees.behaviour.Behaviour):
    """Runs ``detector`` on a fresh observation every ``1 / rate_hz`` robot seconds.

    Blackboard:
        writes ``/observation``, ``/detections``, ``/detector_calls``, ``/detector_frames_reused``,
        ``/detector_health``,
        ``/obstacle_clearance`` (whether the frame has depth; without it, the robot's
        monocular speed cap: ``perception.obstacles.clearance_limit``).

    Parameters:
        robot: the robot (its clock and camera).
        detector: any :class:`perception.detector.Detector`. A detector that also needs
            depth or simulator data may implement ``detect_observation(observation)``,
            which is then preferred over ``detect(image)``. One whose ``image_only``
            attribute is true promises that ``detect`` depends on the image alone (no
            state, no random draws): an identical frame then reuses the last boxes.
        rate_hz: detection rate in robot-clock Hz (> 0).
        max_consecutive_errors: failed frames in a row after which the leaf fails (>= 1).

    Setup:
        ``monitor`` (keyword of ``setup``): a ``perception.latency.LatencyMonitor`` that
        gets each detect call's wall milliseconds as ``detector``; optional.

    Returns:
        SUCCESS every tick (between frames the last detections stay on the blackboard; a
        frame whose detection raised is skipped); FAILURE once the detector has raised on
        ``max_consecutive_errors`` frames in a row, with the error as the feedback message.
    """

    def __init__(self, robot: Robot, detector: Detector, rate_hz: float = 10.0, name: str = "Detect",
                 max_consecutive_errors: int = 5) -> None:
        super().__init__(name=name)
        require_positive("rate_hz", rate_hz, "Detect")
        require_count("max_consecutive_errors", max_consecutive_errors, 1, "Detect")
        monocular_max_vx(robot)  # a robot's bad monocular cap is refused here, not mid-run
        self.robot = robot
        self.detector = detector
        self.period = 1.0 / rate_hz
        self.max_consecutive_errors = max_consecutive_errors
        self.calls = 0
        #: Of the calls, frames identical to the one before, which reused its boxes.
        self.reused = 0
        self._last_image = None
        self._last_detections: tuple = ()
        #: Frames on which the detector raised, how many of them in a row now, and the first message.
        self.errors = 0
        self.consecutive_errors = 0
        self.first_error: Optional[str] = None
        self.monitor = None
        self._last = -float("inf")
        self.blackboard = self.attach_blackboard_client(name=name)
        for key in (keys.OBSERVATION, keys.DETECTIONS, keys.DETECTOR_CALLS, keys.DETECTOR_REUSED, keys.DETECTOR_HEALTH,
                    keys.CLEARANCE):
            keys.register(self.blackboard, key, write=True)

    @property
    def failed(self) -> bool:
        """Whether the detector has raised on ``max_consecutive_errors`` frames in a row."""
        return self.consecutive_errors >= self.max_consecutive_errors

    def new_run(self) -> None:
        # A new run of the pattern looks at once; the call and error counts are the mission's.
        self._last = -float("inf")

    def _same_as_last(self, image) -> bool:
        return self._last_image is not None and self._last_image.dtype == image.dtype and \
            np.array_equal(self._last_image, image)

    def _remember(self, image, detections) -> None:
        if getattr(self.detector, "image_only", False):
            # A copy: a robot may hand over the next frame in the same buffer.
            self._last_image = image.copy()
            self._last_detections = tuple(detections)

    def setup(self, **kwargs) -> None:
        self.monitor = kwargs.get("monitor", self.monitor)
        self.blackboard.set(keys.DETECTIONS.name, (), overwrite=True)
        self.blackboard.set(keys.DETECTOR_CALLS.name, 0, overwrite=True)
        self.blackboard.set(keys.DETECTOR_REUSED.name, 0, overwrite=True)
        self._publish_health()

    def _publish_health(self) -> None:
        self.blackboard.set(keys.DETECTOR_HEALTH.name, DetectorHealth(self.errors, self.consecutive_errors,
                                                                      self.first_error, self.failed), overwrite=True)

    def update(self) -> py_trees.common.Status:
        now = self.robot.now()
        # A small epsilon keeps "every 0.1 s" from slipping a tick through float rounding.
        if now - self._last < self.period - 1e-6:
            return py_trees.common.Status.SUCCESS
        self._last = now
        observation = self.robot.observe()
        reused = False
        try:
            if hasattr(self.detector, "detect_observation"):
                start = time.perf_counter()
                detections = self.detector.detect_observation(observation)
            else:
                image = observation.rgb  # the render is its own stage, not the detector's
                start = time.perf_counter()
                reused = self._same_as_last(image)
                if reused:
                    self.reused += 1
                    detections = self._last_detections
                else:
                    detections = self.detector.detect(image)
                    self._remember(image, detections)
        except Exception as error:  # a broken detector is reported, never a crash of the process
            self._last_image = None
            message = f"{type(error).__name__}: {error}".strip().splitlines()[0]
            self.errors += 1
            self.consecutive_errors += 1
            if self.first_error is None:
                self.first_error = message
            self.feedback_message = f"detector error ({self.consecutive_errors} in a row): {message}"
            self._publish_health()
            return py_trees.common.Status.FAILURE if self.failed else py_trees.common.Status.SUCCESS
        if self.monitor is not None and not reused:  # the detector's figures are its forward passes
            self.monitor.record("detector", (time.perf_counter() - start) * 1e3)
        if self.consecutive_errors:
            self.consecutive_errors = 0
            self._publish_health()
        self.calls += 1
        self.blackboard.set(keys.OBSERVATION.name, observation, overwrite=True)
        self.blackboard.set(keys.CLEARANCE.name, clearance_limit(observation, self.robot), overwrite=True)
        self.blackboard.set(keys.DETECTIONS.name, tuple(detections), overwrite=True)
        self.blackboard.set(keys.DETECTOR_CALLS.name, self.calls, overwrite=True)
        if reused:
            self.blackboard.set(keys.DETECTOR_REUSED.name, self.reused, overwrite=True)
        self.feedback_message = f"{len(detections)} detections at t={now:.1f}s"
        return py_trees.common.Status.SUCCESS

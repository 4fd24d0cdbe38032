"""An identical frame reuses the last boxes: no forward pass, the same boxes, the same trace."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from behaviours import keys  # noqa: E402
from behaviours.detect import Detect  # noqa: E402
from perception.types import Box, CameraIntrinsics, Detection, Observation, Pose2D, Pose3D, Twist  # noqa: E402
from sim.episode import run_episode  # noqa: E402

K = CameraIntrinsics.from_vertical_fov(320, 240, 60.0)


class Camera:
    """A robot double whose clock the test moves and whose camera shows ``frame``."""

    def __init__(self, frame: np.ndarray) -> None:
        self.frame, self.t = frame, 0.0

    def now(self) -> float:
        return self.t

    def pose(self) -> Pose2D:
        return Pose2D(0.0, 0.0, 0.0)

    def observe(self) -> Observation:
        return Observation(self.t, Pose3D(np.zeros(3), np.eye(3)), K, self.frame, None)

    def command(self, twist: Twist) -> None:
        pass


class CountingDetector:
    """Boxes that depend on the image's mean brightness; counts its forward passes."""

    def __init__(self, image_only: bool) -> None:
        self.image_only, self.passes = image_only, 0

    def detect(self, image: np.ndarray) -> list[Detection]:
        self.passes += 1
        side = 10.0 + float(image.mean())
        return [Detection(Box(0.0, 0.0, side, side), "sports ball", 0.9, "yolo")]


def _tick(leaf: Detect, robot: Camera) -> tuple:
    robot.t += 0.1
    leaf.tick_once()
    return keys.peek(keys.DETECTIONS)


@pytest.mark.parametrize("image_only", [True, False])
def test_an_identical_frame_reuses_the_boxes_only_when_they_depend_on_the_image_alone(image_only):
    keys.clear()
    frame = np.full((240, 320, 3), 7, np.uint8)
    robot, detector = Camera(frame), CountingDetector(image_only)
    leaf = Detect(robot, detector)
    leaf.setup()
    first = _tick(leaf, robot)
    again = _tick(leaf, robot)
    robot.frame = frame.copy()  # a new buffer, the same pixels
    third = _tick(leaf, robot)
    assert first == again == third
    assert detector.passes == (1 if image_only else 3)
    assert keys.peek(keys.DETECTOR_CALLS) == 3
    assert keys.peek(keys.DETECTOR_REUSED) == (2 if image_only else 0)


def test_a_frame_changed_in_the_same_buffer_is_detected_again():
    keys.clear()
    frame = np.full((240, 320, 3), 7, np.uint8)
    robot, detector = Camera(frame), CountingDetector(image_only=True)
    leaf = Detect(robot, detector)
    leaf.setup()
    first = _tick(leaf, robot)
    frame[100:140, 100:140] = 250  # a driver that writes the next image over the last
    changed = _tick(leaf, robot)
    assert detector.passes == 2 and changed != first


class NotImageOnly:
    """The same YOLO detector with reuse turned off: every frame is a forward pass."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.class_names = inner.class_names

    def detect(self, image):
        return self.inner.detect(image)


def test_a_yolo_mission_that_reuses_boxes_traces_as_one_that_does_not(monkeypatch):
    # red_among_distractors parks while the VLM answers: many of its frames are the same pixels.
    reused = run_episode("red_among_distractors", detector="yolo", seed=0)
    import sim.episode as episode

    make = episode.make_detector
    monkeypatch.setattr(episode, "make_detector", lambda *a, **kw: NotImageOnly(make(*a, **kw)))
    every_frame = run_episode("red_among_distractors", detector="yolo", seed=0)
    assert reused.summary["detector_frames_reused"] > 0
    assert every_frame.summary["detector_frames_reused"] == 0
    assert reused.summary["detector_calls"] == every_frame.summary["detector_calls"]
    assert reused.summary["trace_sha256"] == every_frame.summary["trace_sha256"]
    assert reused.summary["outcome"] == every_frame.summary["outcome"]

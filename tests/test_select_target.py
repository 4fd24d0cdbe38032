"""SelectTarget: the best candidate, never one the VLM rejected, and only near a sighting when asked."""

from __future__ import annotations

import numpy as np
import py_trees

from behaviours import keys
from behaviours.select_target import SelectTarget
from perception.types import Box, CameraIntrinsics, Detection, Observation, Pose3D, VlmSighting

K = CameraIntrinsics.from_vertical_fov(320, 240, 60.0)
# A camera at the origin looking along world +x (optical z = world x, optical x = -world y, optical y = -world z).
CAMERA = Pose3D(np.zeros(3), np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]))
LEFT = Box.from_center(80, 120, 20, 20)    # world y > 0
RIGHT = Box.from_center(240, 120, 20, 20)  # world y < 0


def publish(stamp: float, detections, rejected=(), sighting=None) -> None:
    writer = py_trees.blackboard.Client(name="test")
    for key in (keys.OBSERVATION, keys.DETECTIONS, keys.REJECTED_POINTS, keys.VLM_SIGHTING):
        keys.register(writer, key, write=True)
    depth = np.full((240, 320), 3.0, np.float32)  # everything 3 m ahead
    writer.set(keys.OBSERVATION.name, Observation(stamp, CAMERA, K, np.zeros((240, 320, 3), np.uint8), depth),
               overwrite=True)
    writer.set(keys.DETECTIONS.name, tuple(detections), overwrite=True)
    writer.set(keys.REJECTED_POINTS.name, tuple(rejected), overwrite=True)
    writer.set(keys.VLM_SIGHTING.name, sighting, overwrite=True)


def track():
    return py_trees.blackboard.Blackboard.storage.get(keys.TARGET_TRACK.name)


def ball(box: Box, score: float) -> Detection:
    return Detection(box, "sports ball", score)


def test_picks_the_best_scoring_candidate_and_keeps_it():
    leaf = SelectTarget("sports ball")
    leaf.setup()
    publish(0.1, [ball(LEFT, 0.6), ball(RIGHT, 0.9), Detection(LEFT, "cup", 0.99)])
    leaf.tick_once()
    assert track().box.center[0] == 240 and track().world_point[1] < 0
    publish(0.2, [ball(LEFT, 0.95), ball(Box.from_center(242, 121, 20, 20), 0.5)])
    leaf.tick_once()
    assert abs(track().box.center[0] - 241) < 2  # the gate keeps the same ball, not the higher score
    assert track().hits == 2


def test_rejected_candidates_are_never_selected_and_drop_the_track():
    leaf = SelectTarget("sports ball")
    leaf.setup()
    publish(0.1, [ball(RIGHT, 0.9)])
    leaf.tick_once()
    first_id, point = track().track_id, track().world_point
    publish(0.2, [ball(RIGHT, 0.9), ball(LEFT, 0.5)], rejected=[point])
    leaf.tick_once()
    assert track() is not None and track().box.center[0] == 80 and track().track_id != first_id


def test_require_sighting():
    leaf = SelectTarget("sports ball", require_sighting=True)
    leaf.setup()
    publish(0.1, [ball(RIGHT, 0.9), ball(LEFT, 0.5)])
    leaf.tick_once()
    assert track() is None  # no sighting yet: nothing is selected
    seen_left = VlmSighting("red ball", LEFT, 0.1, (3.0, 0.9, 0.0))
    publish(0.2, [ball(RIGHT, 0.9), ball(LEFT, 0.5)], sighting=seen_left)
    leaf.tick_once()
    assert track() is not None and track().box.center[0] == 80

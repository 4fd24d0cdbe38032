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


def publish_depths(stamp: float, detections, depths) -> None:
    """A frame whose depth is ``depths[i]`` metres inside the i-th detection's box, 9 m elsewhere."""
    writer = py_trees.blackboard.Client(name="test")
    for key in (keys.OBSERVATION, keys.DETECTIONS, keys.REJECTED_POINTS, keys.VLM_SIGHTING):
        keys.register(writer, key, write=True)
    depth = np.full((240, 320), 9.0, np.float32)
    for det, metres in zip(detections, depths):
        b = det.box
        depth[int(b.y1):int(b.y2), int(b.x1):int(b.x2)] = metres
    writer.set(keys.OBSERVATION.name, Observation(stamp, CAMERA, K, np.zeros((240, 320, 3), np.uint8), depth),
               overwrite=True)
    writer.set(keys.DETECTIONS.name, tuple(detections), overwrite=True)
    writer.set(keys.REJECTED_POINTS.name, (), overwrite=True)
    writer.set(keys.VLM_SIGHTING.name, None, overwrite=True)


def test_a_missed_frame_never_hands_the_track_to_another_ball_near_it_in_the_image():
    near_ball, far_ball = Box.from_center(150, 120, 16, 16), Box.from_center(172, 120, 16, 16)  # 22 px apart
    leaf = SelectTarget("sports ball")
    leaf.setup()
    for i in range(3):
        publish_depths(0.1 * (i + 1), [ball(near_ball, 0.9)], [2.0])
        leaf.tick_once()
    first = track()
    assert first.hits == 3 and abs(first.world_point[0] - 2.0) < 0.1
    # The tracked ball is missed; the one beside it in the image is 3 m farther away: not the same object.
    publish_depths(0.4, [ball(far_ball, 0.9)], [5.0])
    leaf.tick_once()
    coasting = track()
    assert coasting.track_id == first.track_id and coasting.world_point == first.world_point
    assert coasting.last_seen == first.last_seen  # no measurement was taken up
    publish_depths(0.5, [ball(near_ball, 0.9), ball(far_ball, 0.9)], [2.0, 5.0])
    leaf.tick_once()
    assert track().track_id == first.track_id and abs(track().world_point[0] - 2.0) < 0.1 and track().hits == 4


def test_the_same_ball_moving_is_followed_within_the_gate():
    leaf = SelectTarget("sports ball")
    leaf.setup()
    for i, metres in enumerate((2.0, 2.05, 2.1, 2.15)):  # walking away at 0.5 m/s
        publish_depths(0.1 * (i + 1), [ball(Box.from_center(150, 120, 16, 16), 0.9)], [metres])
        leaf.tick_once()
    assert track().hits == 4 and abs(track().world_point[0] - 2.15) < 0.1

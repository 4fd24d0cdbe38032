"""A VLM sighting's box carried into a later frame: where the camera has moved a little, the
close-up check asks about the sighting there instead of waiting for a fresh locate."""

from __future__ import annotations

import math

import numpy as np
import pytest

from perception.geometry import box_depth
from perception.types import Box, CameraIntrinsics, Observation, Pose3D, VlmSighting
from perception.vlm.subject import CARRY_MAX_MOVE_M, Absence, NoSubject, Subject, carried_box, current_subject

INTRINSICS = CameraIntrinsics.from_vertical_fov(320, 240, 60.0)
HEIGHT_M = 0.3
BACKGROUND_M = 8.0


def camera_at(x: float, y: float, yaw: float) -> Pose3D:
    """The optical frame (x right, y down, z forward) of a level camera at ``(x, y)`` facing ``yaw``."""
    forward = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    right = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
    down = np.array([0.0, 0.0, -1.0])
    return Pose3D(np.array([x, y, HEIGHT_M]), np.column_stack([right, down, forward]))


def frame(pose: Pose3D, stamp: float, patch: Box = None, patch_depth_m: float = BACKGROUND_M,
          with_depth: bool = True) -> Observation:
    """A frame whose depth is the background everywhere but ``patch`` (at ``patch_depth_m``)."""
    depth = np.full((INTRINSICS.height, INTRINSICS.width), BACKGROUND_M, dtype=np.float32)
    if patch is not None:
        depth[int(patch.y1):int(math.ceil(patch.y2)), int(patch.x1):int(math.ceil(patch.x2))] = patch_depth_m
    rgb = np.zeros((INTRINSICS.height, INTRINSICS.width, 3), dtype=np.uint8)
    return Observation(stamp, pose, INTRINSICS, rgb, depth if with_depth else None)


BALL = (2.0, 0.0, HEIGHT_M)  # straight ahead of a camera at the origin facing +x, at its height
SIGHTING_BOX = Box.from_center(INTRINSICS.cx, INTRINSICS.cy, 40.0, 40.0)


def sighting() -> VlmSighting:
    return VlmSighting("red ball", SIGHTING_BOX, 10.0, BALL, camera_at(0.0, 0.0, 0.0))


def test_backing_off_keeps_the_box_centred_and_shrinks_it_by_the_range_ratio():
    here = camera_at(-0.5, 0.0, 0.0)  # 0.5 m straight back: range 2.0 -> 2.5 m
    expected = Box.from_center(INTRINSICS.cx, INTRINSICS.cy, 40.0 * 2.0 / 2.5, 40.0 * 2.0 / 2.5)
    box = carried_box(sighting(), frame(here, 14.0, expected, 2.5))
    assert box is not None
    assert box.center == pytest.approx(expected.center, abs=1e-6)
    assert box.width == pytest.approx(32.0) and box.height == pytest.approx(32.0)


def test_a_sideways_step_moves_the_box_across_the_image():
    here = camera_at(0.0, 0.3, 0.0)  # 0.3 m to the left: the ball is now right of centre
    guess = Box.from_center(INTRINSICS.cx + INTRINSICS.fx * 0.3 / 2.0, INTRINSICS.cy, 40.0, 40.0)
    box = carried_box(sighting(), frame(here, 14.0, guess, 2.0))
    assert box is not None
    assert box.center[0] == pytest.approx(INTRINSICS.cx + INTRINSICS.fx * 0.3 / 2.0, abs=1e-6)
    assert box.center[0] > SIGHTING_BOX.center[0] + 20.0


@pytest.mark.parametrize("patch_depth_m, why", [(0.8, "something now stands in front of it"),
                                                 (BACKGROUND_M, "nothing is there: the depth is the wall")])
def test_a_box_the_depth_disagrees_with_is_not_carried(patch_depth_m, why):
    here = camera_at(-0.5, 0.0, 0.0)
    patch = Box.from_center(INTRINSICS.cx, INTRINSICS.cy, 60.0, 60.0)
    assert carried_box(sighting(), frame(here, 14.0, patch, patch_depth_m)) is None, why


def test_no_box_is_carried_without_depth_a_point_or_a_pose_or_from_too_far():
    patch = Box.from_center(INTRINSICS.cx, INTRINSICS.cy, 60.0, 60.0)
    back = camera_at(-0.5, 0.0, 0.0)
    assert carried_box(sighting(), frame(back, 14.0, patch, 2.5, with_depth=False)) is None
    no_point = VlmSighting("red ball", SIGHTING_BOX, 10.0, None, camera_at(0.0, 0.0, 0.0))
    assert carried_box(no_point, frame(back, 14.0, patch, 2.5)) is None
    no_pose = VlmSighting("red ball", SIGHTING_BOX, 10.0, BALL, None)
    assert carried_box(no_pose, frame(back, 14.0, patch, 2.5)) is None
    far = camera_at(-(CARRY_MAX_MOVE_M + 0.1), 0.0, 0.0)
    assert carried_box(sighting(), frame(far, 14.0, patch, 2.0 + CARRY_MAX_MOVE_M + 0.1)) is None


def test_no_box_is_carried_behind_the_camera_or_out_of_the_frame():
    patch = Box(0, 0, INTRINSICS.width, INTRINSICS.height)
    turned_away = camera_at(0.0, 0.0, math.pi)
    assert carried_box(sighting(), frame(turned_away, 14.0, patch, 2.0)) is None
    turned_aside = camera_at(0.0, 0.0, math.radians(60))  # the ball left the 75 deg field of view
    assert carried_box(sighting(), frame(turned_aside, 14.0, patch, 2.0)) is None


def test_the_subject_of_a_moved_camera_is_the_carried_box_in_the_current_frame():
    here = camera_at(-0.5, 0.0, 0.0)
    patch = Box.from_center(INTRINSICS.cx, INTRINSICS.cy, 32.0, 32.0)
    subject = current_subject(None, sighting(), frame(here, 14.0, patch, 2.5), "sighting")
    assert isinstance(subject, Subject)
    assert subject.stamp == 14.0 and subject.world_point == BALL
    assert subject.box.width == pytest.approx(32.0)
    assert subject.viewpoint.range_m == pytest.approx(2.5)
    assert box_depth(frame(here, 14.0, patch, 2.5).depth, subject.box) == pytest.approx(2.5)
    # Unmoved, the sighting's own box and frame; moved with nothing to check it against, waiting.
    same = current_subject(None, sighting(), frame(camera_at(0.0, 0.0, 0.0), 11.0, SIGHTING_BOX, 2.0), "sighting")
    assert isinstance(same, Subject) and same.box == SIGHTING_BOX and same.stamp == 10.0
    blind = current_subject(None, sighting(), frame(here, 14.0, patch, 2.5, with_depth=False), "sighting")
    assert isinstance(blind, NoSubject) and blind.absence is Absence.WAITING

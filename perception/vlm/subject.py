"""What is to be verified in the current frame: the tracked target, or the VLM's sighting.

Why a module: the verify leaf and the "is an opinion needed?" condition ask the same
question of the same frame (each reads the track and the sighting off the blackboard and
hands them here, so the question is a pure function of values), and the answer is typed (:class:`Subject`, or :class:`NoSubject`
with an :class:`Absence`) so they decide on a value, not on the wording of a message.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Optional, Union

import numpy as np

from perception.geometry import box_depth, camera_to_pixel, world_to_camera
from perception.types import Box, Observation, TargetTrack, VlmSighting
from perception.vlm.opinions import Viewpoint

#: Where the subject comes from: the detector's track, or the VLM's locate sighting.
SOURCES = ("track", "sighting")


#: Farthest (m) the camera may have moved since a sighting's frame for its box to be carried
#: into the current frame: a backing-off step or two, not a new search view.
CARRY_MAX_MOVE_M = 1.5
#: Least share of a carried box that must fall inside the current frame.
CARRY_MIN_INSIDE = 0.5


class Absence(enum.Enum):
    """Why there is no subject in the current frame."""

    NONE = "none"        #: nothing to verify at all (no track, no sighting)
    WAITING = "waiting"  #: there is one, but not in this frame yet (a fresh frame, the right pose)


@dataclass(frozen=True)
class NoSubject:
    """No subject in this frame: why, and a note for people."""

    absence: Absence
    note: str


@dataclass(frozen=True)
class Subject:
    """The subject in the current frame.

    Args:
        box: its box in this frame, pixels.
        track_id: the target track's id (None for a sighting).
        stamp: robot-clock time of its frame.
        world_point: its world point, if known.
        viewpoint: where the camera sees it from.
    """

    box: Box
    track_id: Optional[int]
    stamp: float
    world_point: Optional[tuple[float, float, float]]
    viewpoint: Viewpoint

    @property
    def about(self) -> tuple:
        """``(track_id, stamp, world_point)``: what an opinion on it is filed under."""
        return self.track_id, self.stamp, self.world_point


def current_subject(track: Optional[TargetTrack], sighting: Optional[VlmSighting], observation: Observation,
                    source: str) -> Union[Subject, NoSubject]:
    """What is to be verified in ``observation``.

    Args:
        track: the target track (``/target_track``), or None.
        sighting: the VLM's latest sighting (``/vlm_sighting``), or None.
        observation: the current frame.
        source: ``"track"``: the tracked target, in a frame it was tracked on; ``"sighting"``:
            the VLM sighting, only once the camera stands where that frame was taken.

    Returns:
        The :class:`Subject`, or :class:`NoSubject` saying whether there is none at all or
        it is not in this frame yet.
    """
    if source == "track":
        if track is None:
            return NoSubject(Absence.NONE, "no target to verify")
        if track.stamp != observation.stamp:
            return NoSubject(Absence.WAITING, "waiting for a fresh frame of the target")
        box, track_id, stamp, point = track.box, track.track_id, track.stamp, track.world_point
    else:
        if sighting is None:
            return NoSubject(Absence.NONE, "no sighting to verify")
        moved = sighting.camera_pose is None or (
            float(np.linalg.norm(sighting.camera_pose.position - observation.camera_pose.position)) > 0.02
            or float(np.abs(sighting.camera_pose.rotation - observation.camera_pose.rotation).max()) > 0.02)
        if not moved:
            box, stamp = sighting.box, sighting.stamp
        else:
            carried = carried_box(sighting, observation)
            if carried is None:
                return NoSubject(Absence.WAITING, "waiting for a sighting from where the robot stands")
            box, stamp = carried, observation.stamp
        track_id, point = None, sighting.world_point
    position = observation.camera_pose.position
    range_m = math.inf if point is None else math.hypot(point[0] - position[0], point[1] - position[1])
    viewpoint = Viewpoint(float(position[0]), float(position[1]), float(min(box.width, box.height)), float(range_m))
    return Subject(box, track_id, stamp, point, viewpoint)


def carried_box(sighting: VlmSighting, observation: Observation) -> Optional[Box]:
    """The sighting's box as the current frame shows it, when the camera has moved a little.

    Why: a VLM answers seconds after its frame, and a locate that misses from one pose misses
    again from that pose (the same image), so a close-up check that waited for a fresh locate
    from every pose it backs off to spent most of its time waiting. The sighting's world point
    is known, so its box can be carried into the current frame: projected, its size scaled by
    the change of range, and checked against this frame's depth, so that a box now on
    something in front of the object, or on nothing, is not asked about.

    Args:
        sighting: the VLM's sighting (its world point and the camera pose of its frame).
        observation: the current frame (its pose, intrinsics and depth).

    Returns:
        The box in the current frame's pixels, or None: no world point or pose, no depth to
        check against, the camera moved more than :data:`CARRY_MAX_MOVE_M`, the point behind
        the camera, less than :data:`CARRY_MIN_INSIDE` of the box inside the frame, or the
        depth there disagreeing with the point's range (by more than 0.2 m or a quarter of it).
    """
    if sighting.world_point is None or sighting.camera_pose is None:
        return None
    depth = observation.depth
    if depth is None:
        return None
    pose = observation.camera_pose
    if float(np.linalg.norm(pose.position - sighting.camera_pose.position)) > CARRY_MAX_MOVE_M:
        return None
    point = np.asarray(sighting.world_point, dtype=float)
    then_z = float(world_to_camera(point, sighting.camera_pose)[2])
    here = world_to_camera(point, pose)
    now_z = float(here[2])
    centre = camera_to_pixel(here, observation.intrinsics)
    if centre is None or then_z <= 1e-6 or now_z < 0.1:
        return None
    scale = then_z / now_z
    box = Box.from_center(centre[0], centre[1], sighting.box.width * scale, sighting.box.height * scale)
    width, height = observation.intrinsics.width, observation.intrinsics.height
    inside = box.clipped(width, height)
    if box.area <= 0.0 or inside.area < CARRY_MIN_INSIDE * box.area:
        return None
    measured = box_depth(depth, inside)
    if measured is None or abs(measured - now_z) > max(0.2, 0.25 * now_z):
        return None
    return inside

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

from perception.types import Box, Observation, TargetTrack, VlmSighting
from perception.vlm.opinions import Viewpoint

#: Where the subject comes from: the detector's track, or the VLM's locate sighting.
SOURCES = ("track", "sighting")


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
        if moved:
            return NoSubject(Absence.WAITING, "waiting for a sighting from where the robot stands")
        box, track_id, stamp, point = sighting.box, None, sighting.stamp, sighting.world_point
    position = observation.camera_pose.position
    range_m = math.inf if point is None else math.hypot(point[0] - position[0], point[1] - position[1])
    viewpoint = Viewpoint(float(position[0]), float(position[1]), float(min(box.width, box.height)), float(range_m))
    return Subject(box, track_id, stamp, point, viewpoint)

"""NoteSightings: remember what the robot perceived on the way, not only the target it verified.

Why: during a mission for the red ball the robot sees the blue ball, the cup and the bottle;
a memory that keeps only the verified target makes the next mission, for the blue ball,
start from nothing. This leaf runs beside the search and writes, with its evidence tier
(``perception.memory.SOURCES``):

* ``yolo``: every detector track that lasted — the same class seen at the same place (within
  ``same_place_m``) in at least ``min_hits`` frames over at least ``min_span_s`` — as its
  class and mean world point. A class says nothing of colour: recall treats it as a place to
  look first, never an answer.
* ``vlm_named``: what the VLM named a candidate it was asked about (``/vlm_named``: "blue
  sports ball", its own words, whatever its verdict on the user's), once per viewpoint: the
  same words from a camera :data:`DISTINCT_VIEW_M` or more from every earlier one's are
  written again, since two views agreeing are firmer evidence than one
  (``SpatialMemory.known_others(min_views=2)``); from one viewpoint they are one piece of
  evidence, however often asked.

Each detector place is written once a mission, as soon as it has the evidence (a mission cut short
keeps what it saw so far); the verified target is still written by ``Remember``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import py_trees

from behaviours import keys
from perception.geometry import box_to_world, near_any
from perception.memory import MemoryRecord, MemoryWriteError, SpatialMemory
from perception.params import require_count, require_fraction, require_non_negative, require_positive_finite
from perception.types import NamedSighting, Observation
from robot_api.robot import Robot


@dataclass
class _Place:
    """One class seen at one place: the running sums of its sightings."""

    label: str
    x: float
    y: float
    z: float
    hits: int
    score: float
    first: float
    last: float
    written: bool = False

    @property
    def point(self) -> tuple[float, float, float]:
        return self.x / self.hits, self.y / self.hits, self.z / self.hits

    def add(self, point: tuple[float, float, float], score: float, stamp: float) -> None:
        self.x, self.y, self.z = self.x + point[0], self.y + point[1], self.z + point[2]
        self.hits += 1
        self.score += score
        self.last = stamp


#: Camera positions this far apart (planar, metres) are two viewpoints of a named candidate.
DISTINCT_VIEW_M = 0.5


def lasted(place: _Place, min_hits: int, min_span_s: float) -> bool:
    """Whether a place's sightings are enough evidence to remember (frames and time both)."""
    return place.hits >= min_hits and place.last - place.first >= min_span_s


class NoteSightings(py_trees.behaviour.Behaviour):
    """Writes detector tracks that lasted and the VLM's names for candidates into spatial memory.

    Blackboard:
        reads ``/observation``, ``/detections``, ``/detector_calls`` (a new frame) and
        ``/vlm_named``; writes ``/memory_noted``.

    Parameters:
        memory: the spatial memory.
        robot: the robot (its clock stamps the records).
        label: the detector class of the mission's object (the class of what the VLM was asked about).
        min_hits: frames a class must be seen at one place to be remembered.
        min_span_s: robot seconds from its first to its last frame there (a flicker is not a track).
        same_place_m: sightings of one class this near (planar) are one place.
        min_score: detections below this score are not counted.
        frame: the frame of the world points (``"world"`` in simulation).

    Returns:
        RUNNING always: a watcher beside the search (a refused write is reported in the
        feedback and the store's ``write_errors``, and the mission goes on).
    """

    def __init__(self, memory: SpatialMemory, robot: Robot, label: str, min_hits: int = 5, min_span_s: float = 0.5,
                 same_place_m: float = 0.5, min_score: float = 0.35, frame: str = "world",
                 name: str = "NoteSightings") -> None:
        super().__init__(name=name)
        require_count("min_hits", min_hits, 1, name)
        require_non_negative("min_span_s", min_span_s, name)
        require_positive_finite("same_place_m", same_place_m, name)
        require_fraction("min_score", min_score, name)
        self.memory = memory
        self.robot = robot
        self.label = label
        self.min_hits = min_hits
        self.min_span_s = min_span_s
        self.same_place_m = same_place_m
        self.min_score = min_score
        self.frame = frame
        self._places: list[_Place] = []
        self._frame_seen = -1
        self._named_seen = 0
        self._named_written: list[NamedSighting] = []
        self.noted: list[MemoryRecord] = []
        self._refused: Optional[str] = None
        self.blackboard = self.attach_blackboard_client(name=name)
        for key in (keys.OBSERVATION, keys.DETECTIONS, keys.DETECTOR_CALLS, keys.VLM_NAMED):
            keys.register(self.blackboard, key)
        keys.register(self.blackboard, keys.MEMORY_NOTED, write=True)

    def setup(self, **kwargs) -> None:
        self.blackboard.set(keys.MEMORY_NOTED.name, (), overwrite=True)

    def _place_of(self, label: str, point: tuple[float, float, float]) -> Optional[_Place]:
        best, best_d = None, self.same_place_m
        for place in self._places:
            if place.label != label:
                continue
            px, py, _ = place.point
            d = math.hypot(point[0] - px, point[1] - py)
            if d <= best_d:
                best, best_d = place, d
        return best

    def _count_frame(self, observation: Observation, detections) -> None:
        for detection in detections:
            if detection.score < self.min_score:
                continue
            point = box_to_world(detection.box, observation.depth, observation.intrinsics, observation.camera_pose,
                                 label=detection.label)
            if point is None:
                continue
            point = (float(point[0]), float(point[1]), float(point[2]))
            place = self._place_of(detection.label, point)
            if place is None:
                self._places.append(_Place(detection.label, *point, hits=1, score=detection.score,
                                           first=observation.stamp, last=observation.stamp))
            else:
                place.add(point, detection.score, observation.stamp)

    def _already_named(self, sighting: NamedSighting, others: list[NamedSighting]) -> bool:
        """Whether ``others`` hold the same words for the same place from the same viewpoint (or
        one not known)."""
        for other in others:
            if other.words != sighting.words or not near_any(sighting.world_point, [other.world_point],
                                                             self.same_place_m):
                continue
            if (sighting.viewpoint is None or other.viewpoint is None
                    or near_any(sighting.viewpoint, [other.viewpoint], DISTINCT_VIEW_M)):
                return True
        return False

    def _new_rows(self) -> tuple[list[tuple], list[object], int]:
        rows, owners = [], []
        for place in self._places:
            if not place.written and lasted(place, self.min_hits, self.min_span_s):
                rows.append((place.label, place.label, place.point, place.last, "yolo",
                             min(1.0, place.score / place.hits), self.frame))
                owners.append(place)
        named: tuple[NamedSighting, ...] = tuple(keys.read(self.blackboard, keys.VLM_NAMED, ()))
        fresh: list[NamedSighting] = []
        for sighting in named[self._named_seen:]:
            if self._already_named(sighting, self._named_written + fresh):
                continue  # the same words for the same candidate from another viewpoint
            rows.append((self.label, sighting.words, sighting.world_point, sighting.stamp, "vlm_named",
                         sighting.confidence, self.frame))
            fresh.append(sighting)
        return rows, owners + fresh, len(named)

    def update(self) -> py_trees.common.Status:
        if self._refused is not None:
            return py_trees.common.Status.RUNNING  # one refusal is reported; a broken file is not retried every tick
        calls = keys.read(self.blackboard, keys.DETECTOR_CALLS, 0)
        observation = keys.read(self.blackboard, keys.OBSERVATION)
        if calls != self._frame_seen and observation is not None:
            self._frame_seen = calls
            self._count_frame(observation, keys.read(self.blackboard, keys.DETECTIONS, ()))
        rows, owners, named_seen = self._new_rows()
        if rows:
            try:
                stored = self.memory.remember_many(rows)
            except MemoryWriteError as error:
                self._refused = str(error)
                self.feedback_message = f"could not remember {len(rows)} sightings (noting stopped): {error}"
                return py_trees.common.Status.RUNNING
            for owner in owners:
                if isinstance(owner, _Place):
                    owner.written = True
                else:
                    self._named_written.append(owner)
            self.noted.extend(stored)
            self.blackboard.set(keys.MEMORY_NOTED.name, tuple(self.noted), overwrite=True)
            tiers = {source: sum(r.source == source for r in self.noted) for source in ("yolo", "vlm_named")}
            self.feedback_message = f"noted {tiers['yolo']} tracks, {tiers['vlm_named']} named by the VLM"
        self._named_seen = named_seen  # after a refused write the method returned above: nothing is skipped
        return py_trees.common.Status.RUNNING

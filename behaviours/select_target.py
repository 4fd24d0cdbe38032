"""SelectTarget: pick the target among the detections and keep it tracked (Kalman, filterpy).

Why: the detector reports every object of every class in every frame; the mission wants
*one* target, smoothed, and robust to a missed frame. This leaf chooses the best detection
of the target class, associates later detections with it (gating on the predicted box, so a
second ball does not steal the track), and publishes the filtered track with its world point.

A detection is the tracked object only if it is where that object is: near the predicted box
in the image and, when both have a world point (from depth, or without depth from the ground
plane), near the track's world point (within
``same_object_m``, plus ``max_target_speed_mps`` for every second since it was last seen).
Two balls a few pixels apart in the image are metres apart in the world, so a missed frame
hands the track to neither: it coasts instead of taking up the other ball, whose verdict
would then be filed under the first one's place.

Two inputs from the VLM shape the choice: candidates near a world point the VLM rejected are
never selected again (and a track that turns out to sit on one is dropped), and with
``require_sighting`` a track may only start on a candidate near the VLM's latest sighting
(the VLM says *which* ball); with ``prefer_sighting`` (the parallel and adaptive patterns) a
candidate near the latest sighting is taken before any other, and without one near it the
best candidate is taken as the sequential pattern takes it, to be judged by the VLM on the
way in: the VLM looks at a frame every few seconds and can miss the ball in the one frame it
saw, where the detector sees it in every frame. While a memory-first
mission searches locally (``/local_search``), a track may only start near the remembered
place, which stands in for a sighting: it ignores the other balls in view, but notes where
they were (``/passed_candidates``, once seen in :data:`PASSED_FRAMES` frames), so that the full
search, if the place turns out empty, looks at them first. Afterwards, a
candidate at a place memory knows holds something else (``/doubted_places``:
``behaviours.remembered_doubt``) is taken up only when no other is in view, and while the
search defers doubts (``/doubts_deferred``: its first pass, at most half its budget) not at
all where the doubt is firm (``/firm_doubts``): it is noted (``/deferred_candidates``) and
looked at once they are released, unless the VLM's latest sighting is there. Without that,
a known distractor alone in view cost two questions and an approach while the moved target
stood unseen elsewhere.
"""

from __future__ import annotations

from typing import Optional, Sequence

import py_trees

from behaviours import keys
from perception.geometry import box_to_world, near_any
from perception.latency import timed
from perception.params import require_fraction, require_non_negative, require_positive_finite
from perception.tracker import BoxTracker
from perception.types import Detection, Observation, TargetTrack


def best_candidate(detections: Sequence[Detection], label: str, min_score: float) -> Optional[Detection]:
    """The detection to start a track on: the target class, highest score, then largest box."""
    candidates = [d for d in detections if d.label == label and d.score >= min_score]
    if not candidates:
        return None
    return max(candidates, key=lambda d: (d.score, d.box.area))


#: Frames a candidate passed by during a local search must be seen in to be noted: one frame's
#: box may be a detector's false positive.
PASSED_FRAMES = 3


def note_passed(passed: list[list], point: Sequence[float], same_m: float) -> None:
    """Counts one more frame of the candidate at ``point`` in ``passed`` (``[point, frames]``
    entries, one per place: a point within ``same_m`` of an entry's is that entry's, and moves it)."""
    for entry in passed:
        if near_any(point, [entry[0]], same_m):
            entry[0] = tuple(float(v) for v in point)
            entry[1] += 1
            return
    passed.append([tuple(float(v) for v in point), 1])


#: A detection and its world point (None where the box has no valid depth), or ``(None, None)``.
Candidate = tuple[Optional[Detection], Optional[tuple[float, float, float]]]


def camera_xy(observation: Observation) -> Optional[tuple[float, float]]:
    """The camera's planar position for a frame (None where the frame has no camera pose)."""
    pose = observation.camera_pose
    return None if pose is None else (float(pose.position[0]), float(pose.position[1]))


class SelectTarget(py_trees.behaviour.Behaviour):
    """Tracks the best detection of ``target_class`` through the frames.

    Blackboard:
        reads ``/observation``, ``/detections``, ``/rejected_points``, ``/empty_sightings``, ``/vlm_sighting``,
        ``/local_search``, ``/doubted_places``, ``/firm_doubts``, ``/doubts_deferred``; writes ``/target_track``,
        ``/passed_candidates``, ``/deferred_candidates``.

    Parameters:
        target_class: the detector class of the target (e.g. ``"sports ball"``).
        min_score: detections scoring below this are ignored.
        max_coast_s: robot seconds the track survives without a matching detection.
        exclusion_radius_m: candidates this close to a rejected point are ignored.
        require_sighting: only start a track near the VLM's latest sighting.
        prefer_sighting: start a track near the VLM's latest sighting when a candidate is near
            it, else on the best candidate (ignored with ``require_sighting``).
        sighting_radius_m: how near counts, metres.
        same_object_m: a detection farther than this from the track's world point is
            another object (the radius within which the opinion ledger and the rejected
            points also take two places for one).
        max_target_speed_mps: how fast the target may move: the gate grows by this much per
            second since the track was last updated.
        ledger: the pattern's opinions (``perception.vlm.opinions.OpinionLedger``, or None): a
            candidate it is looking at again after its rejection is not held against
            (``keys.read_judged_places``).

    Setup:
        ``monitor`` (optional): gets each tick's wall milliseconds as ``tracker``.

    Returns:
        SUCCESS every tick; whether a target exists is ``/target_track`` (see ``HaveTarget``).
    """

    def __init__(self, target_class: str, min_score: float = 0.35, max_coast_s: float = 2.0,
                 exclusion_radius_m: float = 0.5, require_sighting: bool = False, prefer_sighting: bool = False,
                 sighting_radius_m: float = 0.8,
                 same_object_m: float = 0.5, max_target_speed_mps: float = 1.0, ledger=None,
                 name: str = "SelectTarget") -> None:
        super().__init__(name=name)
        if not target_class:
            raise ValueError("SelectTarget needs a non-empty target_class")
        require_fraction("min_score", min_score, "SelectTarget")
        self.target_class = target_class
        self.min_score = min_score
        self.tracker = BoxTracker(max_coast_s=max_coast_s)
        self.exclusion_radius_m = exclusion_radius_m
        self.require_sighting = require_sighting
        self.prefer_sighting = prefer_sighting and not require_sighting
        self.sighting_radius_m = sighting_radius_m
        self.same_object_m = require_positive_finite("same_object_m", same_object_m, "SelectTarget")
        self.max_target_speed_mps = require_non_negative("max_target_speed_mps", max_target_speed_mps, "SelectTarget")
        self.ledger = ledger
        self._track_id = 0
        self._last_frame = -float("inf")
        self._world_point: Optional[tuple[float, float, float]] = None
        self._object_id = ""
        self._passed: list[list] = []  # [world point, frames] of candidates a local search passed by
        self._deferred: list[list] = []  # [world point, frames] of doubted candidates passed by meanwhile
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.OBSERVATION)
        keys.register(self.blackboard, keys.DETECTIONS)
        for key in keys.JUDGED_PLACES:
            keys.register(self.blackboard, key)
        keys.register(self.blackboard, keys.VLM_SIGHTING)
        keys.register(self.blackboard, keys.LOCAL_SEARCH)
        keys.register(self.blackboard, keys.DOUBTED_PLACES)
        keys.register(self.blackboard, keys.TARGET_TRACK, write=True)
        keys.register(self.blackboard, keys.DOUBTS_DEFERRED)
        keys.register(self.blackboard, keys.FIRM_DOUBTS)
        keys.register(self.blackboard, keys.PASSED_CANDIDATES, write=True)
        keys.register(self.blackboard, keys.DEFERRED_CANDIDATES, write=True)

    def new_run(self) -> None:
        # No track survives into a new run of the pattern; track ids go on counting, so a
        # verdict on a track of the last run is never read as one on a track of this one.
        self.tracker.reset()
        self._last_frame = -float("inf")
        self._world_point = None
        self._object_id = ""

    def setup(self, **kwargs) -> None:
        self.monitor = kwargs.get("monitor")
        self.blackboard.set(keys.TARGET_TRACK.name, None, overwrite=True)
        self.blackboard.set(keys.PASSED_CANDIDATES.name, (), overwrite=True)
        self.blackboard.set(keys.DEFERRED_CANDIDATES.name, (), overwrite=True)
        self._passed = []
        self._deferred = []

    def _point_of(self, detection: Detection, observation: Observation) -> Optional[tuple[float, float, float]]:
        # Without depth (observation.depth is None) the point is the ground plane's, checked
        # against the class's known size where it has one (perception.geometry.monocular_point).
        point = box_to_world(detection.box, observation.depth, observation.intrinsics, observation.camera_pose,
                             label=detection.label)
        return None if point is None else (float(point[0]), float(point[1]), float(point[2]))

    def _new_candidate(self, detections: Sequence[Detection], observation: Observation) -> Candidate:
        rejected = keys.read_judged_places(self.blackboard, self.ledger, camera_xy(observation))
        sighting = keys.read(self.blackboard, keys.VLM_SIGHTING)
        local = keys.read(self.blackboard, keys.LOCAL_SEARCH)
        doubted = tuple(keys.read(self.blackboard, keys.DOUBTED_PLACES, ()))
        sighted = () if sighting is None or sighting.world_point is None else (sighting.world_point,)
        firm = tuple(keys.read(self.blackboard, keys.FIRM_DOUBTS, ()))
        deferring = bool(firm) and local is None and bool(keys.read(self.blackboard, keys.DOUBTS_DEFERRED, False))
        need_sighting = self.require_sighting and local is None
        if need_sighting and (sighting is None or sighting.world_point is None):
            return None, None
        candidates = [d for d in detections if d.label == self.target_class and d.score >= self.min_score]
        allowed, points = [], {}
        for det in candidates:
            point = self._point_of(det, observation)
            if near_any(point, rejected, self.exclusion_radius_m):
                continue
            if need_sighting and not near_any(point, [sighting.world_point], self.sighting_radius_m):
                continue
            if local is not None and not local.holds(point):
                if point is not None:
                    self._note(self._passed, keys.PASSED_CANDIDATES, point)
                continue
            if (deferring and near_any(point, firm, self.exclusion_radius_m)
                    and not near_any(point, sighted, self.sighting_radius_m)):
                self._note(self._deferred, keys.DEFERRED_CANDIDATES, point)
                continue
            allowed.append(det)
            points[id(det)] = point
        if doubted and local is None:  # any other candidate before one memory knows is something else
            allowed = [d for d in allowed if not near_any(points[id(d)], doubted, self.exclusion_radius_m)] or allowed
        if self.prefer_sighting and local is None and sighting is not None and sighting.world_point is not None:
            near = [d for d in allowed if near_any(points[id(d)], [sighting.world_point], self.sighting_radius_m)]
            allowed = near or allowed
        best = best_candidate(allowed, self.target_class, self.min_score)
        return (None, None) if best is None else (best, points[id(best)])

    def _note(self, entries: list[list], key: keys.Key, point: Sequence[float]) -> None:
        """Counts a frame of the candidate at ``point`` passed by, and publishes on ``key`` those seen enough."""
        note_passed(entries, point, self.same_object_m)
        noted = tuple(p for p, frames in entries if frames >= PASSED_FRAMES)
        if noted:
            self.blackboard.set(key.name, noted, overwrite=True)

    def _measurement(self, detections: Sequence[Detection], observation: Observation) -> Candidate:
        """The detection that continues the track (or starts one), with its world point."""
        stamp = observation.stamp
        if not self.tracker.active:
            return self._new_candidate(detections, observation)
        predicted = self.tracker.predicted_box(stamp)
        assert predicted is not None
        matching = [d for d in detections if d.label == self.target_class and d.score >= self.min_score
                    and self.tracker.matches(d.box, stamp, predicted)]
        pu, pv = predicted.center
        matching.sort(key=lambda d: (d.box.center[0] - pu) ** 2 + (d.box.center[1] - pv) ** 2)
        gate_m = self.same_object_m + self.max_target_speed_mps * max(0.0, stamp - self.tracker.last_update)
        for det in matching:
            point = self._point_of(det, observation)
            if point is None or self._world_point is None or near_any(point, [self._world_point], gate_m):
                return det, point
        return None, None

    def update(self) -> py_trees.common.Status:
        # The monitor comes from setup(monitor=...); timing only, it decides nothing.
        return timed(getattr(self, "monitor", None), "tracker", self._update)

    def _update(self) -> py_trees.common.Status:
        observation: Optional[Observation] = keys.read(self.blackboard, keys.OBSERVATION)
        if observation is None or observation.stamp <= self._last_frame:
            return py_trees.common.Status.SUCCESS
        self._last_frame = observation.stamp
        detections = keys.read(self.blackboard, keys.DETECTIONS, ())
        rejected = keys.read_judged_places(self.blackboard, self.ledger, camera_xy(observation))
        if self.tracker.active and near_any(self._world_point, rejected, self.exclusion_radius_m):
            self.tracker.reset()  # the VLM rejected what we were tracking
        measurement, point = self._measurement(detections, observation)
        was_active = self.tracker.active
        box = self.tracker.step(observation.stamp, measurement.box if measurement else None)
        if box is None:
            self._world_point = None
            self.blackboard.set(keys.TARGET_TRACK.name, None, overwrite=True)
            self.feedback_message = "no target"
            return py_trees.common.Status.SUCCESS
        if not was_active:
            self._world_point = None
            self._track_id += 1
        if measurement is not None:
            self._object_id = measurement.object_id
            if point is not None:
                self._world_point = point
        track = TargetTrack(label=self.target_class, box=box, stamp=observation.stamp,
                            last_seen=self.tracker.last_update, hits=self.tracker.hits,
                            image_size=(observation.intrinsics.width, observation.intrinsics.height),
                            world_point=self._world_point, object_id=self._object_id, track_id=self._track_id)
        self.blackboard.set(keys.TARGET_TRACK.name, track, overwrite=True)
        self.feedback_message = f"tracking {self.target_class} ({track.hits} hits)"
        return py_trees.common.Status.SUCCESS

"""LocateWithVlm: ask the VLM, at a slow rate, where the described object is.

Why: the VLM is the only sensor that understands "the red ball". It is slow, so this leaf
runs like a perception leaf beside the fast detector: it submits a locate question about the
current frame at most every ``1 / rate_hz`` robot seconds, keeps that frame's depth and pose,
and when the answer arrives (seconds later) turns the box into a world point *in that
frame*. An answer is used only if it passes the parser's schema checks and a depth grounding
check (something must stand in the box: a hallucinated box on bare floor or wall is
rejected), and only if it is not at a place the mission already rejected (a refused
candidate, or a sighting found empty on arrival). The latest good answer is ``/vlm_sighting``.

On a robot without depth the grounding check is geometry alone
(``perception.geometry.monocular_grounding``: the box's bottom edge must meet the floor within
range, and an object filling it must be of a plausible height) and the world point is the
ground plane's; a hallucinated box that sits on the floor can then get through, to be judged
empty on arrival (``ApproachSighting``) or refused by the verification.
"""

from __future__ import annotations

import math
from typing import Optional

import py_trees

from behaviours import keys
from perception.geometry import box_grounding, box_to_world, near_any
from perception.obstacles import clearance_limit, monocular_max_vx
from perception.params import require_positive_finite
from perception.types import Observation, VlmSighting
from perception.vlm.client import Vlm
from perception.vlm.pending import PendingAnswer
from robot_api.robot import Robot


class LocateWithVlm(py_trees.behaviour.Behaviour):
    """Keeps a VLM locate request in flight at a bounded rate and publishes grounded sightings.

    Blackboard:
        reads ``/target_track`` (with ``pause_while_tracking``), ``/rejected_points``, ``/empty_sightings``; writes
        ``/vlm_sighting``, ``/vlm_frame_clearance`` (whether the frame asked about has depth).

    Parameters:
        robot: the robot (clock and camera).
        vlm: the VLM client.
        query: what to find ("red ball").
        rate_hz: at most this many requests per robot second.
        pause_while_tracking: ask nothing while a target is tracked (saves VLM calls during
            an approach that YOLO already serves).
        sighting_ttl_s: a sighting older than this is dropped.
        rejected_radius_m: a sighting this close to a rejected point is not published.
        ledger: the pattern's opinions (``perception.vlm.opinions.OpinionLedger``, or None): a
            candidate it is looking at again after its rejection is not held against
            (``keys.read_judged_places``).

    Returns:
        SUCCESS every tick (it never blocks the tree); rejections are counted by the client.
    """

    def __init__(self, robot: Robot, vlm: Vlm, query: str, rate_hz: float = 0.3,
                 pause_while_tracking: bool = True, sighting_ttl_s: float = 30.0, rejected_radius_m: float = 0.5,
                 ledger=None, name: str = "LocateWithVlm") -> None:
        super().__init__(name=name)
        if not query.strip():
            raise ValueError("LocateWithVlm needs a non-empty query")
        require_positive_finite("rate_hz", rate_hz, "LocateWithVlm")
        monocular_max_vx(robot)  # a robot's bad monocular cap is refused here, not mid-run
        self.robot = robot
        self.vlm = vlm
        self.query = query
        self.period = 1.0 / rate_hz
        self.pause_while_tracking = pause_while_tracking
        self.sighting_ttl_s = sighting_ttl_s
        self.rejected_radius_m = rejected_radius_m
        self.ledger = ledger
        self._pending: Optional[PendingAnswer] = None
        self._frame: Optional[Observation] = None
        self._last_submit = -math.inf
        self.grounding_rejections = 0
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.TARGET_TRACK)
        for key in keys.JUDGED_PLACES:
            keys.register(self.blackboard, key)
        keys.register(self.blackboard, keys.VLM_SIGHTING, write=True)
        keys.register(self.blackboard, keys.VLM_CLEARANCE, write=True)

    def new_run(self) -> None:
        # A new run of the pattern may ask at once (a request in flight was cancelled when the
        # last run was stopped); the latest sighting on the blackboard is the mission's.
        self._last_submit = -math.inf

    def setup(self, **kwargs) -> None:
        self.blackboard.set(keys.VLM_SIGHTING.name, None, overwrite=True)

    def _handle(self, answer, frame: Observation) -> None:
        if answer.rejected:
            self.feedback_message = f"rejected: {answer.rejected}"
            return
        if not answer.found:
            self.feedback_message = f"VLM: no {self.query} in view"
            return
        depth = frame.depth
        grounded, why = box_grounding(depth, answer.box, frame.intrinsics, frame.camera_pose)
        if not grounded:
            self.grounding_rejections += 1
            self.vlm.stats.reject(f"grounding: {why}")
            self.feedback_message = f"rejected: {why}"
            return
        point = box_to_world(answer.box, depth, frame.intrinsics, frame.camera_pose)
        world = None if point is None else (float(point[0]), float(point[1]), float(point[2]))
        if near_any(world, keys.read_judged_places(self.blackboard, self.ledger), self.rejected_radius_m):
            self.feedback_message = "VLM sees it at a place already rejected"
            return
        self.blackboard.set(keys.VLM_SIGHTING.name, VlmSighting(self.query, answer.box, frame.stamp, world,
                                                                     frame.camera_pose),
                            overwrite=True)
        self.feedback_message = f"VLM sees {self.query} at t={frame.stamp:.1f}s"

    def update(self) -> py_trees.common.Status:
        now = self.robot.now()
        sighting = keys.read(self.blackboard, keys.VLM_SIGHTING)
        if sighting is not None and (now - sighting.stamp > self.sighting_ttl_s or near_any(
                sighting.world_point, keys.read_judged_places(self.blackboard, self.ledger), self.rejected_radius_m)):
            self.blackboard.set(keys.VLM_SIGHTING.name, None, overwrite=True)
        if self._pending is not None:
            answer = self._pending.poll()
            if answer is None:
                return py_trees.common.Status.SUCCESS
            frame, self._pending, self._frame = self._frame, None, None
            assert frame is not None
            self._handle(answer, frame)
        tracking = keys.read(self.blackboard, keys.TARGET_TRACK) is not None
        if (self.pause_while_tracking and tracking) or now - self._last_submit < self.period - 1e-6:
            return py_trees.common.Status.SUCCESS
        frame = self.robot.observe()
        frame.depth  # keep this frame's depth (None without depth): the answer will refer to it
        self.blackboard.set(keys.VLM_CLEARANCE.name, clearance_limit(frame, self.robot), overwrite=True)
        self._pending = self.vlm.locate(frame.rgb, self.query)
        self._frame = frame
        self._last_submit = now
        self.feedback_message = f"asked: where is {self.query}?"
        return py_trees.common.Status.SUCCESS

    def terminate(self, new_status: py_trees.common.Status) -> None:
        if new_status == py_trees.common.Status.INVALID and self._pending is not None:
            self._pending.cancel()
            self._pending, self._frame = None, None

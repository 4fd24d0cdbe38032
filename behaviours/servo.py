"""ServoToTarget: the Kalman-smoothed PD visual servo, with a watchdog.

Why: approaching is closed-loop on what the camera sees, not on a map. The leaf turns the
tracked box into a bearing error and the depth-derived world point into a range error, runs
the pure PD law (``perception.control``) and commands the robot. If the target has not been
seen for ``watchdog_s`` robot seconds it commands zero velocity and forgets the derivative
history, so a stale error never drives the robot and a reacquired target does not kick.

Obstacles between the robot and the target (from the depth image: points 5-60 cm above the
floor in the robot's corridor, nearer than the target) cap the forward speed so the robot
never drives into them; when one blocks the way the leaf turns towards the freer side and
drives a short detour, after which the servo (or, if the target was lost meanwhile, the
search) takes over again. Without depth (a monocular robot) the range comes from the ground
plane (``perception.geometry.monocular_point``, through the track's world point) and, with
no clearance to go by, the obstacle rule holds the forward speed to the robot's
``monocular_max_vx`` (``perception.obstacles.Detour``).

Nonsense never moves the robot. A non-finite pose or world point stops it (zero, PD history
and detour dropped): the range is then unknown, and the box area is not asked to stand in
for it. A box that is not one to act on (:func:`perception.control.box_in_image`) or a range
that is not finite and positive gives the law no error, hence a zero command; a detour
already under way, steered by depth and not by the box, runs on.

A robot that cannot get closer is as close as it gets. Near the stop distance the law's
command is a creep, and a cup beside the target (or a wheel against a crate's foot) can hold
the base where it is, a few centimetres short, for as long as the mission lasts. So once the
target is within :data:`BLOCKED_BAND_M` of the stop distance and the base has not moved
(``perception.obstacles.HeldWatch``) in :data:`BLOCKED_S` while commanded forward, the leaf succeeds ("as
close as it gets"), and keeps succeeding while the robot stands there on the same target, so
that what follows (the close-up verification) gets its turn.
"""

from __future__ import annotations

import math
from typing import Optional

import py_trees

from behaviours import keys
from perception.control import ServoError, ServoGains, pd_law, servo_error
from perception.latency import timed
from perception.obstacles import HELD_S, Detour, HeldWatch
from perception.params import require_positive_finite
from perception.types import Observation, TargetTrack, Twist
from robot_api.mux import command_out
from robot_api.robot import Robot

#: How near the stop distance (range error, metres) a blocked approach counts as arrived.
BLOCKED_BAND_M = 0.3
#: Robot seconds without progress, commanded forward, that mean blocked (``perception.obstacles.HeldWatch``).
BLOCKED_S = HELD_S


class ServoToTarget(py_trees.behaviour.Behaviour):
    """Drives towards the tracked target until something above pre-empts it.

    Blackboard:
        reads ``/target_track``, ``/observation`` (for the intrinsics).

    Parameters:
        robot: the robot to command.
        gains: PD gains, deadzones and clamps (defaults: 0.4 m/s, 1.0 rad/s).
        stop_distance_m: desired planar distance from the base to the target's surface.
        watchdog_s: robot seconds without a fresh detection before commanding zero.
        clearance_m: an obstacle nearer than this ahead blocks the way.
        robot_half_width_m: half the corridor the robot sweeps.

    Setup:
        ``monitor`` (optional): gets each tick's wall milliseconds as ``servo``.

    Returns:
        RUNNING while approaching (a ``TargetClose`` condition above it decides when it is
        done); SUCCESS while blocked within ``BLOCKED_BAND_M`` of the stop distance (see the
        module docstring);
        ``terminate()`` commands zero velocity. A track whose box is not one to act on
        (non-finite, under a pixel, larger than its frame, centred outside it, or measured
        in a frame the intrinsics do not describe), a non-finite pose or world point, or a
        range that is not positive commands zero; bad gains or limits are refused here, at
        construction (``ValueError``).
    """

    def __init__(self, robot: Robot, gains: Optional[ServoGains] = None, stop_distance_m: float = 0.65,
                 watchdog_s: float = 1.0, clearance_m: float = 0.5, robot_half_width_m: float = 0.3,
                 name: str = "ServoToTarget") -> None:
        super().__init__(name=name)
        for label, value in (("stop_distance_m", stop_distance_m), ("watchdog_s", watchdog_s),
                             ("robot_half_width_m", robot_half_width_m)):
            require_positive_finite(label, value, "ServoToTarget")
        if gains is not None and not isinstance(gains, ServoGains):
            raise TypeError(f"ServoToTarget gains must be ServoGains (validated limits), got {type(gains).__name__}")
        self.robot = robot
        self._out = command_out(robot)  # the mux's mission input
        self.gains = gains or ServoGains()
        self.stop_distance_m = stop_distance_m
        self.watchdog_s = watchdog_s
        self._previous: Optional[ServoError] = None
        self._previous_stamp = 0.0
        self._previous_range = 0.0
        self._command = Twist.zero()
        self.watchdog_trips = 0
        #: Whether the approach makes progress; and where it was found blocked: (track id, x, y),
        #: kept across runs of the leaf.
        self._held = HeldWatch()
        self._blocked: Optional[tuple[int, float, float]] = None
        self.detour = Detour.for_limits(self.gains.max_vx, self.gains.max_wz, clearance_m, robot_half_width_m)
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.TARGET_TRACK)
        keys.register(self.blackboard, keys.OBSERVATION)

    def setup(self, **kwargs) -> None:
        self.monitor = kwargs.get("monitor")

    def initialise(self) -> None:
        self._previous = None
        self._command = Twist.zero()
        self._held.reset()
        self.detour.reset()

    def new_run(self) -> None:
        self._blocked = None  # a new run of the pattern has found nothing blocked yet

    def _still_blocked(self, track: TargetTrack, x: float, y: float) -> bool:
        """Whether the robot stands where it was found blocked, on the same target."""
        if self._blocked is None:
            return False
        track_id, bx, by = self._blocked
        if track_id == track.track_id and math.hypot(x - bx, y - by) <= 0.05:
            return True
        self._blocked = None
        return False

    def _blocked_now(self, track: TargetTrack, error: ServoError, x: float, y: float, now: float) -> bool:
        """Tracks progress; True once blocked near the stop distance (see the module docstring)."""
        pushing = self._command.vx > 0.0 and 0.0 < error.range <= BLOCKED_BAND_M
        if not self._held.held(x, y, now, pushing):
            return False
        self._blocked = (track.track_id, x, y)
        return True

    def _reset(self, reason: str) -> None:
        if self._previous is not None or not self._command.is_zero():
            self.watchdog_trips += 1
        self._stop(reason)

    def _stop(self, reason: str) -> None:
        self._previous = None
        self._command = Twist.zero()
        self.detour.reset()  # standing still is not being stuck
        self._out.publish(self._command)
        self.feedback_message = reason

    def update(self) -> py_trees.common.Status:
        # The monitor comes from setup(monitor=...); timing only, it decides nothing.
        return timed(getattr(self, "monitor", None), "servo", self._update)

    def _update(self) -> py_trees.common.Status:
        track: Optional[TargetTrack] = keys.read(self.blackboard, keys.TARGET_TRACK)
        observation: Optional[Observation] = keys.read(self.blackboard, keys.OBSERVATION)
        now = self.robot.now()
        if track is None or observation is None:
            self._reset("watchdog: no target")
            return py_trees.common.Status.RUNNING
        unseen = now - track.last_seen
        if unseen > self.watchdog_s and not self.detour.engaged(now):
            self._reset(f"watchdog: target unseen for {unseen:.1f}s")
            return py_trees.common.Status.RUNNING
        pose = self.robot.pose()
        if not all(math.isfinite(v) for v in (pose.x, pose.y, pose.yaw)):
            self._stop("servo: non-finite pose, stopped")
            return py_trees.common.Status.RUNNING
        if track.world_point is not None and not all(math.isfinite(v) for v in track.world_point):
            self._stop("servo: non-finite target point, stopped")
            return py_trees.common.Status.RUNNING
        if self._still_blocked(track, pose.x, pose.y):
            self._stop(f"as close as it gets: blocked {self._previous_range:+.2f} m short")
            return py_trees.common.Status.SUCCESS
        if self._previous is None or track.stamp > self._previous_stamp:
            range_m = None
            if track.world_point is not None:
                range_m = pose.distance_to(track.world_point[0], track.world_point[1])
            error = servo_error(track.box, observation.intrinsics, self.stop_distance_m, range_m,
                                image_size=track.image_size)
            dt = track.stamp - self._previous_stamp if self._previous is not None else 0.0
            self._command = pd_law(error, self._previous, dt, self.gains)
            self._previous, self._previous_stamp = error, track.stamp
            self._previous_range = error.range
            if range_m is not None and self._blocked_now(track, error, pose.x, pose.y, now):
                self._stop(f"as close as it gets: blocked {error.range:+.2f} m short")
                return py_trees.common.Status.SUCCESS
            self.feedback_message = (f"bearing {math.degrees(error.bearing):+.1f} deg, range err "
                                     f"{error.range:+.2f} m -> vx {self._command.vx:+.2f} wz {self._command.wz:+.2f}")
        command = self._command
        if command.vx > 0.0 or self.detour.engaged(now):
            ignore = None if track.world_point is None else (track.world_point[0], track.world_point[1])
            clearance, side = self.detour.clearance(self.robot, ignore_near=ignore, pose=pose)
            command, note = self.detour.steer(now, clearance, side, command, (pose.x, pose.y))
            if note:
                self._previous = None  # the PD history is meaningless across a detour
                self.feedback_message = note
        self._out.publish(command)
        return py_trees.common.Status.RUNNING

    def terminate(self, new_status: py_trees.common.Status) -> None:
        self._out.publish(Twist.zero())
        self._previous = None

"""Obstacle avoidance shared by every leaf that drives: what is in the way, and the rule's state.

Why one place: driving to a vantage point, servoing on a target and going to a VLM sighting
all meet the same crates and suitcases. The rule itself (turn away while blocked, then
detour; back up when stuck) is a pure function, :func:`detour_step`, so it can be tested
without a robot. The rest of this module feeds it: the depth image becomes obstacle points
(5-60 cm above the floor) and a corridor clearance, and :class:`Detour` keeps the rule's
state between one leaf's ticks.

Cost: the depth image of a frame is read and turned into obstacle points once, whichever
leaves ask (servo, DriveTo: see :func:`frame_obstacles`), through pixel rays computed once
per camera; a tick that brings no new frame costs no depth work at all.

Without depth (a monocular robot) there are no obstacle points, so the rule sees a clear
way it cannot vouch for. Every leaf that drives through a :class:`Detour` (the servo,
``DriveTo``, ``ApproachSighting``) then has its forward speed capped by it at the robot's
``monocular_max_vx`` (:func:`monocular_max_vx`, default :data:`MONOCULAR_MAX_VX`), and
:func:`clearance_limit` states the fact for the run's summary. The stuck rule (back up when
commanded forward without moving) still runs: it reads odometry, not depth.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass, replace
from typing import Any, Optional, Protocol

import numpy as np

from perception.params import require_positive_finite
from perception.types import CameraIntrinsics, Observation, Pose2D, Twist

#: Pixel stride of the obstacle points, the range beyond which depth is not trusted, and the
#: band above the floor where a point is an obstacle (the floor itself and things above the
#: robot are not), as in ``perception.geometry.depth_to_points`` / ``corridor_clearance``.
POINT_STRIDE = 4
MAX_RANGE_M = 8.0
MIN_HEIGHT_M = 0.05
MAX_HEIGHT_M = 0.6

#: Forward speed (m/s) a driving leaf never exceeds on frames without depth, unless the robot
#: says otherwise with a ``monocular_max_vx`` attribute (see ``robot_api.robot``). Why 0.25 m/s:
#: with no clearance what stops the robot is its stuck rule and a person watching; at half the
#: servo's and DriveTo's own limits it bumps rather than rams, and a mission process that dies
#: leaves it 0.125 m before a 500 ms command timeout (the Pupper's mux) stops it.
MONOCULAR_MAX_VX = 0.25

@dataclass(frozen=True)
class DetourRule:
    """The settings of the obstacle rule (see :func:`detour_step`).

    Args:
        clearance_m: an obstacle nearer than this ahead blocks the way.
        turn_rate: yaw rate while turning away, rad/s.
        detour_speed: forward speed of the detour, m/s.
        detour_s: how long the detour drives, robot seconds.
        half_width_m: half the robot's swept corridor.
        stuck_s: robot seconds of forward command without 3 cm of progress that count as stuck.
        backup_s: how long a stuck robot backs up, then turns, robot seconds.
    """

    clearance_m: float = 0.55
    turn_rate: float = 0.6
    detour_speed: float = 0.25
    detour_s: float = 1.5
    half_width_m: float = 0.3
    stuck_s: float = 2.0
    backup_s: float = 1.0

    #: The detour of a driving leaf turns and drives at this share of the leaf's own limits.
    SHARE_OF_LIMITS = 0.6

    def __post_init__(self) -> None:
        require_positive_finite("clearance_m", self.clearance_m, "DetourRule")

    @classmethod
    def for_limits(cls, max_speed: float, max_yaw_rate: float, clearance_m: float,
                   half_width_m: float = 0.3) -> "DetourRule":
        """The rule a driving leaf with these speed limits uses: its detour turns and drives at
        ``SHARE_OF_LIMITS`` of them (slow enough to see round a corner, fast enough to get past)."""
        return cls(clearance_m=clearance_m, turn_rate=cls.SHARE_OF_LIMITS * max_yaw_rate,
                   detour_speed=cls.SHARE_OF_LIMITS * max_speed, half_width_m=half_width_m)


@dataclass(frozen=True)
class DetourState:
    """What the obstacle rule remembers between ticks (robot-clock times; ``-inf``: not set).

    Args:
        blocked: turning in place away from an obstacle.
        until: end of the straight detour.
        backup_until: end of the stuck robot's backing up.
        turn_until: end of the stuck robot's turn after backing up.
        turn_side: +1 left, -1 right: where the stuck robot turns.
        progress: ``(time, x, y)`` of the last 3 cm of progress while driving forward.
        recoveries: how many times the robot was found stuck.
    """

    blocked: bool = False
    until: float = -math.inf
    backup_until: float = -math.inf
    turn_until: float = -math.inf
    turn_side: float = 1.0
    progress: Optional[tuple[float, float, float]] = None
    recoveries: int = 0

    def engaged(self, now: float) -> bool:
        """Whether the rule is steering now (backing up, turning away, or on its detour)."""
        return self.blocked or now < self.until or now < self.backup_until or now < self.turn_until


def _progress(state: DetourState, rule: DetourRule, now: float, position: Optional[tuple[float, float]],
              driving: bool) -> tuple[Optional[tuple[float, float, float]], bool]:
    """``(progress, stuck)``: the updated progress mark and whether the robot is stuck."""
    if position is None or not driving:
        return None, False
    mark = state.progress
    if mark is None or math.hypot(position[0] - mark[1], position[1] - mark[2]) > 0.03:
        return (now, position[0], position[1]), False
    return mark, now - mark[0] > rule.stuck_s


def detour_step(state: DetourState, rule: DetourRule, now: float, clearance: float, free_side: float,
                wanted: Twist, position: Optional[tuple[float, float]] = None
                ) -> tuple[DetourState, Twist, str]:
    """The obstacle rule for one tick: ``wanted`` unless an obstacle is in the way.

    If an obstacle is nearer than ``rule.clearance_m`` ahead, turn in place towards the freer
    side until the corridor is clear, then drive straight for ``detour_s``; otherwise the
    command goes through, its forward speed capped so the robot stops ``clearance_m`` short of
    what is ahead. A robot told to drive forward that has not moved 3 cm for ``stuck_s`` backs
    up for ``backup_s`` (like Nav2's back-up recovery), turns towards the freer side for as
    long, and drives its detour.

    Args:
        state: what the rule remembered from the last tick (``DetourState()`` to start).
        rule: the settings.
        now: robot time.
        clearance: free distance ahead (``inf`` when clear).
        free_side: +1 to turn left around the obstacle, -1 right.
        wanted: the leaf's own command.
        position: the robot's odometry ``(x, y)``, for stuck detection (None: off).

    Returns:
        ``(state, command, note)``: the state for the next tick, the command to send, and a
        note for people (empty when ``wanted`` went through).
    """
    backing_up = Twist(-0.5 * rule.detour_speed, 0.0)
    if now < state.backup_until:
        # What backing up revealed decides the turn.
        return replace(state, turn_side=free_side), backing_up, "stuck: backing up"
    if state.backup_until > -math.inf:
        state = replace(state, backup_until=-math.inf, turn_until=now + rule.backup_s)
    if now < state.turn_until:
        return state, Twist(0.0, state.turn_side * rule.turn_rate), "stuck: turning away"
    if state.turn_until > -math.inf:
        state = replace(state, turn_until=-math.inf, until=now + rule.detour_s)
    driving = wanted.vx > 0.05 or (now < state.until and not state.blocked)
    progress, stuck = _progress(state, rule, now, position, driving)
    state = replace(state, progress=progress)
    if stuck:
        state = replace(state, recoveries=state.recoveries + 1, progress=None, until=-math.inf,
                        backup_until=now + rule.backup_s)
        return state, backing_up, "stuck: backing up"
    if now < state.until:
        if clearance < rule.clearance_m:
            state = replace(state, until=-math.inf)  # blocked again mid-detour: turn again
        else:
            return state, Twist(rule.detour_speed, 0.0), "detour around an obstacle"
    if (wanted.vx > 0.0 or state.blocked) and clearance < rule.clearance_m:
        return (replace(state, blocked=True), Twist(0.0, free_side * rule.turn_rate),
                f"obstacle {clearance:.2f} m ahead, turning away")
    if state.blocked:
        return (replace(state, blocked=False, until=now + rule.detour_s), Twist(rule.detour_speed, 0.0),
                "detour around an obstacle")
    if math.isfinite(clearance) and wanted.vx > 0.0:
        wanted = Twist(min(wanted.vx, max(0.0, clearance - rule.clearance_m)), wanted.wz)
    return state, wanted, ""


_rays: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
_NO_POINTS = np.empty((2, 0))
_last_frame: list = [None, None]  # [weak reference to the observation, its obstacle points]


def pixel_rays(shape: tuple[int, int], intrinsics: CameraIntrinsics, stride: int) -> tuple[np.ndarray, np.ndarray]:
    """``(u - cx) / fx`` and ``(v - cy) / fy`` of the strided pixel grid, flat, built once per camera
    (the obstacle points and the seen map's rays, ``perception.exploration.view_scan``, share them)."""
    key = (shape, intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy, stride)
    rays = _rays.get(key)
    if rays is None:
        v, u = np.mgrid[0:shape[0]:stride, 0:shape[1]:stride]
        rays = (((u - intrinsics.cx) / intrinsics.fx).ravel(), ((v - intrinsics.cy) / intrinsics.fy).ravel())
        _rays[key] = rays
    return rays


def _world_axis(rot_row: np.ndarray, origin: float, z: np.ndarray, rx: np.ndarray, ry: np.ndarray) -> np.ndarray:
    """``origin + z * (r0 rx + r1 ry + r2)``: one world coordinate of the points, in place."""
    out = rot_row[0] * rx
    out += rot_row[1] * ry
    out += rot_row[2]
    out *= z
    out += origin
    return out


def frame_obstacles(observation: Observation) -> np.ndarray:
    """World ``x`` and ``y`` of the obstacle points in ``observation``'s depth, ``(2, N)``.

    Every ``POINT_STRIDE``-th pixel with a depth within ``MAX_RANGE_M`` whose world point lies
    ``MIN_HEIGHT_M``-``MAX_HEIGHT_M`` above the floor. A point is ``position + z * R @ ray``,
    so a frame costs one pass over the strided depth with per-camera rays; the last frame's
    result is kept, so every leaf checking clearance on one frame shares it. Rows, not
    columns, hold the coordinates, so every later pass over them reads contiguous memory.
    A frame without depth has no points (``(2, 0)``).
    """
    if not observation.has_depth:
        return _NO_POINTS  # a monocular frame: clearance is unknown (see Detour.max_vx)
    cached, points = _last_frame
    if cached is not None and cached() is observation:
        return points
    depth = observation.depth
    rx, ry = pixel_rays(depth.shape, observation.intrinsics, POINT_STRIDE)
    z = depth[::POINT_STRIDE, ::POINT_STRIDE].ravel().astype(np.float64)
    rot, pos = observation.camera_pose.rotation, observation.camera_pose.position
    height = _world_axis(rot[2], pos[2], z, rx, ry)
    keep = (z > 0.0) & (z < MAX_RANGE_M) & (height > MIN_HEIGHT_M) & (height < MAX_HEIGHT_M)
    z, rx, ry = z[keep], rx[keep], ry[keep]
    points = np.empty((2, z.size))
    points[0] = _world_axis(rot[0], pos[0], z, rx, ry)
    points[1] = _world_axis(rot[1], pos[1], z, rx, ry)
    _last_frame[0], _last_frame[1] = weakref.ref(observation), points
    return points


def planar_clearance(obstacles: np.ndarray, x: float, y: float, yaw: float, half_width_m: float,
                     counted: Optional[np.ndarray] = None) -> tuple[float, float]:
    """``perception.geometry.corridor_clearance`` for obstacle points already cut to height.

    Args:
        obstacles: ``(2, N)`` world ``x`` and ``y`` (see :func:`frame_obstacles`).
        x, y, yaw: the robot's planar pose.
        half_width_m: half the swept corridor.
        counted: a boolean mask of the points that count (None: all).

    Returns:
        ``(clearance_m, side)``: forward distance to the nearest obstacle in the corridor
        (``inf`` when clear), and +1 when the left holds no more nearby points than the right.
    """
    if obstacles.size == 0:
        return math.inf, 1.0
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = obstacles[0] - x, obstacles[1] - y
    forward = c * dx + s * dy
    lateral = c * dy - s * dx
    ahead = forward > 0.0
    if counted is not None:
        ahead &= counted
    in_corridor = forward[ahead & (np.abs(lateral) <= half_width_m)]
    clearance = float(in_corridor.min()) if in_corridor.size else math.inf
    near = ahead & (forward < 2.0)
    left = int(np.count_nonzero(near & (lateral > 0.0)))
    right = int(np.count_nonzero(near & (lateral < 0.0)))
    return clearance, (1.0 if left <= right else -1.0)


def monocular_max_vx(robot: Any) -> float:
    """The forward-speed cap of ``robot`` on frames without depth.

    The robot's own ``monocular_max_vx`` attribute when it has one (a ``SimRobot``, a ROS 2
    robot's config; read through a velocity mux too), else :data:`MONOCULAR_MAX_VX`.

    Raises:
        ValueError: the robot gives a cap that is not a positive finite number.
    """
    cap = getattr(robot, "monocular_max_vx", MONOCULAR_MAX_VX)
    if isinstance(cap, bool) or not isinstance(cap, (int, float)) or not (math.isfinite(cap) and cap > 0.0):
        raise ValueError(f"the robot's monocular_max_vx must be a positive finite speed in m/s, got {cap!r}")
    return float(cap)


@dataclass(frozen=True)
class ClearanceLimit:
    """Whether the frames a mission sees can tell the obstacle rule what is in the way.

    Attributes:
        available: the frames carry depth, so the rule has a clearance.
        max_vx: without depth, the forward speed the driving leaves are capped at (m/s).
    """

    available: bool
    max_vx: Optional[float] = None

    def __str__(self) -> str:
        if self.available:
            return "available (depth)"
        return f"unavailable: no depth; forward speed capped at {self.max_vx:.2f} m/s"


def clearance_limit(observation: Observation, robot: Any) -> ClearanceLimit:
    """What ``observation`` leaves the obstacle rule: a clearance with depth, else a speed cap."""
    if observation.has_depth:
        return ClearanceLimit(True)
    return ClearanceLimit(False, monocular_max_vx(robot))


def cap_forward(twist: Twist, max_vx: Optional[float]) -> Twist:
    """``twist`` with its forward speed at most ``max_vx`` (``None``: unchanged); turning and
    reversing are left as they are."""
    if max_vx is None or not twist.vx > max_vx:
        return twist
    return Twist(max_vx, twist.wz)


class Sensing(Protocol):
    """What :meth:`Detour.clearance` reads of a robot: its latest observation and its pose."""

    def observe(self) -> Observation:
        ...

    def pose(self) -> Pose2D:
        ...


class Detour:
    """The obstacle rule of :func:`detour_step`, with its small state, for one leaf.

    The rule itself is pure (``perception.control``); this holder keeps its state between a
    leaf's ticks and reads the clearance from the robot's depth image.

    Args:
        rule: the rule's settings.
        **settings: instead of ``rule``, its fields (``clearance_m=0.5, stuck_s=1.0``, ...).
    """

    def __init__(self, rule: Optional[DetourRule] = None, **settings: float) -> None:
        self.rule = rule if rule is not None else DetourRule(**settings)
        self.state = DetourState()
        #: The forward-speed cap of the frame :meth:`clearance` read last: None with depth, else the
        #: robot's monocular cap (:func:`monocular_max_vx`); :meth:`steer` applies it.
        self.max_vx: Optional[float] = None

    @classmethod
    def for_limits(cls, max_speed: float, max_yaw_rate: float, clearance_m: float,
                   half_width_m: float = 0.3) -> "Detour":
        """The detour of a driving leaf with these limits (see :meth:`DetourRule.for_limits`)."""
        return cls(DetourRule.for_limits(max_speed, max_yaw_rate, clearance_m, half_width_m))

    @property
    def clearance_m(self) -> float:
        return self.rule.clearance_m

    @property
    def half_width_m(self) -> float:
        return self.rule.half_width_m

    @property
    def recoveries(self) -> int:
        """How many times the robot was found stuck since the last :meth:`reset`."""
        return self.state.recoveries

    def reset(self) -> None:
        """Forgets everything: a new run starts unblocked, with no detour and no stuck clock."""
        self.state = DetourState()
        self.max_vx = None

    def engaged(self, now: float) -> bool:
        """Whether the rule is steering now (backing up, turning away, or on its detour)."""
        return self.state.engaged(now)

    def clearance(self, robot: Sensing, ignore_near: Optional[tuple[float, float]] = None,
                  ignore_radius_m: float = 0.35, pose: Optional[Pose2D] = None) -> tuple[float, float]:
        """Free distance ahead and the freer side, from the robot's current depth image.

        A frame without depth has no obstacle points, so the way looks clear (``inf``): it
        also sets :attr:`max_vx`, the cap :meth:`steer` then holds the command to, because
        what looks clear is only unknown.

        Args:
            robot: the robot (its cached observation is reused).
            ignore_near: a world point whose surroundings are not obstacles (the goal itself).
            ignore_radius_m: radius around ``ignore_near`` that is ignored.
            pose: the robot's pose now, when the caller has read it already.
        """
        observation = robot.observe()
        self.max_vx = None if observation.has_depth else monocular_max_vx(robot)
        points = frame_obstacles(observation)
        counted = None
        if ignore_near is not None and points.size:
            gx, gy = points[0] - ignore_near[0], points[1] - ignore_near[1]
            counted = gx * gx + gy * gy > ignore_radius_m ** 2
        if pose is None:
            pose = robot.pose()
        return planar_clearance(points, pose.x, pose.y, pose.yaw, self.half_width_m, counted)

    def steer(self, now: float, clearance: float, free_side: float, wanted: Twist,
              position: Optional[tuple[float, float]] = None) -> tuple[Twist, str]:
        """The command to send: ``wanted`` unless an obstacle is in the way, its forward speed
        held to :attr:`max_vx` when the last :meth:`clearance` read a frame without depth.

        Args:
            now: robot time.
            clearance: free distance ahead (see :meth:`clearance`).
            free_side: +1 to turn left around the obstacle, -1 right.
            wanted: the leaf's own command.
            position: the robot's odometry ``(x, y)``, for stuck detection (None: off).

        Returns:
            ``(command, note)``; ``note`` is empty when ``wanted`` went through.
        """
        self.state, command, note = detour_step(self.state, self.rule, now, clearance, free_side, wanted, position)
        return cap_forward(command, self.max_vx), note


#: Robot seconds without ``HELD_MOVE_M`` of progress, while pushing on, that mean the robot is held
#: where it stands (a cup against the bumper, the obstacle rule holding it off a wall).
HELD_S = 3.0
HELD_MOVE_M = 0.02


class HeldWatch:
    """Whether a leaf pushing towards its goal has made no progress for :data:`HELD_S`.

    The servo and ``DriveTo`` share it: held just short of arriving, each counts as arrived
    ("as close as it gets") instead of creeping at a goal it cannot reach for the rest of the
    mission. It only measures; what "just short" means is the leaf's.
    """

    def __init__(self) -> None:
        self._since: Optional[tuple[float, float, float]] = None

    def reset(self) -> None:
        self._since = None

    def held(self, x: float, y: float, now: float, pushing: bool) -> bool:
        """Folds in the robot's position now; True once it has not moved :data:`HELD_MOVE_M` for
        :data:`HELD_S` robot seconds, all of them ``pushing`` (not pushing starts the clock again)."""
        if self._since is None or not pushing or math.hypot(x - self._since[0], y - self._since[1]) >= HELD_MOVE_M:
            self._since = (x, y, now)
            return False
        return now - self._since[2] >= HELD_S

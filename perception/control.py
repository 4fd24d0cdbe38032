"""The PD law of visual servoing, as small pure functions.

Why: the servo is the one place where perception turns into motion. Keeping the maths pure
(error from a box, PD on the error, clamps) makes its signs and limits testable for any
input, including NaN, without a tree, a model or a simulator.

Two kinds of bad numbers, two answers. Bad *input* to a running controller (a zero-area,
inverted, sub-pixel or off-image box, a NaN or negative range, an infinite yaw from a broken
odometry message) is something the robot will meet: the law answers with a zero command,
never an exception, never motion, and never another estimate in its place. Bad
*configuration* (a NaN or negative speed limit, a negative target size) is a programming
error: it raises ``ValueError``, at construction where there is one (:class:`ServoGains`,
the leaves) and otherwise on the first call, before anything moves.

Sign conventions (REP 103): a target left of the image centre has a positive bearing and
asks for a positive (counter-clockwise) yaw rate; a target farther than the desired range
has a positive range error and asks for forward speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

from perception.geometry import box_bearing
from perception.params import require_finite, require_non_negative, require_positive
from perception.types import Box, CameraIntrinsics, Twist


def check_limits(max_vx: float, max_wz: float, where: str = "limits") -> None:
    """Rejects velocity limits that would not limit: NaN, infinite or negative.

    ``min(max(v, -nan), nan)`` is ``v`` (every comparison with NaN is false), so a NaN limit
    lets any speed through, and a negative limit flips the sign of every command.

    Raises:
        ValueError: naming the bad limit.
    """
    for name, value in (("max_vx", max_vx), ("max_wz", max_wz)):
        require_finite(name, value, where)
        require_non_negative(name, value, where)


@dataclass(frozen=True)
class ServoGains:
    """Gains, deadzones and clamps of the visual servo.

    Args:
        kp_yaw: rad/s of yaw rate per rad of bearing error.
        kd_yaw: rad/s per rad/s of bearing-error rate.
        kp_range: m/s of forward speed per metre of range error.
        kd_range: m/s per m/s of range-error rate.
        yaw_deadzone_rad: bearing errors smaller than this count as zero.
        range_deadzone_m: range errors smaller than this count as zero.
        max_vx: clamp on |forward speed|, m/s.
        max_wz: clamp on |yaw rate|, rad/s.
        turn_first_rad: forward speed fades to zero as |bearing| grows to this, so the robot
            turns towards a target before driving at it.
        cruise_vx: 0 (the default) leaves the PD law alone. Above ``max_vx``, the forward
            speed may rise to this where braking at ``brake_decel`` still stops the robot at
            the stop distance (:func:`braking_speed`): a fast approach from afar that slows
            on a deceleration curve, not on the PD law's exponential creep.
        brake_decel: the deceleration, m/s^2, that ``cruise_vx``'s curve assumes (required
            with it).
    """

    kp_yaw: float = 1.5
    kd_yaw: float = 0.1
    kp_range: float = 0.6
    kd_range: float = 0.05
    yaw_deadzone_rad: float = 0.02
    range_deadzone_m: float = 0.04
    max_vx: float = 0.4
    max_wz: float = 1.0
    turn_first_rad: float = 0.6
    cruise_vx: float = 0.0
    brake_decel: float = 0.0

    def __post_init__(self) -> None:
        for name in ("kp_yaw", "kd_yaw", "kp_range", "kd_range", "yaw_deadzone_rad",
                     "range_deadzone_m", "max_vx", "max_wz", "turn_first_rad", "cruise_vx", "brake_decel"):
            require_finite(name, getattr(self, name), "ServoGains")
            require_non_negative(name, getattr(self, name), "ServoGains")
        require_positive("turn_first_rad", self.turn_first_rad, "ServoGains")
        if self.cruise_vx > 0.0:
            require_positive("brake_decel", self.brake_decel, "ServoGains (with cruise_vx)")

    @property
    def top_vx(self) -> float:
        """The highest forward speed the law ever commands."""
        return max(self.max_vx, self.cruise_vx)


@dataclass(frozen=True)
class ServoError:
    """The error the servo drives to zero.

    Args:
        bearing: angle of the target off the heading, radians, positive left.
        range: distance still to close, metres, positive when the target is too far.
    """

    bearing: float
    range: float


#: The smallest box side, pixels, the servo acts on. A detector cannot place a target to less
#: than a pixel, and the area estimate of range has no floor: a box 1e-12 px wide reads as a
#: target 3.6e13 m away, hence full speed. The smallest target a named scenario servos on is
#: 6.4 px, so the floor takes nothing real away.
MIN_BOX_PX = 1.0


def image_size_usable(image_width: float, image_height: float) -> bool:
    """Whether an image size is one a box can be judged against: finite and at least a pixel each way."""
    return math.isfinite(image_width) and math.isfinite(image_height) and image_width >= 1.0 and image_height >= 1.0


def box_in_image(box: Box, image_width: float, image_height: float, min_side_px: float = MIN_BOX_PX) -> bool:
    """Whether the servo may act on a box: a finite, sane box whose centre lies in the image.

    The rule, side by side with what each clause keeps out:

    * every corner finite (a NaN or infinite box from a broken track);
    * width and height at least ``min_side_px`` (no area, inverted, or a sub-pixel box whose
      area gives an absurd range) and at most the image's (no box larger than its frame);
    * the centre inside ``[0, width] x [0, height]`` (a box centred at u = 1e6 px is no
      target the camera sees, and its bearing is nearly 90 degrees: full yaw). Edges may
      reach past the frame, as a target at the border's do. A tracker's prediction that has
      coasted out of the frame is a guess, not a sighting, and is no exception: the servo
      waits until the target is seen again or its watchdog hands back to the search.

    Args:
        box: the target box in pixels.
        image_width: width of the frame the box lives in, pixels.
        image_height: height of that frame, pixels.
        min_side_px: the smallest side accepted (see :data:`MIN_BOX_PX`).

    Returns:
        True only when every clause holds (and the image size is usable).
    """
    if not image_size_usable(image_width, image_height):
        return False
    x1, y1, x2, y2 = box.x1, box.y1, box.x2, box.y2  # once: this runs on every servo tick
    if not (math.isfinite(x1) and math.isfinite(y1) and math.isfinite(x2) and math.isfinite(y2)):
        return False
    if not (min_side_px <= x2 - x1 <= image_width and min_side_px <= y2 - y1 <= image_height):
        return False
    return 0.0 <= 0.5 * (x1 + x2) <= image_width and 0.0 <= 0.5 * (y1 + y2) <= image_height


def _camera_usable(intrinsics: CameraIntrinsics) -> bool:
    """Whether the intrinsics turn a pixel into a bearing: a usable size, ``fx > 0``, finite ``cx``."""
    return (image_size_usable(intrinsics.width, intrinsics.height) and math.isfinite(intrinsics.fx)
            and intrinsics.fx > 0.0 and math.isfinite(intrinsics.cx))


def range_error_from_box(box: Box, image_width: int, image_height: int,
                         desired_area_fraction: float, desired_range_m: float) -> float:
    """Range error estimated from box area, for when no depth is available.

    An object's image area falls with the square of its distance, so
    ``distance ~= desired_range * sqrt(desired_area / area)``.

    Args:
        box: the target box in pixels.
        image_width: image width in pixels.
        image_height: image height in pixels.
        desired_area_fraction: the box's share of the image at the desired range.
        desired_range_m: the range at which the box has that share.

    Returns:
        Metres still to close (positive: drive forward; negative: back off); NaN when the
        box is not one to act on (see :func:`box_in_image`: no area, sub-pixel, outside the
        image) or the settings give no range, so the law commands zero instead of
        "infinitely far: full speed".
    """
    if not (math.isfinite(desired_area_fraction) and desired_area_fraction > 0.0
            and math.isfinite(desired_range_m) and desired_range_m > 0.0):
        return math.nan
    if not box_in_image(box, image_width, image_height):
        return math.nan
    area_fraction = box.area / (float(image_width) * float(image_height))
    if not (math.isfinite(area_fraction) and area_fraction > 0.0):  # an image too large to have shares
        return math.nan
    return desired_range_m * (math.sqrt(desired_area_fraction / area_fraction) - 1.0)


def servo_error(box: Box, intrinsics: CameraIntrinsics, desired_range_m: float,
                range_m: Optional[float] = None, desired_area_fraction: float = 0.04,
                image_size: Optional[tuple[int, int]] = None) -> ServoError:
    """The servo error for a target box: bearing from the box centre, range from depth or area.

    Args:
        box: the target box in pixels.
        intrinsics: the camera's intrinsics (its ``width`` and ``height`` are the camera
            info's image size).
        desired_range_m: where to stop, metres from the camera to the target's surface.
        range_m: the measured range (e.g. the box's depth); ``None`` (no measurement) falls
            back to box area. A measurement that is NaN, infinite, zero or negative is no
            range and is never replaced by the area estimate.
        desired_area_fraction: the box's image share at ``desired_range_m`` (area fallback).
        image_size: ``(width, height)`` of the frames the box was measured in (a track's
            ``image_size``); ``None`` takes the intrinsics' size. A size other than the
            intrinsics' means the box and the camera model describe different images.

    Returns:
        The bearing and range errors; both NaN (the law commands zero) unless the box is one
        to act on (:func:`box_in_image`) in a frame the intrinsics describe, and the range,
        where one is given, is finite and positive.
    """
    nothing = ServoError(bearing=math.nan, range=math.nan)
    if not _camera_usable(intrinsics):
        return nothing
    if image_size is not None and tuple(image_size) != (intrinsics.width, intrinsics.height):
        return nothing
    if not box_in_image(box, intrinsics.width, intrinsics.height):
        return nothing
    if range_m is not None and not (math.isfinite(range_m) and range_m > 0.0):
        return nothing
    bearing = box_bearing(box, intrinsics)
    if range_m is not None:
        err_range = range_m - desired_range_m
    else:
        err_range = range_error_from_box(box, intrinsics.width, intrinsics.height,
                                         desired_area_fraction, desired_range_m)
    return ServoError(bearing=bearing, range=err_range)


def apply_deadzone(value: float, deadzone: float) -> float:
    """Zero inside ``[-deadzone, deadzone]``, unchanged outside."""
    return 0.0 if abs(value) <= deadzone else value


def clamp_twist(twist: Twist, max_vx: float, max_wz: float) -> Twist:
    """Clamps a command to the limits; a non-finite component becomes zero (stop, never run away).

    Raises:
        ValueError: a limit that is NaN, infinite or negative (see :func:`check_limits`).
    """
    check_limits(max_vx, max_wz, "clamp_twist")
    vx = twist.vx if math.isfinite(twist.vx) else 0.0
    wz = twist.wz if math.isfinite(twist.wz) else 0.0
    return Twist(vx=min(max(vx, -max_vx), max_vx), wz=min(max(wz, -max_wz), max_wz))


def pd_law(error: ServoError, previous: Optional[ServoError], dt: float, gains: ServoGains) -> Twist:
    """The PD visual-servo law: yaw rate from bearing, forward speed from range, then clamps.

    Args:
        error: this cycle's error.
        previous: last cycle's error, or ``None`` after a reset (no derivative term then).
        dt: seconds since ``previous``; a non-positive or non-finite dt drops the derivative.
        gains: gains, deadzones and clamps.

    Returns:
        The clamped velocity command. Never exceeds the clamps, whatever the input; zero
        when this cycle's bearing or range is not a finite number (nothing to servo on).
    """
    if not (math.isfinite(error.bearing) and math.isfinite(error.range)):
        return Twist.zero()
    bearing = apply_deadzone(error.bearing, gains.yaw_deadzone_rad)
    rng = apply_deadzone(error.range, gains.range_deadzone_m)

    d_bearing = d_range = 0.0
    if previous is not None and math.isfinite(dt) and dt > 0.0:
        if math.isfinite(previous.bearing) and math.isfinite(error.bearing):
            d_bearing = (error.bearing - previous.bearing) / dt
        if math.isfinite(previous.range) and math.isfinite(error.range):
            d_range = (error.range - previous.range) / dt

    wz = gains.kp_yaw * bearing + gains.kd_yaw * d_bearing
    vx = gains.kp_range * rng + gains.kd_range * d_range
    max_vx = gains.max_vx
    if gains.cruise_vx > 0.0 and rng > 0.0:
        max_vx = gains.top_vx
        vx = max(vx, min(gains.cruise_vx, braking_speed(rng, gains.brake_decel)))
    if vx > 0.0:
        # Turn towards the target before driving at it.
        vx *= max(0.0, 1.0 - abs(error.bearing) / gains.turn_first_rad)
    return clamp_twist(Twist(vx=vx, wz=wz), max_vx, gains.max_wz)


def braking_speed(distance_m: float, decel: float) -> float:
    """The speed from which braking at ``decel`` stops in ``distance_m``: ``sqrt(2 a d)``.

    Args:
        distance_m: distance left to the stop, metres (none left, or negative: 0).
        decel: the deceleration, m/s^2.

    Returns:
        The speed, m/s.
    """
    return math.sqrt(2.0 * decel * max(0.0, distance_m))


def drive_to_point(x: float, y: float, yaw: float, goal_x: float, goal_y: float, max_speed: float,
                   max_yaw_rate: float, stop_short_m: float = 0.0, clearance_m: float = math.inf,
                   min_clearance_m: float = 0.55) -> Twist:
    """A simple pose controller towards a point: turn to face it, then drive, slowing near it.

    Args:
        x: robot x (world).
        y: robot y (world).
        yaw: robot heading.
        goal_x: goal x.
        goal_y: goal y.
        max_speed: forward speed clamp, m/s.
        max_yaw_rate: yaw-rate clamp, rad/s.
        stop_short_m: stop this far before the point.
        clearance_m: free distance ahead (from depth); speed is capped so the robot stops
            ``min_clearance_m`` before an obstacle.
        min_clearance_m: see ``clearance_m``.

    Returns:
        The clamped command (zero once within ``stop_short_m`` and facing the point); zero
        when the pose or the goal is not finite, and no forward speed when the clearance is
        NaN (unknown is not free).

    Raises:
        ValueError: bad limits (NaN, infinite or negative speeds, a negative or NaN
            ``stop_short_m`` or ``min_clearance_m``).
    """
    check_limits(max_speed, max_yaw_rate, "drive_to_point")
    for name, value in (("stop_short_m", stop_short_m), ("min_clearance_m", min_clearance_m)):
        require_finite(name, value, "drive_to_point")
        require_non_negative(name, value, "drive_to_point")
    if not all(math.isfinite(v) for v in (x, y, yaw, goal_x, goal_y)):
        return Twist.zero()
    heading_error = math.atan2(goal_y - y, goal_x - x) - yaw
    heading_error = math.atan2(math.sin(heading_error), math.cos(heading_error))
    distance = math.hypot(goal_x - x, goal_y - y) - stop_short_m
    wz = 1.5 * heading_error
    vx = max_speed * max(0.0, 1.0 - abs(heading_error) / 0.8) * min(1.0, max(0.0, distance) / 0.6)
    if math.isnan(clearance_m):
        vx = 0.0
    elif math.isfinite(clearance_m):
        vx = min(vx, max(0.0, clearance_m - min_clearance_m))
    return clamp_twist(Twist(vx=vx, wz=wz), max_speed, max_yaw_rate)

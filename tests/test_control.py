"""The PD servo law: signs, clamps, deadzones, NaN safety."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from perception.control import (ServoError, ServoGains, braking_speed, clamp_twist, pd_law, range_error_from_box,
                                servo_error)
from perception.types import Box, CameraIntrinsics, Twist

K = CameraIntrinsics.from_vertical_fov(320, 240, 60.0)
GAINS = ServoGains()


def command_for(box: Box) -> Twist:
    return pd_law(servo_error(box, K, desired_range_m=0.65), None, 0.1, GAINS)


def test_ball_left_of_centre_turns_left():
    cmd = command_for(Box.from_center(60, 120, 20, 20))
    assert cmd.wz > 0.0


def test_ball_right_of_centre_turns_right():
    cmd = command_for(Box.from_center(260, 120, 20, 20))
    assert cmd.wz < 0.0


def test_small_centred_box_drives_forward():
    cmd = command_for(Box.from_center(160, 120, 12, 12))
    assert cmd.vx > 0.0
    assert cmd.wz == 0.0  # centred: inside the yaw deadzone


def test_huge_centred_box_backs_off():
    cmd = command_for(Box.from_center(160, 120, 300, 230))
    assert cmd.vx < 0.0


def test_depth_range_overrides_area():
    box = Box.from_center(160, 120, 300, 230)  # huge by area...
    err = servo_error(box, K, desired_range_m=0.65, range_m=3.0)  # ...but 3 m away by depth
    assert err.range == pytest.approx(2.35)
    assert pd_law(err, None, 0.1, GAINS).vx > 0.0


def test_turns_before_driving_when_far_off_axis():
    cmd = pd_law(ServoError(bearing=0.7, range=3.0), None, 0.1, GAINS)
    assert cmd.vx == 0.0 and cmd.wz > 0.0


def test_deadzone_zeroes_small_errors():
    cmd = pd_law(ServoError(bearing=0.01, range=0.03), None, 0.1, GAINS)
    assert cmd == Twist(0.0, 0.0)


def test_derivative_term_damps_a_closing_bearing():
    without = pd_law(ServoError(0.3, 0.0), None, 0.1, GAINS)
    with_history = pd_law(ServoError(0.3, 0.0), ServoError(0.4, 0.0), 0.1, GAINS)
    assert with_history.wz < without.wz  # error shrinking -> negative derivative -> less yaw rate


def test_range_error_from_area_signs():
    assert range_error_from_box(Box(0, 0, 10, 10), 320, 240, 0.04, 1.0) > 0.0
    assert range_error_from_box(Box(0, 0, 300, 200), 320, 240, 0.04, 1.0) < 0.0
    assert math.isnan(range_error_from_box(Box(0, 0, 0, 0), 320, 240, 0.04, 1.0))  # no area: no range


def test_clamp_twist_nan_is_stop():
    assert clamp_twist(Twist(math.nan, math.nan), 0.4, 1.0) == Twist(0.0, 0.0)
    assert clamp_twist(Twist(math.inf, -math.inf), 0.4, 1.0) == Twist(0.0, 0.0)


def test_bad_gains_rejected():
    with pytest.raises(ValueError, match="max_vx"):
        ServoGains(max_vx=-1.0)
    with pytest.raises(ValueError, match="kp_yaw"):
        ServoGains(kp_yaw=math.nan)


anything = st.floats(allow_nan=True, allow_infinity=True)


@settings(max_examples=600, deadline=None)
@given(bearing=anything, rng=anything, pb=anything, pr=anything, dt=anything, has_prev=st.booleans(),
       cruise=st.booleans())
def test_pd_law_never_exceeds_clamps(bearing, rng, pb, pr, dt, has_prev, cruise):
    gains = ServoGains(cruise_vx=0.8, brake_decel=0.4) if cruise else GAINS
    previous = ServoError(pb, pr) if has_prev else None
    cmd = pd_law(ServoError(bearing, rng), previous, dt, gains)
    assert math.isfinite(cmd.vx) and math.isfinite(cmd.wz)
    assert abs(cmd.vx) <= gains.top_vx
    assert cmd.vx >= -gains.max_vx  # backing off keeps the blind servo's speed, cruise or not
    assert abs(cmd.wz) <= gains.max_wz


@settings(max_examples=300, deadline=None)
@given(x1=anything, y1=anything, w=anything, h=anything, depth=st.one_of(st.none(), anything))
def test_servo_from_any_box_is_clamped(x1, y1, w, h, depth):
    box = Box(x1, y1, x1 + w if math.isfinite(x1 + w) else x1, y1 + h if math.isfinite(y1 + h) else y1)
    cmd = pd_law(servo_error(box, K, 0.65, depth), None, 0.1, GAINS)
    assert abs(cmd.vx) <= GAINS.max_vx and abs(cmd.wz) <= GAINS.max_wz


CRUISE = ServoGains(cruise_vx=0.8, brake_decel=0.4)


def test_braking_speed_is_the_speed_that_stops_in_the_distance_left():
    assert braking_speed(2.0, 0.4) == pytest.approx(math.sqrt(1.6))
    assert braking_speed(0.0, 0.4) == 0.0
    assert braking_speed(-0.3, 0.4) == 0.0  # past the stop: no speed towards it


def test_cruise_drives_at_its_speed_far_off_and_on_the_braking_curve_nearer():
    far = pd_law(ServoError(0.0, 3.0), None, 0.1, CRUISE)
    assert far.vx == pytest.approx(0.8)
    mid = pd_law(ServoError(0.0, 0.5), None, 0.1, CRUISE)
    assert mid.vx == pytest.approx(braking_speed(0.5, 0.4))
    assert mid.vx > pd_law(ServoError(0.0, 0.5), None, 0.1, GAINS).vx  # the PD law alone creeps there
    # Turned away, it still turns first; too close, it backs off as the PD law does.
    assert pd_law(ServoError(0.7, 3.0), None, 0.1, CRUISE).vx == 0.0
    assert pd_law(ServoError(0.0, -0.3), None, 0.1, CRUISE).vx == pd_law(ServoError(0.0, -0.3), None, 0.1, GAINS).vx


def test_without_cruise_the_law_is_the_pd_law_clamped_to_max_vx():
    assert pd_law(ServoError(0.0, 3.0), None, 0.1, GAINS).vx == pytest.approx(GAINS.max_vx)
    assert GAINS.top_vx == GAINS.max_vx and CRUISE.top_vx == 0.8


def test_cruise_needs_a_deceleration():
    with pytest.raises(ValueError, match="brake_decel"):
        ServoGains(cruise_vx=0.8)
    with pytest.raises(ValueError, match="cruise_vx"):
        ServoGains(cruise_vx=-0.8, brake_decel=0.4)


def closing_in(gains: ServoGains, start_m: float, dt: float = 0.1, tolerance_m: float = 0.08) -> tuple[float, float]:
    """Robot seconds for a base that does what it is told to close ``start_m`` to within
    ``tolerance_m``, and the least range error on the way (negative: overshot)."""
    rng, previous, t, least = start_m, None, 0.0, start_m
    while rng > tolerance_m and t < 120.0:
        error = ServoError(0.0, rng)
        rng -= pd_law(error, previous, dt, gains).vx * dt
        previous, t, least = error, t + dt, min(least, rng)
    return t, least


@pytest.mark.parametrize("start_m", [0.5, 1.5, 4.0, 7.0])
def test_cruise_arrives_sooner_and_never_overshoots_the_stop(start_m):
    t_pd, least_pd = closing_in(GAINS, start_m)
    t_cruise, least_cruise = closing_in(CRUISE, start_m)
    assert t_cruise < t_pd
    assert least_cruise > 0.0 and least_pd > 0.0  # it stops short of the stop distance, never past it
    if start_m >= 4.0:  # long enough to reach cruise: about twice as fast
        assert t_cruise < 0.6 * t_pd

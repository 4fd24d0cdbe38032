"""The shared obstacle rule: cap speed before an obstacle, turn away when blocked, then detour."""

from __future__ import annotations

import math

from perception.obstacles import Detour
from perception.types import Twist


def test_clear_way_passes_the_command():
    rule = Detour(clearance_m=0.5)
    assert rule.steer(0.0, math.inf, 1.0, Twist(0.4, 0.2)) == (Twist(0.4, 0.2), "")


def test_speed_capped_before_an_obstacle():
    rule = Detour(clearance_m=0.5)
    command, note = rule.steer(0.0, 0.7, 1.0, Twist(0.4, 0.0))
    assert abs(command.vx - 0.2) < 1e-9
    assert note == ""


def test_blocked_turns_to_the_free_side_then_detours():
    rule = Detour(clearance_m=0.5, detour_s=1.5, detour_speed=0.25, turn_rate=0.6)
    command, note = rule.steer(0.0, 0.4, -1.0, Twist(0.4, 0.0))
    assert command == Twist(0.0, -0.6) and "turning" in note and rule.engaged(0.0)
    command, note = rule.steer(0.1, 2.0, -1.0, Twist(0.4, 0.0))  # corridor clear now
    assert command == Twist(0.25, 0.0) and "detour" in note
    assert rule.steer(1.0, 2.0, 1.0, Twist(0.1, 0.3))[0] == Twist(0.25, 0.0)  # still detouring
    assert rule.steer(1.7, 2.0, 1.0, Twist(0.1, 0.3)) == (Twist(0.1, 0.3), "")  # handed back
    assert not rule.engaged(1.7)


def test_turning_in_place_is_never_blocked():
    rule = Detour(clearance_m=0.5)
    assert rule.steer(0.0, 0.1, 1.0, Twist(0.0, 0.8)) == (Twist(0.0, 0.8), "")


def test_stuck_robot_backs_up_then_turns_then_detours():
    rule = Detour(clearance_m=0.5, stuck_s=2.0, backup_s=1.0, turn_rate=0.6, detour_speed=0.25)
    notes = []
    for i in range(60):  # told to drive forward, but odometry never moves (pinned on a corner)
        t = 0.1 * i
        command, note = rule.steer(t, 3.0, -1.0, Twist(0.3, 0.0), position=(1.0, 2.0))
        notes.append((round(t, 1), command, note))
    backing = [t for t, c, n in notes if n == "stuck: backing up"]
    turning = [t for t, c, n in notes if n == "stuck: turning away"]
    assert backing and backing[0] >= 2.0 and all(c.vx < 0 for t, c, n in notes if n == "stuck: backing up")
    assert turning and min(turning) > max(backing[:10]) and all(c.wz < 0 for t, c, n in notes if n == "stuck: turning away")
    assert rule.recoveries >= 1


def test_moving_robot_is_not_stuck():
    rule = Detour(stuck_s=1.0)
    for i in range(40):
        command, note = rule.steer(0.1 * i, 3.0, 1.0, Twist(0.3, 0.0), position=(0.03 * i, 0.0))
        assert note == "" and command == Twist(0.3, 0.0)


def test_the_rule_is_a_pure_function_of_its_state():
    from perception.obstacles import DetourRule, DetourState, detour_step

    rule = DetourRule(clearance_m=0.5, turn_rate=0.6, detour_speed=0.25, detour_s=1.5)
    start = DetourState()
    blocked, command, note = detour_step(start, rule, 0.0, 0.4, -1.0, Twist(0.4, 0.0))
    assert start == DetourState() and blocked.blocked  # the old state is untouched
    assert command == Twist(0.0, -0.6) and "turning" in note
    assert detour_step(start, rule, 0.0, 0.4, -1.0, Twist(0.4, 0.0)) == (blocked, command, note)
    clear, command, note = detour_step(blocked, rule, 0.1, 2.0, -1.0, Twist(0.4, 0.0))
    assert command == Twist(0.25, 0.0) and clear.until == 0.1 + 1.5 and not clear.blocked


def test_a_driving_leaf_detours_at_a_share_of_its_own_limits():
    from perception.obstacles import DetourRule

    rule = DetourRule.for_limits(max_speed=0.5, max_yaw_rate=1.0, clearance_m=0.55, half_width_m=0.3)
    assert (rule.detour_speed, rule.turn_rate) == (0.6 * 0.5, 0.6 * 1.0)
    assert Detour.for_limits(0.5, 1.0, 0.55).rule == rule

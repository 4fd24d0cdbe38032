"""The velocity mux on a fake robot with a fake robot clock: priorities, the 500 ms timeout in
robot time, locks, zero when nobody drives, and that it stands where a robot stands."""

from __future__ import annotations

import pytest

from perception.types import Pose2D, Twist
from robot_api.mux import DEFAULT_TIMEOUT_S, MuxLock, MuxSource, VelocityMux
from robot_api.robot import Robot


class FakeRobot:
    """Records every command; its clock only moves when the test moves it."""

    def __init__(self) -> None:
        self.t = 0.0
        self.commands: list[Twist] = []
        self.stepped = 0.0

    def now(self) -> float:
        return self.t

    def observe(self):
        return "observation"

    def command(self, twist: Twist) -> None:
        self.commands.append(twist)

    def pose(self) -> Pose2D:
        return Pose2D(1.0, 2.0, 0.5)

    def step(self, dt: float) -> None:  # an extra of the wrapped robot, reached through the mux
        self.stepped += dt

    @property
    def last(self) -> Twist:
        return self.commands[-1]


TELEOP, COMMANDER, MISSION = Twist(0.1, 0.0), Twist(0.2, 0.0), Twist(0.3, 0.3)


@pytest.fixture
def robot():
    return FakeRobot()


@pytest.fixture
def mux(robot):
    return VelocityMux(robot)


def test_the_mux_is_a_robot_and_passes_through(mux, robot):
    assert isinstance(mux, Robot)
    assert mux.pose() == Pose2D(1.0, 2.0, 0.5) and mux.observe() == "observation"
    robot.t = 4.0
    assert mux.now() == 4.0
    mux.step(0.1)  # not part of the protocol: reached on the wrapped robot
    assert robot.stepped == pytest.approx(0.1)
    mux.stepped = 5.0  # a setting of the wrapped robot is set on it, not shadowed on the mux
    assert robot.stepped == 5.0 and mux.stepped == 5.0
    mux.forwarded = 0  # the mux's own counters stay its own
    assert not hasattr(robot, "forwarded")


def test_command_publishes_to_the_mission_source(mux, robot):
    mux.command(MISSION)
    assert robot.last == MISSION and mux.active == "mission"


def test_zero_when_no_source_is_active(mux, robot):
    assert mux.update() == Twist.zero()
    assert robot.last == Twist.zero() and mux.active is None


def test_the_most_important_live_source_wins(mux, robot):
    mux.publish("mission", MISSION)
    mux.publish("commander", COMMANDER)
    assert robot.last == COMMANDER and mux.active == "commander"
    mux.publish("teleop", TELEOP)
    assert robot.last == TELEOP and mux.active == "teleop"
    mux.publish("mission", MISSION)  # a less important source keeps publishing: it does not drive
    assert robot.last == TELEOP and mux.active == "teleop"
    mux.publish("commander", COMMANDER)
    assert robot.last == TELEOP


def test_500_ms_of_robot_clock_silence_drops_to_the_next_source(mux, robot):
    for tick in range(30):  # the mission publishes every tick at 10 Hz of robot time
        robot.t = tick * 0.1
        if tick == 5:
            mux.publish("teleop", TELEOP)  # one joystick message at t = 0.5 s
        mux.publish("mission", MISSION)
        if robot.t <= 0.5 + DEFAULT_TIMEOUT_S + 1e-9 and tick >= 5:
            assert mux.active == "teleop" and robot.last == TELEOP, robot.t
        else:
            assert mux.active == "mission" and robot.last == MISSION, robot.t
    assert [(round(t, 3), s) for t, s in mux.switches] == [(0.0, "mission"), (0.5, "teleop"), (1.1, "mission")]


def test_the_timeout_reads_the_robot_clock_not_the_wall(mux, robot):
    mux.publish("teleop", TELEOP)
    for _ in range(1000):  # however long the calls take on the wall, robot time has not moved
        assert mux.update() == TELEOP
    assert mux.active == "teleop"
    robot.t = 0.5
    assert mux.update() == TELEOP
    robot.t = 0.51
    assert mux.update() == Twist.zero() and mux.active is None


def test_a_silent_last_source_drops_the_output_to_zero(mux, robot):
    mux.publish("mission", MISSION)
    robot.t = 0.6
    assert mux.update() == Twist.zero() and robot.last == Twist.zero()


def test_an_estop_silences_every_source_until_released(mux, robot):
    mux.publish("mission", MISSION)
    mux.engage("estop")
    assert robot.last == Twist.zero() and mux.active is None  # at once, not on the next publish
    for source, twist in (("teleop", TELEOP), ("commander", COMMANDER), ("mission", MISSION)):
        mux.publish(source, twist)
        assert robot.last == Twist.zero() and mux.active is None
    assert mux.status()["locks"] == ["estop"]
    mux.release("estop")
    assert robot.last == TELEOP and mux.active == "teleop"


def test_a_lock_silences_lower_or_equal_priorities_only(robot):
    mux = VelocityMux(robot, locks=[MuxLock("pause_autonomy", 1)])
    mux.publish("mission", MISSION)
    mux.publish("commander", COMMANDER)
    mux.engage("pause_autonomy")
    assert robot.last == Twist.zero()
    mux.publish("teleop", TELEOP)  # the joystick is more important than the lock
    assert robot.last == TELEOP and mux.active == "teleop"
    mux.publish("commander", COMMANDER)
    assert robot.last == TELEOP


def test_a_heartbeat_lock_engages_when_its_publisher_goes_silent(robot):
    mux = VelocityMux(robot, locks=[MuxLock("deadman", 0, timeout_s=0.3)])
    mux.publish("mission", MISSION)
    assert robot.last == Twist.zero()  # never refreshed: engaged from the start (fail safe)
    mux.release("deadman")
    assert robot.last == MISSION
    robot.t = 0.25
    mux.publish("mission", MISSION)
    assert robot.last == MISSION
    robot.t = 0.4
    mux.publish("mission", MISSION)
    assert robot.last == Twist.zero()


def test_the_mux_is_the_only_caller_and_forwards_every_decision(mux, robot):
    mux.publish("mission", MISSION)
    mux.publish("teleop", TELEOP)
    mux.update()
    assert len(robot.commands) == mux.forwarded == 3


def test_status_and_config_errors(robot):
    mux = VelocityMux(robot, sources=[MuxSource("a", 0), MuxSource("mission", 5, timeout_s=0.2)])
    mux.publish("mission", MISSION)
    assert mux.status() == {"active": "mission", "output": [0.3, 0.3], "locks": [], "live": ["mission"]}
    with pytest.raises(KeyError, match="unknown mux source"):
        mux.publish("joystick", TELEOP)
    with pytest.raises(KeyError, match="unknown mux lock"):
        mux.engage("brake")
    with pytest.raises(ValueError, match="duplicate"):
        VelocityMux(robot, sources=[MuxSource("a", 0), MuxSource("a", 1)], default_source="a")
    with pytest.raises(ValueError, match="default source"):
        VelocityMux(robot, sources=[MuxSource("a", 0)])
    with pytest.raises(ValueError):
        MuxSource("x", -1)
    with pytest.raises(ValueError):
        MuxSource("x", 0, timeout_s=float("nan"))


def test_a_mission_through_the_mux_runs_exactly_as_without_it():
    """Today's leaves call robot.command(); through the mux that is the mission source, so the
    same episode gives the same trace, bit for bit, and the mux did forward every command."""
    from sim.episode import run_episode
    from sim.robot import SimRobot

    muxes = []

    def through_a_mux(scenario, seed):
        mux = VelocityMux(SimRobot(scenario, seed=seed))
        muxes.append(mux)
        return mux

    plain = run_episode("ball_in_view", detector="truth", seed=1, clock_start_s=30.0)
    muxed = run_episode("ball_in_view", detector="truth", seed=1, robot_factory=through_a_mux, clock_start_s=30.0)
    assert muxed.summary["outcome"] == plain.summary["outcome"] == "success"
    assert muxed.summary["trace_sha256"] == plain.summary["trace_sha256"]
    (mux,) = muxes
    assert mux.now() > 30.0  # the episode's clock setting reached the robot behind the mux
    assert mux.forwarded > 0 and [s for _, s in mux.switches] == ["mission"]

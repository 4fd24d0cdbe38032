"""The rule that keeps the velocity mux honest: nothing but the mux calls ``command()``.

Why: a joystick that "always wins" and an e-stop that "always holds" are only true if no leaf
can reach the motors around the mux. The rule is checked twice: statically (every module of
the project's rooms is parsed and searched for a ``.command(`` call) and at run time (in an
episode, every call of the simulated robot's ``command()`` comes from the mux).
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

from perception.types import Observation, Pose2D, Twist
from robot_api.mux import CommandSource, VelocityMux, command_out
from trees.mission import Mission

ROOT = Path(__file__).resolve().parents[1]
ROOMS = ("behaviours", "trees", "sim", "perception")
THE_MUX = Path("robot_api/mux.py")


def command_calls(source: str) -> list[int]:
    """Line numbers of every ``<anything>.command(...)`` call in a module's source."""
    return [node.lineno for node in ast.walk(ast.parse(source))
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "command"]


def test_the_checker_finds_a_command_call():
    assert command_calls("robot.command(Twist.zero())\nself.robot.command(t)\n") == [1, 2]
    assert command_calls("self.command = 'stop'\nrobot.publish('mission', t)\n") == []


def test_only_the_mux_calls_command():
    offenders = []
    for room in ROOMS:
        for path in sorted((ROOT / room).rglob("*.py")):
            rel = path.relative_to(ROOT)
            if rel == THE_MUX:
                continue
            offenders += [f"{rel}:{line}" for line in command_calls(path.read_text())]
    assert offenders == [], f"only {THE_MUX} may call .command(): {offenders}"
    assert command_calls((ROOT / THE_MUX).read_text()), "the mux itself must drive the robot"


class BareRobot:
    """A robot double with no mux in front of it."""

    def __init__(self) -> None:
        self.t = 0.0
        self.commands: list[Twist] = []

    def now(self) -> float:
        return self.t

    def observe(self) -> Observation:  # pragma: no cover - not used
        raise NotImplementedError

    def pose(self) -> Pose2D:
        return Pose2D(0.0, 0.0, 0.0)

    def command(self, twist: Twist) -> None:
        self.commands.append(twist)


def test_a_leaf_on_a_bare_robot_still_drives_it_through_a_mux_of_its_own():
    from behaviours.stop import Stop

    robot = BareRobot()
    out = command_out(robot)
    assert isinstance(out, CommandSource) and out.name == "mission" and out.mux.robot is robot
    out.publish(Twist(0.3, 0.1))
    assert robot.commands[-1] == Twist(0.3, 0.1)
    Stop(robot).update()
    assert robot.commands[-1] == Twist.zero()


def test_a_leaf_on_the_episodes_mux_publishes_to_its_mission_source():
    robot = BareRobot()
    mux = VelocityMux(robot)
    out = command_out(mux)
    assert out.mux is mux
    mux.publish("teleop", Twist(0.0, 0.5))
    out.publish(Twist(0.4, 0.0))
    assert robot.commands[-1] == Twist(0.0, 0.5)  # the joystick wins over the leaf
    with pytest.raises(KeyError):
        command_out(mux, "autopilot")


def test_in_an_episode_every_command_reaches_the_robot_from_the_mux():
    from sim.episode import run_episode
    from sim.robot import SimRobot

    callers: list[str] = []

    class WatchedRobot(SimRobot):
        def command(self, twist: Twist) -> None:
            callers.append(Path(sys._getframe(1).f_code.co_filename).resolve().relative_to(ROOT).as_posix())
            super().command(twist)

    episode = run_episode("ball_in_view", detector="truth", seed=3,
                          robot_factory=lambda sc, s: WatchedRobot(sc, seed=s))
    assert episode.summary["outcome"] == "success"
    assert callers and set(callers) == {THE_MUX.as_posix()}
    assert episode.summary["mux_active_source"] in ("mission", None)
    assert [s for _, s in episode.summary["mux_switches"]][0] == "mission"
    sources = set(line.split()[3] for line in episode.result.trace[1:])
    assert "mission" in sources and sources <= {"mission", "-"}


def test_the_text_view_shows_who_drives():
    import py_trees

    from trees.render import mux_line, render_status

    robot = BareRobot()
    mux = VelocityMux(robot)
    mux.publish("teleop", Twist(0.2, -0.1))
    mux.publish("mission", Twist(0.4, 0.0))
    root = py_trees.behaviours.Running(name="Mission")
    line = mux_line(mux)
    assert line.startswith("mux: teleop") and "live: mission, teleop" in line and "locks: none" in line
    mux.engage("estop")
    shown = render_status(root, mux=mux).splitlines()
    assert render_status(Mission(root=root, mux=mux)).splitlines()[1] == shown[1]
    assert "mux:" not in render_status(root)
    assert shown[1].startswith("mux: none (zero)") and shown[1].endswith("locks: estop")

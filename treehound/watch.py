"""Watching a mission: print the tree as it runs, the way ``treehound run`` and ``ask`` show it.

Why: a person watching a mission wants the tree whenever its statuses change (or every N
ticks), with the robot's pose and velocity command beside it, and to hear at once when a
component the mission needs keeps failing (the VLM's streaks of failed requests, logged by
``perception.vlm.health``). Both commands that run a mission show the same, so it is made in
one place.
"""

from __future__ import annotations

import logging
import sys
from typing import Any, Callable

import py_trees


class _WarningLines(logging.Handler):
    """Each record as one ``treehound: warning: ...`` line on the stderr of the moment."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            print(f"treehound: warning: {record.getMessage()}", file=sys.stderr, flush=True)
        except Exception:  # a closed stderr must not end the mission
            self.handleError(record)


def warnings_on_stderr(logger: str = "perception.vlm") -> None:
    """Shows ``logger``'s warnings as ``treehound: warning:`` lines on stderr (installed once)."""
    target = logging.getLogger(logger)
    if not any(isinstance(handler, _WarningLines) for handler in target.handlers):
        target.addHandler(_WarningLines(logging.WARNING))


def tick_header(tick: int, now: float, scenario_name: str) -> str:
    """The header line over each printed tree (``treehound replay`` prints the same)."""
    return f"--- tick {tick}  t={now:.1f}s  [{scenario_name}]"


def robot_lines(pose: Any, cmd: Any) -> dict[str, str]:
    """The robot's pose and velocity command as the view's two extra lines."""
    return {"robot": f"({pose.x:+.2f}, {pose.y:+.2f}) yaw {pose.yaw:+.2f} rad",
            "cmd_vel": f"vx {cmd.vx:+.2f} m/s, wz {cmd.wz:+.2f} rad/s"}


def tree_watcher(scenario_name: str, quiet: bool, every: int
                 ) -> tuple[Callable[[int, py_trees.behaviour.Behaviour], None], Callable[[Any, int], Any]]:
    """An ``on_tick`` callback that prints the tree, and the robot factory it reads the robot from.

    Args:
        scenario_name: shown in each header line.
        quiet: print nothing.
        every: print every N ticks; 0 prints whenever a status changes.

    Returns:
        ``(on_tick, robot_factory)`` for :func:`sim.episode.run_episode`.
    """
    from sim.robot import SimRobot

    state: dict[str, Any] = {"robot": None}

    def robot_factory(scenario: Any, seed: int) -> SimRobot:
        robot = SimRobot(scenario, seed=seed)
        state["robot"] = robot
        return robot

    return status_printer(scenario_name, quiet, every, lambda: state["robot"]), robot_factory


def status_printer(name: str, quiet: bool, every: int, robot: Callable[[], Any]
                   ) -> Callable[[int, py_trees.behaviour.Behaviour], None]:
    """An ``on_tick`` callback that prints the tree with the robot's pose and command, on any robot.

    Args:
        name: shown in each header line (the scenario, or the robot config).
        quiet: print nothing.
        every: print every N ticks; 0 prints whenever a status changes.
        robot: returns the robot (anything with ``now``, ``pose`` and ``last_command``).
    """
    from trees.render import render_status

    state: dict[str, Any] = {"last": None}

    def on_tick(tick: int, root: py_trees.behaviour.Behaviour) -> None:
        if quiet:
            return
        signature = tuple(node.status for node in root.iterate())
        due = (tick % every == 0) if every else signature != state["last"]
        state["last"] = signature
        if due:
            bot = robot()
            print(render_status(root, header=tick_header(tick, bot.now(), name),
                                extra=robot_lines(bot.pose(), bot.last_command)), flush=True)

    return on_tick

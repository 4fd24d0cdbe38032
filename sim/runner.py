"""A run judged against the simulator's ground truth, and a scenario's scripted inputs (SIMULATION).

Why: the driver (``trees.driver``) ticks a tree on any robot and knows no world; only the
simulator knows where the goal really is. :func:`summarise` turns the driver's result into
the run's outcome against that truth (``success`` only within the goal's radius, else
``false_success``), and :class:`ScriptedInputs` plays a scenario's joystick bursts and
e-stops into the mux on the robot clock.
"""

from __future__ import annotations

import math
from typing import Optional

from perception.latency import LatencyMonitor
from perception.types import Twist
from robot_api.mux import VelocityMux
from sim.robot import SimRobot
from sim.scenarios import EStopSpec, Scenario, TeleopSpec
from trees.driver import RunResult, run_summary, tree_outcome
from trees.mission import Mission

#: How often a scripted joystick publishes (Hz of robot time), like a teleop node's repeat rate.
TELEOP_RATE_HZ = 10.0


class ScriptedInputs:
    """A scenario's scripted joystick and e-stop, played into a mux on the robot clock.

    Args:
        teleop: joystick bursts: each publishes its twist on ``teleop`` at :data:`TELEOP_RATE_HZ`
            while ``t <= elapsed < t + duration_s``.
        estop: e-stop windows: the ``estop`` lock is engaged while any window covers ``elapsed``.

    Times count from the episode's start (``elapsed``), so a clock that starts at 600 s plays the
    same script.
    """

    def __init__(self, teleop: tuple[TeleopSpec, ...] = (), estop: tuple[EStopSpec, ...] = ()) -> None:
        self.teleop = tuple(teleop)
        self.estop = tuple(estop)
        self._next_publish = [spec.t for spec in self.teleop]
        self._engaged = False

    def __bool__(self) -> bool:
        return bool(self.teleop or self.estop)

    def feed(self, mux: VelocityMux, elapsed: float) -> None:
        """Publishes what the joystick says now and presses or releases the e-stop."""
        pressed = any(spec.t <= elapsed + 1e-9 < spec.t + spec.duration_s for spec in self.estop)
        if pressed != self._engaged:
            (mux.engage if pressed else mux.release)("estop")
            self._engaged = pressed
        for i, spec in enumerate(self.teleop):
            if spec.t <= elapsed + 1e-9 < spec.t + spec.duration_s and elapsed + 1e-9 >= self._next_publish[i]:
                mux.publish("teleop", Twist(spec.vx, spec.wz))
                # Whole periods from the burst's start: no drift, the same instants every run.
                periods = math.floor((elapsed + 1e-9 - spec.t) * TELEOP_RATE_HZ) + 1
                self._next_publish[i] = spec.t + periods / TELEOP_RATE_HZ


def summarise(result: RunResult, robot: SimRobot, scenario: Scenario,
              monitor: Optional[LatencyMonitor] = None, mission: Optional[Mission] = None) -> dict:
    """The run's summary (:func:`trees.driver.run_summary`), judged against the scenario's ground truth.

    ``outcome`` is ``success`` (tree succeeded within the success radius of the goal),
    ``false_success`` (tree succeeded anywhere else, or where there is no goal), ``failure``
    (tree failed), ``timeout`` (the driver's limit ended it) or ``error`` (the run could not
    go on: ``error`` says why). The simulator adds what only it knows: the final distance and
    bearing to the goal, and the frames it rendered.
    """
    pose = robot.pose()
    goal = scenario.goal_object
    distance = bearing = None
    if goal is not None:
        gx, gy = robot.object_position(goal.name)[:2]
        distance = pose.distance_to(float(gx), float(gy))
        bearing = math.degrees(pose.bearing_to(float(gx), float(gy)))
    outcome = tree_outcome(result)
    if outcome == "success" and (distance is None or distance > scenario.success_radius_m):
        outcome = "false_success"
    summary = {
        "scenario": scenario.name,
        "outcome": outcome,
        "final_distance_m": None if distance is None else round(distance, 3),
        "final_bearing_deg": None if bearing is None else round(bearing, 2),
        "success_radius_m": scenario.success_radius_m,
        "frames_rendered": robot.camera.frames,
    }
    summary.update(run_summary(result, robot, mission, monitor))
    return summary

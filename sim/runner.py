"""The tick runner: tick a tree against a SimRobot at a fixed rate of SIM time (SIMULATION).

Why: scenario tests and the CLI need the same loop, and it must be deterministic. Each tick
advances physics by ``1 / tick_hz`` simulated seconds under the last command, then ticks the
tree once, then appends one line to the trace: every node's status and the robot's pose.
Same scenario + same seed gives the same trace, bit for bit; its SHA-256 is the run's
fingerprint.

The runner also watches for a detector that keeps raising (see ``behaviours.detect``): such a
run ends as an *error* (``RunResult.error``), which the command line reports on stderr with
exit status 2, instead of a mission outcome. With a ``LatencyMonitor`` it times each tick
and hands the monitor to every leaf's ``setup(monitor=...)``; the figures never decide anything.

Driven through a :class:`behaviours.mux.VelocityMux` (as every episode is), the runner also
plays the scenario's scripted joystick bursts and e-stops into the mux on the robot clock,
calls the mux's ``update()`` once per tick (so a source that fell silent hands over without
anyone publishing), and writes the mux's active source into every trace line.
"""

from __future__ import annotations

import hashlib
import math
import time
from dataclasses import dataclass, field
from typing import Callable, Optional, Sequence

import py_trees

from behaviours import keys
from behaviours.detect import Detect
from behaviours.mux import VelocityMux
from perception.latency import LatencyMonitor, fps
from perception.params import require_positive_finite
from perception.types import Twist
from sim.robot import SimRobot
from sim.scenarios import EStopSpec, Scenario, TeleopSpec
from trees.mission import Mission, root_of

#: How often a scripted joystick publishes (Hz of robot time), like a teleop node's repeat rate.
TELEOP_RATE_HZ = 10.0

_STATUS_CHAR = {
    py_trees.common.Status.SUCCESS: "S",
    py_trees.common.Status.FAILURE: "F",
    py_trees.common.Status.RUNNING: "R",
    py_trees.common.Status.INVALID: "-",
}


@dataclass
class RunResult:
    """What happened in one run.

    Args:
        status: the root's final status (RUNNING when the runner's time limit stopped it).
        timed_out: True when the runner's time limit ended the run.
        ticks: ticks run.
        sim_time_s: simulated seconds at the end.
        wall_s: wall-clock seconds the loop took (for figures only; it decides nothing).
        trace: one line per tick (line 0 names the nodes).
        error: why the run could not go on (a detector that failed frame after frame), or None.
        detector_errors: frames on which a detector raised.
        first_detector_error: the first of those errors' messages.
    """

    status: py_trees.common.Status
    timed_out: bool
    ticks: int
    sim_time_s: float
    wall_s: float
    trace: list[str] = field(default_factory=list)
    error: Optional[str] = None
    detector_errors: int = 0
    first_detector_error: Optional[str] = None

    @property
    def trace_sha256(self) -> str:
        digest = hashlib.sha256()
        for line in self.trace:
            digest.update(line.encode())
            digest.update(b"\n")
        return digest.hexdigest()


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


def trace_line(tick: int, robot: SimRobot, root: py_trees.behaviour.Behaviour,
               mux: Optional[VelocityMux] = None) -> str:
    """One tick of the trace: tick, robot time, every node's status, the mux's active source
    (``-``: none, the robot got zero; left out without a mux), the robot's pose."""
    statuses = "".join(_STATUS_CHAR[node.status] for node in root.iterate())
    pose = robot.pose()
    source = "" if mux is None else f" {mux.active or '-'}"
    return f"{tick} {robot.now():.3f} {statuses}{source} {pose.x:+.4f} {pose.y:+.4f} {pose.yaw:+.4f}"


def trace_poses(trace: Sequence[str]) -> list[tuple[float, float, float]]:
    """The robot's ``(x, y, yaw)`` on every tick of a trace (see :func:`trace_line`).

    The pose is always the last three fields, whatever stands between (with or without the
    mux's source), so every reader of a trace takes it from here.
    """
    poses = []
    for line in trace:
        if line.startswith("#"):
            continue
        parts = line.split()
        poses.append((float(parts[-3]), float(parts[-2]), float(parts[-1])))
    return poses


def trace_sources(trace: list[str]) -> list[str]:
    """The mux's active source on every tick of a trace written through a mux."""
    return [line.split()[3] for line in trace if not line.startswith("#")]


def run_tree(root: "Mission | py_trees.behaviour.Behaviour", robot: SimRobot, tick_hz: float = 10.0,
             time_limit_s: float = 180.0,
             on_tick: Optional[Callable[[int, py_trees.behaviour.Behaviour], None]] = None,
             settle_s: float = 0.5, monitor: Optional[LatencyMonitor] = None,
             inputs: Optional[ScriptedInputs] = None) -> RunResult:
    """Ticks ``root`` against ``robot`` until it succeeds, fails, or the time limit passes.

    Args:
        root: the tree (freshly built; it is set up here), or the :class:`trees.mission.Mission`
            carrying it; ``on_tick`` gets the root either way.
        robot: the simulated robot, or a :class:`behaviours.mux.VelocityMux` in front of it.
        tick_hz: ticks per simulated second.
        time_limit_s: simulated seconds before the runner stops the tree itself.
        on_tick: called after every tick with ``(tick, root)`` (e.g. to print the tree).
        settle_s: simulated seconds stepped after the end with no new command, so the
            robot's final state (stopped or not) is what the tree left it in.
        monitor: gets each tick's wall milliseconds (``tick``) and is handed to every
            leaf's ``setup(monitor=...)``; None: nothing is timed.
        inputs: scripted joystick and e-stop (needs ``robot`` to be a mux).

    Returns:
        The :class:`RunResult`.
    """
    require_positive_finite("tick_hz", tick_hz)
    require_positive_finite("time_limit_s", time_limit_s)
    root = root_of(root)
    dt = 1.0 / tick_hz
    mux = robot if isinstance(robot, VelocityMux) else None
    if inputs and mux is None:
        raise ValueError("scripted teleop/e-stop input needs the robot behind a VelocityMux")
    start = robot.now()
    # Values from an earlier run in this process must not leak into this one.
    py_trees.blackboard.Blackboard.storage.clear()
    py_trees.trees.setup(root, monitor=monitor)
    trace = ["# " + " ".join(node.name for node in root.iterate())]
    detects = [node for node in root.iterate() if isinstance(node, Detect)]
    start_wall = time.perf_counter()
    ticks = 0
    timed_out = False
    error: Optional[str] = None
    max_ticks = int(math.ceil(time_limit_s * tick_hz - 1e-9))
    while True:
        if mux is not None:
            if inputs:
                inputs.feed(mux, robot.now() - start)
            mux.update()
        robot.step(dt)
        tick_start = time.perf_counter()
        root.tick_once()
        if monitor is not None:
            monitor.record("tick", (time.perf_counter() - tick_start) * 1e3)
        ticks += 1
        trace.append(trace_line(ticks, robot, root, mux))
        if on_tick is not None:
            on_tick(ticks, root)
        failed = next((d for d in detects if d.failed), None)
        if failed is not None:
            error = (f"the detector raised on {failed.consecutive_errors} frames in a row "
                     f"(first error: {failed.first_error})")
            if root.status == py_trees.common.Status.RUNNING:
                root.stop(py_trees.common.Status.INVALID)
            break
        if root.status in (py_trees.common.Status.SUCCESS, py_trees.common.Status.FAILURE):
            break
        if ticks >= max_ticks:
            timed_out = True
            final = root.status
            # Halting the tree runs every leaf's terminate(): the servo and scan command zero.
            root.stop(py_trees.common.Status.INVALID)
            break
    status = root.status if not timed_out else final
    if settle_s > 0:
        robot.step(settle_s)
    wall = time.perf_counter() - start_wall
    first = next((d.first_error for d in detects if d.first_error is not None), None)
    return RunResult(status=status, timed_out=timed_out, ticks=ticks, sim_time_s=ticks * dt, wall_s=wall,
                     trace=trace, error=error, detector_errors=sum(d.errors for d in detects),
                     first_detector_error=first)


def summarise(result: RunResult, robot: SimRobot, scenario: Scenario,
              monitor: Optional[LatencyMonitor] = None) -> dict:
    """The run's summary, judged against the scenario's ground truth.

    ``outcome`` is ``success`` (tree succeeded within the success radius of the goal),
    ``false_success`` (tree succeeded anywhere else, or where there is no goal), ``failure``
    (tree failed), ``timeout`` (the runner's limit ended it) or ``error`` (the run could not
    go on: ``error`` says why). ``detector_errors`` counts frames on which the detector
    raised, ``detector_error`` is the first message. With a monitor, ``latency_ms`` gives
    per stage ``median``, ``p95`` and ``n`` and ``detector_fps`` the detector's frame rate at
    its median latency (wall-clock figures: they differ run to run; the trace does not).
    """
    pose = robot.pose()
    goal = scenario.goal_object
    distance = bearing = None
    if goal is not None:
        gx, gy = robot.object_position(goal.name)[:2]
        distance = pose.distance_to(float(gx), float(gy))
        bearing = math.degrees(pose.bearing_to(float(gx), float(gy)))
    if result.error is not None:
        outcome = "error"
    elif result.timed_out:
        outcome = "timeout"
    elif result.status == py_trees.common.Status.SUCCESS:
        outcome = "success" if distance is not None and distance <= scenario.success_radius_m else "false_success"
    else:
        outcome = "failure"
    storage = py_trees.blackboard.Blackboard.storage
    velocity = robot.velocity()
    summary = {
        "scenario": scenario.name,
        "outcome": outcome,
        "sim_time_s": round(result.sim_time_s, 3),
        "ticks": result.ticks,
        "final_distance_m": None if distance is None else round(distance, 3),
        "final_bearing_deg": None if bearing is None else round(bearing, 2),
        "success_radius_m": scenario.success_radius_m,
        "stopped": abs(velocity.vx) < 0.02 and abs(velocity.wz) < 0.02,
        "detector_calls": int(storage.get(keys.DETECTOR_CALLS.name, 0)),
        "frames_rendered": robot.camera.frames,
        "wall_s": round(result.wall_s, 3),
        "real_time_factor": round(result.sim_time_s / result.wall_s, 1) if result.wall_s > 0 else None,
        "trace_sha256": result.trace_sha256,
        "error": result.error,
        "detector_errors": result.detector_errors,
        "detector_error": result.first_detector_error,
    }
    if isinstance(robot, VelocityMux):
        summary["mux_active_source"] = robot.active
        # (robot time, source) each time the winner changed; None: nothing live, the robot got zero.
        summary["mux_switches"] = [[round(t, 3), source] for t, source in robot.switches]
    if monitor is not None:
        latency = monitor.summary()
        summary["latency_ms"] = latency
        summary["detector_fps"] = fps(latency)
    return summary

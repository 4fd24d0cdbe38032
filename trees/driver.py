"""The mission driver: tick a tree on any robot's clock, and say what the tree did.

Why: a mission runs the same way in simulation and on a robot: the blackboard starts empty,
the tree is set up, and every tick the robot advances to the tick (physics steps under the
last command in simulation; a real robot's driver waits for its clock), the tree ticks
once, the mux forwards the winning source, and one line goes to the trace: every node's
status, the mux's active source and the robot's pose. Same world + same seed gives the same
trace, bit for bit; its SHA-256 is the run's fingerprint.

The driver knows no simulator: it takes any :class:`DrivenRobot` (a ``Robot`` that can let
time pass) and reads what the tree did from the blackboard's declared keys (see
:meth:`trees.mission.Mission.report`), never from leaf internals. A detector that keeps
raising (see ``behaviours.detect``), or a VLM that keeps failing (the health of the
mission's VLM client, ``Mission.vlm``: the client is shared by several leaves, so its
health is the client's, see ``perception.vlm.health``), ends the run as an *error*
(``RunResult.error``) instead of a mission outcome. With a ``LatencyMonitor`` it times each
tick and hands the monitor to every leaf's ``setup(monitor=...)``; the figures never decide
anything.

Driven through a :class:`robot_api.mux.VelocityMux`, the driver feeds scripted inputs
(a joystick, an e-stop: anything with ``feed(mux, elapsed)``) into the mux on the robot
clock, calls the mux's ``update()`` once per tick (so a source that fell silent hands over
without anyone publishing), and writes the mux's active source into every trace line.
"""

from __future__ import annotations

import hashlib
import math
import time
from dataclasses import dataclass, field
from typing import Callable, Optional, Protocol, Sequence, Union, runtime_checkable

import numpy as np
import py_trees

from behaviours import keys
from perception.latency import LatencyMonitor, fps
from perception.params import require_positive_finite
from perception.vlm.health import VlmHealth
from robot_api.mux import VelocityMux
from robot_api.robot import Robot
from trees.mission import Mission, as_mission, tree_report

STATUS_CHAR = {
    py_trees.common.Status.SUCCESS: "S",
    py_trees.common.Status.FAILURE: "F",
    py_trees.common.Status.RUNNING: "R",
    py_trees.common.Status.INVALID: "-",
}


@runtime_checkable
class DrivenRobot(Robot, Protocol):
    """A robot the driver can tick: the four methods a leaf uses, and a way to let time pass."""

    def step(self, dt: float) -> None:
        """Lets ``dt`` seconds of the robot's clock pass (simulation: physics steps; a robot: wait)."""
        ...


@runtime_checkable
class SupervisedRobot(Protocol):
    """A robot that can tell when it can no longer be driven safely (a ROS 2 robot whose camera
    went stale, whose clock jumped back, whose link was lost). The simulator never faults."""

    def fault(self) -> Optional[str]:
        """Why the robot cannot be driven now (it has already commanded zero itself), or None."""
        ...


def fault_check(robot: Robot) -> Optional[Callable[[], Optional[str]]]:
    """The ``fault()`` of ``robot`` (or of the robot behind a mux), or None for a robot that never
    faults: found once per run, so a simulated tick pays nothing for it."""
    inner = robot.robot if isinstance(robot, VelocityMux) else robot
    return inner.fault if isinstance(inner, SupervisedRobot) else None


@runtime_checkable
class ScriptedInput(Protocol):
    """Input played into the mux on the robot clock (a scripted joystick, an e-stop)."""

    def __bool__(self) -> bool:
        ...

    def feed(self, mux: VelocityMux, elapsed: float) -> None:
        """Publishes or engages what the script says at ``elapsed`` seconds since the start."""
        ...


@dataclass
class RunResult:
    """What happened in one run.

    Args:
        status: the root's final status (RUNNING when the driver's time limit stopped it).
        timed_out: True when the driver's time limit ended the run.
        ticks: ticks run.
        sim_time_s: robot seconds at the end, counted from the start (``ticks / tick_hz``).
        wall_s: wall-clock seconds the loop took (for figures only; it decides nothing).
        trace: one line per tick (line 0 names the nodes).
        error: why the run could not go on (a detector that failed frame after frame, a VLM
            that failed request after request), or None.
        detector_errors: frames on which a detector raised.
        first_detector_error: the first of those errors' messages.
        vlm_errors: requests to the mission's VLM that got no answer (server down, HTTP
            error, a reply that is no chat completion, timed out).
        first_vlm_error: the first of those failures' messages (one line, bounded).
        robot_fault: why the robot could no longer be driven (camera stale, clock jumped back,
            link lost), or None; the run then ends ``failure`` with the tree halted.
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
    vlm_errors: int = 0
    first_vlm_error: Optional[str] = None
    robot_fault: Optional[str] = None

    @property
    def trace_sha256(self) -> str:
        digest = hashlib.sha256()
        for line in self.trace:
            digest.update(line.encode())
            digest.update(b"\n")
        return digest.hexdigest()


def trace_line(tick: int, robot: Robot, root: py_trees.behaviour.Behaviour,
               mux: Optional[VelocityMux] = None) -> str:
    """One tick of the trace: tick, robot time, every node's status, the mux's active source
    (``-``: none, the robot got zero; left out without a mux), the robot's pose."""
    statuses = "".join(STATUS_CHAR[node.status] for node in root.iterate())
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


def trace_sources(trace: Sequence[str]) -> list[str]:
    """The mux's active source on every tick of a trace written through a mux."""
    return [line.split()[3] for line in trace if not line.startswith("#")]


def run_tree(tree: Union[Mission, py_trees.behaviour.Behaviour], robot: DrivenRobot, tick_hz: float = 10.0,
             time_limit_s: float = 180.0,
             on_tick: Optional[Callable[[int, py_trees.behaviour.Behaviour], None]] = None,
             settle_s: float = 0.5, monitor: Optional[LatencyMonitor] = None,
             inputs: Optional[ScriptedInput] = None) -> RunResult:
    """Ticks ``tree`` against ``robot`` until it succeeds, fails, or the time limit passes.

    Args:
        tree: the tree (freshly built; it is set up here), or the :class:`trees.mission.Mission`
            carrying it; ``on_tick`` gets the root either way.
        robot: the robot, or a :class:`robot_api.mux.VelocityMux` in front of it.
        tick_hz: ticks per robot second.
        time_limit_s: robot seconds before the driver stops the tree itself.
        on_tick: called after every tick with ``(tick, root)`` (e.g. to print the tree).
        settle_s: robot seconds let pass after the end with no new command, so the robot's
            final state (stopped or not) is what the tree left it in.
        monitor: gets each tick's wall milliseconds (``tick``) and is handed to every
            leaf's ``setup(monitor=...)``; None: nothing is timed.
        inputs: scripted joystick and e-stop (needs ``robot`` to be a mux).

    Returns:
        The :class:`RunResult`.
    """
    require_positive_finite("tick_hz", tick_hz)
    require_positive_finite("time_limit_s", time_limit_s)
    mission = as_mission(tree)
    root = mission.root
    dt = 1.0 / tick_hz
    mux = robot if isinstance(robot, VelocityMux) else None
    if inputs and mux is None:
        raise ValueError("scripted teleop/e-stop input needs the robot behind a VelocityMux")
    start = robot.now()
    keys.clear()  # values from an earlier run in this process must not leak into this one
    py_trees.trees.setup(root, monitor=monitor)
    trace = ["# " + " ".join(node.name for node in root.iterate())]
    start_wall = time.perf_counter()
    ticks = 0
    timed_out = False
    error: Optional[str] = None
    fault: Optional[str] = None
    check_fault = fault_check(robot)
    max_ticks = int(math.ceil(time_limit_s * tick_hz - 1e-9))
    while True:
        if mux is not None:
            if inputs:
                inputs.feed(mux, robot.now() - start)
            mux.update()
        robot.step(dt)
        fault = None if check_fault is None else check_fault()
        if fault is not None:
            # The robot has stopped itself; halting the tree runs every leaf's terminate() too.
            if root.status == py_trees.common.Status.RUNNING:
                root.stop(py_trees.common.Status.INVALID)
            break
        tick_start = time.perf_counter()
        root.tick_once()
        if monitor is not None:
            monitor.record("tick", (time.perf_counter() - tick_start) * 1e3)
        ticks += 1
        trace.append(trace_line(ticks, robot, root, mux))
        if on_tick is not None:
            on_tick(ticks, root)
        error = cannot_go_on(mission)
        if error is not None:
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
    status = py_trees.common.Status.FAILURE if fault is not None else root.status if not timed_out else final
    if settle_s > 0:
        robot.step(settle_s)
    wall = time.perf_counter() - start_wall
    health, vlm = keys.peek(keys.DETECTOR_HEALTH), vlm_health(mission)
    return RunResult(status=status, timed_out=timed_out, ticks=ticks, sim_time_s=ticks * dt, wall_s=wall,
                     trace=trace, error=error, detector_errors=0 if health is None else health.errors,
                     first_detector_error=None if health is None else health.first_error,
                     vlm_errors=0 if vlm is None else vlm.errors, first_vlm_error=None if vlm is None else vlm.first_error,
                     robot_fault=fault)


def vlm_health(mission: Mission) -> Optional[VlmHealth]:
    """The health of the mission's VLM client (None: the mission names no VLM, or one without health)."""
    health = getattr(mission.vlm, "health", None)
    return health if isinstance(health, VlmHealth) else None


def cannot_go_on(mission: Mission) -> Optional[str]:
    """Why the run cannot go on, or None: the detector raised, or the mission's VLM failed, too
    many times in a row (``behaviours.detect``, ``perception.vlm.health``)."""
    detector = keys.peek(keys.DETECTOR_HEALTH)
    if detector is not None and detector.failed:
        return f"the detector raised on {detector.consecutive} frames in a row (first error: {detector.first_error})"
    vlm = vlm_health(mission)
    if vlm is not None and vlm.failed:
        return f"the VLM failed on {vlm.consecutive} requests in a row (first error: {vlm.first_error})"
    return None


def tree_outcome(result: RunResult) -> str:
    """What the run came to, as far as the tree can tell: ``error`` (it could not go on),
    ``timeout`` (the driver's limit ended it), ``success`` (the tree says so; whoever knows
    the world may judge it false) or ``failure``."""
    if result.error is not None:
        return "error"
    if result.timed_out:
        return "timeout"
    return "success" if result.status == py_trees.common.Status.SUCCESS else "failure"


def distance_driven(trace: Sequence[str]) -> float:
    """Metres the base drove (planar path length), from the poses that end each trace line."""
    points = []
    for line in trace:
        parts = line.split()
        try:
            points.append((float(parts[-3]), float(parts[-2])))
        except (IndexError, ValueError):  # a header line, not a tick
            continue
    if len(points) < 2:
        return 0.0
    xy = np.asarray(points)
    return float(np.hypot(*np.diff(xy, axis=0).T).sum())


def run_summary(result: RunResult, robot: Robot, mission: Optional[Mission] = None,
                monitor: Optional[LatencyMonitor] = None) -> dict:
    """What a run did, on any robot: time, ticks, metres driven, whether the robot stopped, the detector's
    calls and errors, the VLM's failed requests, the mux's switches, per-stage latency and the
    trace's fingerprint.

    Args:
        result: the driver's result.
        robot: the robot (or the mux in front of it); ``stopped`` needs its ``velocity()``.
        mission: the mission that ran, for :meth:`trees.mission.Mission.report` (default:
            what the blackboard holds, as a mission without memory reports it).
        monitor: per-stage wall-clock latency: ``latency_ms`` per stage ``median``, ``p95``
            and ``n``, ``detector_fps`` at the detector's median (figures differ run to run;
            the trace does not).
    """
    velocity = robot.velocity() if hasattr(robot, "velocity") else None
    summary = {
        "sim_time_s": round(result.sim_time_s, 3),
        "ticks": result.ticks,
        "stopped": None if velocity is None else abs(velocity.vx) < 0.02 and abs(velocity.wz) < 0.02,
        "wall_s": round(result.wall_s, 3),
        "real_time_factor": round(result.sim_time_s / result.wall_s, 1) if result.wall_s > 0 else None,
        "trace_sha256": result.trace_sha256,
        "error": result.error,
        "detector_errors": result.detector_errors,
        "detector_error": result.first_detector_error,
        "vlm_errors": result.vlm_errors,
        "vlm_error": result.first_vlm_error,
        "robot_fault": result.robot_fault,
    }
    summary["distance_m"] = round(distance_driven(result.trace), 3)
    summary.update(mission.report() if mission is not None else tree_report())
    if isinstance(robot, VelocityMux):
        summary["mux_active_source"] = robot.active
        # (robot time, source) each time the winner changed; None: nothing live, the robot got zero.
        summary["mux_switches"] = [[round(t, 3), source] for t, source in robot.switches]
    if monitor is not None:
        latency = monitor.summary()
        summary["latency_ms"] = latency
        summary["detector_fps"] = fps(latency)
    return summary

"""``treehound run --robot ros2`` and ``ask --robot ros2``: a mission on a ROS 2 robot over DDS.

Why: a tree tested in simulation goes onto the robot with one flag. The same loader builds the
same mission, the same driver (:func:`trees.driver.run_tree`) ticks it on the robot's clock
behind the same velocity mux, and the same summary comes out; what changes is the robot
(:class:`ros2.robot.Ros2Robot`, described by a robot config), the detectors on offer (YOLO on
the robot's frames, or the robot's own ``Detection2DArray`` topic; the simulator's ground
truth is not there), and the VLM (a server: the simulated one reads the simulator's truth).

What the tree sees goes out on ROS 2 too (:class:`ros2.tree_topics.TreeTopics`), so
``ros2 topic echo`` and Foxglove show it live. SIGINT and SIGTERM stop the mission the way a
fault does: the tree is halted, zero is published, then the process exits (130 / 143).
"""

from __future__ import annotations

import signal
import sys
from contextlib import contextmanager
from typing import Any, Callable, Iterator, Mapping, Optional

import py_trees

from perception.latency import LatencyMonitor, describe
from robot_api.mux import VelocityMux
from treehound.usage import UsageError
from trees.driver import run_summary, run_tree, tree_outcome
from trees.loader import load_mission

#: Detectors a ROS 2 mission can use (besides a .onnx/.pt model path).
#: The shipped model on any local backend (``yolo-auto``: the fastest that agrees, measured once on
#: this computer), or the robot's own detections topic.
ROS2_DETECTORS = ("yolo", "yolo-int8", "yolo-openvino", "yolo-openvino-int8", "yolo-opencv", "yolo-auto", "topic")
#: Robot seconds a mission on a robot may run unless told otherwise.
DEFAULT_TIME_LIMIT_S = 180.0


class Stopped(BaseException):
    """SIGINT or SIGTERM arrived: the mission stops, zero goes out, the process exits."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


@contextmanager
def stop_on_signals() -> Iterator[None]:
    """Turns SIGINT/SIGTERM into :class:`Stopped` in the main thread while the mission runs."""

    def handler(signum: int, _frame: Any) -> None:
        raise Stopped(signum)

    previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def load_config(name_or_path: Optional[str]) -> Any:
    """The robot config named by ``--robot-config`` (bad input: one line, exit 2)."""
    if name_or_path is None:
        raise UsageError("--robot ros2 needs --robot-config NAME or FILE (shipped: "
                         + ", ".join(_config_names()) + ")")
    from ros2.config import load_robot_config

    return load_robot_config(name_or_path)


def _config_names() -> list[str]:
    from ros2.config import ROBOT_CONFIGS

    return list(ROBOT_CONFIGS)


def make_ros2_detector(kind: str, robot: Any, monitor: Optional[LatencyMonitor] = None) -> Any:
    """The detector named ``kind`` for a ROS 2 robot.

    Raises:
        UsageError: ``truth`` (the simulator's), ``topic`` without a detections topic in the
            config, or an unknown name.
    """
    if kind == "topic":
        if robot.config.detections is None:
            raise UsageError(f"--detector topic needs a detections topic in the robot config ({robot.config.name} has none)")
        from ros2.topic_detector import TopicDetector

        return TopicDetector(robot.link, robot.config.detections)
    if (kind in ROS2_DETECTORS and kind != "topic") or kind.lower().endswith((".onnx", ".pt")):
        from sim.episode import make_detector  # the same model loading as a simulated run (and perceive)

        return make_detector(kind, robot, 0, monitor)
    if kind == "truth":
        raise UsageError("--detector truth is the simulator's ground truth; on a ROS 2 robot use "
                         + ", ".join(ROS2_DETECTORS) + " or a model path")
    raise UsageError(f"unknown detector {kind!r} on a ROS 2 robot (known: {', '.join(ROS2_DETECTORS)}, "
                     "or a .onnx/.pt path)")


def check_ros2_detector(kind: str) -> None:
    """Refuses, before the robot is contacted, a detector a ROS 2 mission cannot have."""
    if kind == "truth" or not (kind in ROS2_DETECTORS or kind.lower().endswith((".onnx", ".pt"))):
        make_ros2_detector(kind, None)


def run_on_robot(config: Any, tree: str, args: Mapping[str, Any], detector: str = "yolo",
                 vlm: Optional[str] = None, vlm_options: Optional[Mapping[str, Any]] = None,
                 tick_hz: float = 10.0, time_limit_s: float = DEFAULT_TIME_LIMIT_S,
                 on_tick: Optional[Callable[[int, py_trees.behaviour.Behaviour], None]] = None,
                 domain: Optional[int] = None, on_robot: Optional[Callable[[Any], None]] = None,
                 publish_tree: bool = True, keep_latency_samples: bool = False,
                 recorder: Any = None) -> tuple[dict, Any]:
    """Runs one mission on the ROS 2 robot ``config`` describes; returns ``(summary, mission)``.

    Args:
        config: a :class:`ros2.config.RobotConfig`.
        tree: the mission spec (``module:function``).
        args: the tree's keyword arguments.
        detector: see :func:`make_ros2_detector`.
        vlm: ``"openai"`` (a server) or None (a mission without a VLM).
        vlm_options: ``OpenAIVlmSettings.from_env`` fields.
        tick_hz: ticks per robot second.
        time_limit_s: robot seconds before the driver stops the tree.
        on_tick: per-tick callback after the tree's own topics are published.
        domain: the DDS domain (default: the config's, ``ROS_DOMAIN_ID``, 0).
        on_robot: called with the started robot (to print it as it goes).
        publish_tree: publish detections, target and status on the config's output topics.
        keep_latency_samples: put every stamp-to-wire latency in the summary, not only its
            median and p95 (a benchmark pools them over runs).
        recorder: a :class:`treehound.recording.recorder.Recorder` (``--record``/``--live``),
            started here on the robot, the mux and the VLM; the caller finishes it.

    Raises:
        ros2.robot.RobotLinkError: the robot was not ready in time.
        Stopped: SIGINT/SIGTERM (zero has been published by then).
    """
    from perception.vlm.client import Vlm
    from ros2.robot import Ros2Robot
    from ros2.tree_topics import TreeTopics

    robot = Ros2Robot(config, domain=domain)
    monitor = LatencyMonitor()
    with stop_on_signals():
        robot.start()
        try:
            if on_robot is not None:
                on_robot(robot)
            det = make_ros2_detector(detector, robot, monitor)
            client = None
            if vlm == "openai":
                from perception.vlm.openai_backend import OpenAIVlmBackend, OpenAIVlmSettings

                client = Vlm(OpenAIVlmBackend(OpenAIVlmSettings.from_env(**dict(vlm_options or {}))), robot.now,
                             monitor=monitor)
            mux = VelocityMux(robot)
            context = {"robot": mux, "detector": det, "target_class": "sports ball",
                       "budget_s": 0.9 * time_limit_s, "vlm": client}
            mission = load_mission(tree, context=context, args=dict(args))
            mission.mux = mux
            if mission.vlm is None:
                mission.vlm = client
            topics = TreeTopics(robot.link, config.outputs, robot.now) if publish_tree else None
            ticker = topics.chain(on_tick) if topics is not None else on_tick
            if recorder is not None:
                recorder.start(robot, mux, client, metadata={"robot": "ros2", "robot_config": config.name,
                                                             "tree": tree, "detector": detector, "tick_hz": tick_hz})
                ticker = recorder.chain(ticker)
            result = run_tree(mission, mux, tick_hz=tick_hz, time_limit_s=time_limit_s + mission.grace_s,
                              on_tick=ticker, monitor=monitor)
            summary = {"robot": "ros2", "robot_config": config.name, "domain_id": robot.domain_id,
                       "outcome": tree_outcome(result), "detector": detector, "pattern": mission.pattern,
                       "vlm": vlm, "commands_published": robot.commands_published,
                       "bad_samples": dict(robot.link.bad_samples), "bad_sample": robot.link.first_bad_sample}
            summary.update(run_summary(result, mux, mission, monitor))
            # Only a robot that stamps on this host's wall clock gives a stamp latency.
            figures = {"stamp_to_wire_ms": [v for v in robot.stamp_to_wire_ms if 0.0 <= v < 10_000.0],
                       "arrival_to_wire_ms": robot.arrival_to_wire_ms}
            for name, samples in figures.items():
                summary[name] = describe(samples) if samples else None
                if keep_latency_samples:
                    summary[name + "_samples"] = [round(v, 2) for v in samples]
            if client is not None:
                summary.update({"vlm_calls": client.stats.calls, "vlm_rejections": client.stats.rejections})
            return summary, mission
        finally:
            robot.close()


def print_summary(summary: Mapping[str, Any]) -> None:
    """The human lines of a ROS 2 run's summary (what ``treehound run`` prints for a sim run)."""
    print(f"=== {summary['outcome'].upper()} on the ROS 2 robot {summary['robot_config']!r} (ROS_DOMAIN_ID="
          f"{summary['domain_id']}) after {summary['sim_time_s']:.1f}s robot time ({summary['ticks']} ticks)")
    if summary.get("robot_fault"):
        print(f"    stopped: {summary['robot_fault']}")
    print(f"    robot stopped: {summary['stopped']}; detector calls: {summary['detector_calls']}; pattern: "
          f"{summary['pattern']}; commands published: {summary['commands_published']}; "
          f"trace sha256 {summary['trace_sha256'][:16]}...")
    if summary.get("obstacle_clearance"):
        print(f"    {summary['obstacle_clearance']}")
    sys.stdout.flush()

"""The command line of the ROS 2 robot: ``--robot ros2`` for ``run`` and ``ask``, and ``sim-robot``.

Why: ``treehound/cli.py`` holds the simulated run; what only a robot over DDS needs (its
config, its detectors, its signals, the simulated world served as a robot) is said here, so
the two stay readable. Every refusal is a :class:`treehound.usage.UsageError` (one line, exit 2)
raised before the robot is contacted; a robot that never answers is exit 1 with what was
missing; SIGINT/SIGTERM exit 130/143 after zero has been published.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import threading
from pathlib import Path
from typing import Any, Callable, Mapping, Optional

from treehound.usage import UsageError

EXIT_SIGNAL = {2: 130, 15: 143}  # SIGINT, SIGTERM: the shell's 128 + signal number


def add_robot_arguments(parser: argparse.ArgumentParser) -> None:
    """``--robot`` and ``--robot-config`` (and the robot-only settings) for ``run`` and ``ask``."""
    parser.add_argument("--robot", default="sim", choices=["sim", "ros2"],
                        help="sim: the MuJoCo world in this process (default); ros2: a ROS 2 robot over DDS")
    parser.add_argument("--robot-config", default=None, metavar="NAME|FILE",
                        help="the ROS 2 robot's topics, mount, clock and limits: pupper, generic, sim, or a YAML file")
    parser.add_argument("--no-depth", action="store_true",
                        help="--robot sim: withhold depth (SIMULATION of a monocular robot such as the Pupper): "
                             "ranges from the ground plane, no obstacle clearance, forward speed capped")
    parser.add_argument("--time-limit", type=float, default=None, metavar="S",
                        help="--robot ros2: robot seconds before the mission is stopped (default 180)")


def add_sim_robot_parser(sub: "argparse._SubParsersAction") -> None:
    """Adds ``treehound sim-robot``."""
    serve = sub.add_parser("sim-robot", help="serve a simulated world as a ROS 2 robot over DDS (SIMULATION)")
    serve.add_argument("--scenario", default="ball_in_view", help="a registered name or a .yaml/.json file")
    serve.add_argument("--robot-config", default="sim", metavar="NAME|FILE", help="the topics to serve (default: sim)")
    serve.add_argument("--real-time-factor", type=float, default=1.0, metavar="X", help="robot seconds per wall second")
    serve.add_argument("--camera-hz", type=float, default=15.0, help="camera rate, robot Hz (default 15)")
    serve.add_argument("--no-depth", action="store_true", help="publish no depth (a monocular robot)")
    serve.add_argument("--seed", type=int, default=0)
    serve.add_argument("--duration", type=float, default=None, metavar="S", help="robot seconds to serve (default: until stopped)")
    serve.add_argument("--wall-clock", action="store_true",
                       help="stamp on this host's wall clock, as a real robot does (default: sim time from 0)")
    serve.add_argument("--truth-out", default=None, metavar="FILE.json",
                       help="write the ground truth at the end (where the robot is, how far from the goal)")
    serve.add_argument("--calibration-out", default=None, metavar="FILE.json",
                       help="write the simulated camera's intrinsics and mount once serving (for a robot config)")


def _positive(name: str, value: Any, most: float) -> None:
    if value is not None and not (isinstance(value, (int, float)) and math.isfinite(value) and 0 < value <= most):
        raise UsageError(f"{name} must be a number in (0, {most:g}], got {value}")


def cmd_sim_robot(ns: argparse.Namespace) -> int:
    """Runs ``treehound sim-robot`` until SIGINT/SIGTERM or ``--duration``."""
    import signal

    try:
        from treehound.sim_robot import serve, write_truth
    except ImportError as error:  # the DDS binding is an optional extra
        raise UsageError(str(error)) from None
    from ros2.config import load_robot_config
    from sim.scenarios import get_scenario
    from treehound.cli_checks import check_output_file

    _positive("--real-time-factor", ns.real_time_factor, 100.0)
    _positive("--camera-hz", ns.camera_hz, 60.0)
    _positive("--duration", ns.duration, 1e6)
    if ns.seed < 0:
        raise UsageError(f"--seed must be >= 0, got {ns.seed}")
    for option, path in (("--truth-out", ns.truth_out), ("--calibration-out", ns.calibration_out)):
        if path is not None:
            check_output_file(Path(path), option, (".json",))
    scenario = get_scenario(ns.scenario)
    config = load_robot_config(ns.robot_config)
    stop = threading.Event()
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, lambda *_: stop.set())

    def ready(calibration: dict) -> None:
        if ns.calibration_out is not None:
            Path(ns.calibration_out).write_text(json.dumps(calibration, sort_keys=True) + "\n")
        print(f"sim-robot: serving {scenario.name} (SIMULATION) on ROS_DOMAIN_ID={calibration['domain_id']}: camera "
              f"{config.camera.topic}{'' if ns.no_depth or not config.camera.depth_topic else ', depth ' + config.camera.depth_topic}"
              f", odometry {config.odometry_topic}, commands on {config.command.topic}, "
              f"{ns.real_time_factor:g}x real time", flush=True)

    truth = serve(scenario, config, real_time_factor=ns.real_time_factor, camera_hz=ns.camera_hz,
                  depth=not ns.no_depth, seed=ns.seed, duration_s=ns.duration, stop=stop, on_ready=ready,
                  wall_clock=ns.wall_clock)
    write_truth(None if ns.truth_out is None else Path(ns.truth_out), truth)
    print(f"sim-robot: stopped at t={truth['sim_time_s']:.1f}s, {truth['final_distance_m']} m from the goal; "
          f"{truth['commands_received']} commands received", flush=True)
    return 0


def check_robot_flags(ns: argparse.Namespace) -> None:
    """Refuses robot-only flags on the simulated robot and sim-only flags on a ROS 2 robot."""
    if ns.robot == "sim":
        if ns.robot_config is not None or ns.time_limit is not None:
            raise UsageError("--robot-config and --time-limit are for --robot ros2")
        return
    if ns.no_depth:
        raise UsageError("--no-depth is for --robot sim: a ROS 2 robot is monocular when its config names no depth topic")
    _positive("--time-limit", ns.time_limit, 1e6)
    for flag, given in (("--memory", getattr(ns, "memory", None) is not None),
                        ("--save", getattr(ns, "save", None) is not None),
                        ("--vlm-profile", getattr(ns, "vlm_profile", None) is not None),
                        ("--vlm-family", getattr(ns, "vlm_family", None) is not None)):
        if given:
            raise UsageError(f"{flag} is not available with --robot ros2")


def run_ros2_command(ns: argparse.Namespace, tree: str, args: Mapping[str, Any], vlm_options: Mapping[str, Any],
                     extra_summary: Optional[Callable[[], Mapping[str, Any]]] = None,
                     on_recorder: Optional[Callable[[Any], None]] = None) -> int:
    """``treehound run --robot ros2`` (and ``ask``) after the shared checks: runs, prints, exits.

    ``--record``/``--live`` record or serve the frames the tree observed (no scene: the world is
    not known); ``on_recorder`` gets the recorder (``ask`` hands it the LLM's verdict).
    """
    check_robot_flags(ns)
    try:
        from ros2.robot import RobotLinkError  # the DDS binding is an optional extra
    except ImportError as error:
        raise UsageError(str(error)) from None
    from treehound.robot_run import (DEFAULT_TIME_LIMIT_S, Stopped, check_ros2_detector, load_config,
                                     print_summary, run_on_robot)
    from treehound.watch import status_printer

    config = load_config(ns.robot_config)
    detector = ns.detector or "yolo"
    check_ros2_detector(detector)
    needs_vlm = "query" in args or bool(args.get("mission_args"))
    if ns.vlm == "sim" and needs_vlm and args.get("pattern") != "yolo_only":
        raise UsageError("the simulated VLM reads the simulator's truth: on a ROS 2 robot use --vlm openai "
                         "(or --pattern yolo_only)")
    from treehound.recording.command import finish_recorder, recorder_from_args

    recorder = recorder_from_args(ns)  # before the robot is contacted
    if recorder is not None and on_recorder is not None:
        on_recorder(recorder)
    holder: dict[str, Any] = {}
    on_tick = status_printer(f"ros2:{config.name}", ns.quiet, ns.every, lambda: holder["robot"])
    try:
        summary, _ = run_on_robot(config, tree, args, detector=detector,
                                  vlm="openai" if ns.vlm == "openai" else None, vlm_options=vlm_options,
                                  time_limit_s=ns.time_limit or DEFAULT_TIME_LIMIT_S, on_tick=on_tick,
                                  on_robot=lambda robot: holder.__setitem__("robot", robot),
                                  keep_latency_samples=bool(getattr(ns, "latency", False)), recorder=recorder)
    except RobotLinkError as error:
        print(f"treehound: error: {error}", file=sys.stderr)
        return 1
    except Stopped as stopped:
        print(f"treehound: stopped by {stopped}; zero velocity was published", file=sys.stderr)
        return EXIT_SIGNAL.get(stopped.signum, 1)
    finally:
        if recorder is not None and "summary" not in locals():
            recorder.close()
    if recorder is not None:
        finish_recorder(recorder, summary)
    if extra_summary is not None:
        summary.update(extra_summary())
    if not ns.json or not ns.quiet:
        print_summary(summary)
    if ns.json:
        print(json.dumps(summary, sort_keys=True, default=str))
    if summary["outcome"] == "error":
        print(f"treehound: error: {summary['error']}", file=sys.stderr)
        return 2
    return 0

"""One episode: a scenario, a robot, a detector, a mission tree, run to its end (SIMULATION).

Why: the CLI, the scenario tests and the benchmarks all do the same wiring. Doing it in one
place keeps them comparable: the same seeds, the same context handed to the tree factory,
the same summary.
"""

from __future__ import annotations

import gc
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Optional

import numpy as np
import py_trees

from perception.latency import LatencyMonitor
from perception.memory import SpatialMemory
from perception.vlm.client import Vlm
from perception.vlm.openai_backend import OpenAIVlmBackend, OpenAIVlmSettings
from perception.yolo import DEFAULT_THREADS, NAMED_DETECTORS, load_detector, named_detector
from perception.yolo_backends import check_backend
from robot_api.mux import VelocityMux
from sim.robot import SimRobot
from sim.runner import ScriptedInputs, summarise
from sim.scenarios import Scenario, get_scenario
from sim.sim_vlm import SimulatedVlm
from sim.truth_detector import GroundTruthDetector
from trees.driver import RunResult, run_tree
from trees.loader import DEFAULT_TREE, load_mission
from trees.mission import Mission
from trees.search import vantage_ring

DETECTORS = ("yolo", "yolo-int8", "yolo-openvino", "yolo-openvino-int8", "yolo-opencv", "yolo-auto", "truth")
#: The detector missions and suites run by default: the backend measured fastest on this
#: machine among those that agree with fp32 (``sim.detector_choice``).
MISSION_DETECTOR = "yolo-auto"
VLMS = ("sim", "openai")
#: The simulated VLM the CLI, the benchmarks and the scenario tests use unless told otherwise.
DEFAULT_VLM_PROFILE = "realistic"
DEFAULT_VLM_FAMILY = "qwen2.5-vl"  # pixel boxes in its own resize: the family easiest to get wrong
#: The names :func:`run_episode` offers a tree factory, each passed when the factory takes it
#: (``query`` when the scenario has one).
EPISODE_CONTEXT = ("robot", "detector", "target_class", "vantage_points", "budget_s", "vlm", "query")
#: The README's main job sees through the shipped YOLO model.
DEFAULT_DETECTOR = "yolo"
#: Robot seconds between the latest memory stamp and the start of a later episode.
MEMORY_GAP_S = 600.0


@dataclass
class Episode:
    """Everything a finished episode leaves behind."""

    scenario: Scenario
    robot: SimRobot
    mux: VelocityMux
    root: py_trees.behaviour.Behaviour
    result: RunResult
    summary: dict
    vlm: Optional[Vlm] = None
    mission: Optional[Mission] = None  # the tree factory's mission (pattern, phases, command), around root


def arena_vantage_points(scenario: Scenario, count: int = 6, fraction: float = 0.3) -> list[tuple[float, float]]:
    """The exploration ring for an arena: ``count`` points at ``fraction`` of its smaller side
    around its centre, starting at the robot's initial heading."""
    radius = fraction * min(scenario.arena)
    return vantage_ring((0.0, 0.0), radius, count, phase_rad=np.radians(scenario.robot[2]))


def make_detector(kind: str, robot: SimRobot, seed: int, monitor: Optional[LatencyMonitor] = None,
                  threads: Optional[int] = None) -> Any:
    """Builds the detector named ``kind`` for ``robot``.

    Args:
        kind: ``"yolo"`` (the shipped fp32 ONNX model, run by onnxruntime), ``"yolo-int8"``
            (the same model quantised to int8), ``"yolo-openvino"`` / ``"yolo-openvino-int8"``
            (either run by OpenVINO, an optional extra), ``"yolo-opencv"`` (fp32 on OpenCV DNN),
            ``"yolo-auto"`` (the fastest of those that agrees with fp32 on this machine: cached,
            measured once when not, see :func:`sim.detector_choice.resolve_auto`), ``"truth"``
            (the simulator's ground truth), or a path to a ``.onnx``/``.pt`` model.
        robot: the robot whose frames are detected (the ground-truth detector reads its
            segmentation).
        seed: seeds the ground-truth detector's noise and misses.
        monitor: gets an ONNX detector's pre/inference/post milliseconds.
        threads: the ONNX detector's backend threads (None: 2; an eval worker passes 1).

    Returns:
        The detector; a YOLO one says its ``backend_name`` (``"onnxruntime-int8"``), and the
        ``yolo-auto`` one also its ``choice`` (a ``perception.detector_choice.Choice``).

    Raises:
        ValueError: for an unknown detector kind (``perception.yolo.ModelError`` for a bad model
            file or a backend that is not installed).
    """
    threads = DEFAULT_THREADS if threads is None else threads
    if kind == "truth":
        return GroundTruthDetector(robot, seed=seed)
    if kind == "yolo-auto":
        from sim.detector_choice import resolve_auto

        choice = resolve_auto(threads)
        detector = named_detector(choice.kind, threads=threads, monitor=monitor)
        detector.choice = choice
        return detector
    if kind in NAMED_DETECTORS:
        return named_detector(kind, threads=threads, monitor=monitor)
    if kind.lower().endswith(".onnx"):
        return load_detector(kind, monitor=monitor, threads=threads)
    if kind.lower().endswith(".pt"):
        return load_detector(kind)
    raise ValueError(f"unknown detector {kind!r} (known: {', '.join(DETECTORS)}, or a .onnx/.pt path)")


def check_detector(kind: str) -> None:
    """Refuses, without a robot, a detector :func:`make_detector` would refuse by its name: an
    unknown name, a model path that is not a file, or a backend that is not installed (a
    suite checks its detectors so before its first episode).

    Raises:
        ValueError: the words :func:`make_detector` uses, or ``"detector model not found: PATH"``.
    """
    if isinstance(kind, str) and kind in NAMED_DETECTORS:
        check_backend(NAMED_DETECTORS[kind][0])
        return
    if isinstance(kind, str) and kind in DETECTORS:
        return
    if isinstance(kind, str) and kind.lower().endswith((".onnx", ".pt")):
        if not Path(kind).is_file():
            raise ValueError(f"detector model not found: {kind}")
        return
    raise ValueError(f"unknown detector {kind!r} (known: {', '.join(DETECTORS)}, or a .onnx/.pt path)")


def check_detector_class(detector: Any, target_class: Optional[str]) -> None:
    """Refuses a detector that cannot report the class the mission looks for.

    Raises:
        ValueError: ``target_class`` is not among the detector's ``class_names``.
    """
    names = list(getattr(detector, "class_names", None) or [])
    if target_class is not None and names and target_class not in names:
        raise ValueError(f"the detector has no class {target_class!r}, which this mission looks for "
                         f"(it knows: {', '.join(names)})")


def sim_vlm_options(options: Optional[Mapping[str, Any]] = None) -> dict[str, Any]:
    """The simulated VLM's keyword arguments for ``options``: the profile defaults to
    :data:`DEFAULT_VLM_PROFILE` and, but for the ideal profile, the family to
    :data:`DEFAULT_VLM_FAMILY` (what :func:`make_vlm` builds, and a suite checks before it runs)."""
    options = dict(options or {})
    options.setdefault("profile", DEFAULT_VLM_PROFILE)
    if options["profile"] != "ideal":
        options.setdefault("family", DEFAULT_VLM_FAMILY)
    return options


def make_vlm(kind: str, robot: SimRobot, seed: int, options: Optional[Mapping[str, Any]] = None,
             timeout_s: float = 20.0, monitor: Optional[LatencyMonitor] = None) -> Vlm:
    """Builds the VLM client: ``"sim"`` (the simulated VLM) or ``"openai"`` (an HTTP server).

    Args:
        kind: ``"sim"`` or ``"openai"``.
        robot: the robot (its clock; the simulated VLM reads its frames).
        seed: seeds the simulated VLM.
        options: keyword arguments for the backend (``SimulatedVlm`` ``profile``, ``family``,
            rates and latency, or ``OpenAIVlmSettings.from_env`` fields such as ``base_url``
            and ``model``). The simulated VLM's profile defaults to :data:`DEFAULT_VLM_PROFILE`
            and its family to :data:`DEFAULT_VLM_FAMILY`.
        timeout_s: robot seconds a request may take.
        monitor: per-stage latency: VLM time to answer (robot clock) and HTTP round trips.

    Raises:
        ValueError: unknown kind or bad options.
    """
    options = dict(options or {})
    if kind == "sim":
        backend = SimulatedVlm(robot, seed=seed, **sim_vlm_options(options))
    elif kind == "openai":
        backend = OpenAIVlmBackend(OpenAIVlmSettings.from_env(**options))
    else:
        raise ValueError(f"unknown VLM {kind!r} (known: {', '.join(VLMS)})")
    return Vlm(backend, robot.now, timeout_s=timeout_s, monitor=monitor)


def run_episode(scenario: "Scenario | str", tree: str = DEFAULT_TREE, seed: int = 0, detector: str = DEFAULT_DETECTOR,
                args: Optional[Mapping[str, Any]] = None, tick_hz: float = 10.0,
                on_tick: Optional[Callable[[int, py_trees.behaviour.Behaviour], None]] = None,
                robot_factory: Optional[Callable[[Scenario, int], SimRobot]] = None,
                close: bool = True, vlm: str = "sim", vlm_options: Optional[Mapping[str, Any]] = None,
                vlm_timeout_s: float = 20.0, memory: "SpatialMemory | str | Path | None" = None,
                clock_start_s: Optional[float] = None, recorder: Any = None, depth: bool = True,
                detector_threads: Optional[int] = None) -> Episode:
    """Runs one episode and summarises it.

    Args:
        scenario: a :class:`Scenario`, a registered name or a scenario file.
        tree: the mission spec for :func:`trees.loader.load_tree`.
        seed: the episode's seed; robot and detector seeds derive from it.
        detector: ``"yolo"``, ``"truth"`` or a model path (see :func:`make_detector`).
        args: keyword arguments for the tree factory.
        tick_hz: tick rate in simulated Hz.
        on_tick: per-tick callback ``(tick, root)``.
        robot_factory: builds the robot (default :class:`SimRobot`).
        close: free the robot's GL context at the end (ground truth stays readable).
        vlm: ``"sim"`` or ``"openai"`` (used only by trees that take a ``vlm``).
        vlm_options: options for the VLM backend (see :func:`make_vlm`).
        vlm_timeout_s: robot seconds a VLM request may take.
        memory: spatial memory (or its file path) for a memory-first mission; passed to
            the tree factory as ``memory``.
        clock_start_s: the robot clock at the start. Default 0, or with ``memory``
            :data:`MEMORY_GAP_S` after its latest stamp: the robot comes back later, so
            stamps keep increasing across episodes as they would on a real robot.
        recorder: a :class:`treehound.recording.recorder.Recorder`: started here, it records every
            tick (it observes and changes nothing); the caller finishes it with the summary.
        depth: False runs a monocular robot: the robot's observations carry no depth (see
            ``SimRobot(depth=False)``; set on the robot ``robot_factory`` builds, too).
        detector_threads: the detector's threads (None: its default); a suite's workers share
            the cores among them.

    Returns:
        The :class:`Episode`.
    """
    if not isinstance(depth, bool):
        raise ValueError(f"depth must be True or False, got {depth!r}")
    if isinstance(scenario, str):
        scenario = get_scenario(scenario)
    robot_seed, detector_seed, vlm_seed = (int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(3))
    args = dict(args or {})
    store = None
    if memory is not None:
        store = memory if isinstance(memory, SpatialMemory) else SpatialMemory(memory)
        args["memory"] = store
        if clock_start_s is None:
            clock_start_s = store.latest_stamp() + MEMORY_GAP_S if len(store) else 0.0
        errors_before = len(store.write_errors)
    robot = (robot_factory or (lambda sc, s: SimRobot(sc, seed=s, depth=depth)))(scenario, robot_seed)
    if not depth:
        robot.depth = False
    robot.clock_start_s = 0.0 if clock_start_s is None else float(clock_start_s)
    try:
        monitor = LatencyMonitor()
        robot.monitor = monitor
        det = make_detector(detector, robot, detector_seed, monitor, threads=detector_threads)
        goal = scenario.goal_object
        target_class = goal.cls if goal is not None else "sports ball"
        # The class the tree will look for: an explicit base class, or without a query the target class.
        # (The ground truth names only the classes in this world; a world without the object is a test.)
        if not isinstance(det, GroundTruthDetector):
            check_detector_class(det, args.get("base_class") or (
                None if "query" in args or scenario.query is not None else args.get("target_class", target_class)))
        client = make_vlm(vlm, robot, vlm_seed, vlm_options, vlm_timeout_s, monitor)
        # The tree gets the mux, never the bare robot: its leaves publish to the mission source,
        # the scripted joystick to teleop, and only the mux calls the robot's command().
        mux = robot if isinstance(robot, VelocityMux) else VelocityMux(robot)
        if recorder is not None:
            recorder.start(robot, mux, client, metadata={"scenario": scenario.name, "tree": tree, "seed": seed,
                                                         "detector": detector, "vlm": vlm, "tick_hz": tick_hz})
            on_tick = recorder.chain(on_tick)
        context = {
            "robot": mux,
            "detector": det,
            "target_class": target_class,
            "vantage_points": arena_vantage_points(scenario),
            "budget_s": 0.9 * scenario.time_limit_s,
            "vlm": client,
        }
        if scenario.query is not None:
            context["query"] = scenario.query
        mission = load_mission(tree, context=context, args=args)
        root = mission.root
        mission.mux = mux  # the text view shows its active source
        if mission.vlm is None:  # a tree of the user's own asks this client too: the driver watches its health
            mission.vlm = client
        # The mission's budget is sized for the time limit; a memory-first mission's local search is on top.
        result = run_tree(root, mux, tick_hz=tick_hz, time_limit_s=scenario.time_limit_s + mission.grace_s,
                          on_tick=on_tick, monitor=monitor, inputs=ScriptedInputs(scenario.teleop, scenario.estop))
        summary = summarise(result, mux, scenario, monitor, mission)
        summary.update({"tree": tree, "seed": seed, "detector": detector,
                        "pattern": mission.pattern,
                        "vlm": vlm, "vlm_calls": client.stats.calls, "vlm_rejections": client.stats.rejections,
                        "vlm_control_questions": client.trust.controls, "vlm_control_yes": client.trust.control_yes,
                        "vlm_distrusted": client.trust.distrusted,
                        "vlm_open_questions": client.stats.open_questions,
                        "vlm_open_disagreed": client.stats.open_disagreed,
                        "vlm_self_contradicted": client.stats.self_contradicted})
        # Which forward pass saw the frames: yolo-auto (and a suite's resolved choice) says what it ran.
        summary["detector_backend"] = getattr(det, "backend_name", detector)
        choice = getattr(det, "choice", None)
        if choice is not None:
            summary["detector_resolved"] = choice.kind
        if vlm == "sim":
            summary.update({"vlm_profile": client.backend.profile, "vlm_family": client.backend.family})
        if store is not None:
            summary["memory_errors"] = store.write_errors[errors_before:]  # refused writes, never silent
        return Episode(scenario=scenario, robot=robot, mux=mux, root=root, result=result, summary=summary, vlm=client,
                       mission=mission)
    finally:
        backend_close = getattr(getattr(locals().get("client"), "backend", None), "close", None)
        if backend_close is not None:
            backend_close()
        if close:
            robot.close()
        if store is not None and not isinstance(memory, SpatialMemory):
            store.close()
        # A py_trees tree is a web of reference cycles (children point at their parent,
        # composites keep their tick generators), so an episode the caller has dropped is
        # freed only by the cyclic collector, whose thresholds count Python objects and know
        # nothing of the native weight hanging off them (MuJoCo models, onnxruntime sessions
        # with their thread pools). Collecting here frees the previous episode's world,
        # detector and threads before the next one is built: RSS and threads stay flat.
        gc.collect()

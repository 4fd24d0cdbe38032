"""``treehound perceive BAG --query "red ball" --out DIR``: the mission's perception over a ROS 2 bag.

Why: the detector, the tracker and the VLM's verification can be judged on a real robot's
camera only by driving the robot, unless its recording is played to them. This command plays a
bag (``ros2.bag``) as a robot without a body (``treehound.perceive_robot.BagRobot``) and ticks
the pattern's tree (``trees.missions.find_object``; ``yolo_only`` with ``--vlm none``) at 10 Hz
of bag time through the house driver, so the detector runs at its rate and the tracker and the
VLM's locate/verify on the pattern's schedule. It writes into ``--out``:

* ``summary.json``: frames, detections per class, the target track over time (ids, labels,
  hits from the blackboard), verdicts, VLM calls, per-stage latency, and with labels (``--labels``
  or the sim's ``/truth/detections``) precision/recall of the detector and of the target;
* ``perceive.mcap``: the camera with the boxes, the target track and the verdicts, and the
  tree, for Foxglove (``treehound replay`` reads it too);
* with ``--frames``, ``frames/NNNNNN.png``: each frame the detector ran on, annotated.

Bad input (a missing path, not a bag, a corrupt one, no or an unknown or an ambiguous camera
topic, bad labels, ``--out`` at a file) is one line and exit status 2, before any work.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any, Optional

from treehound.usage import UsageError

TICK_HZ = 10.0


def add_perceive_parser(sub: "argparse._SubParsersAction") -> None:
    """Adds ``treehound perceive``."""
    p = sub.add_parser("perceive", help="run the mission's perception over a ROS 2 bag (MCAP or SQLite)")
    p.add_argument("bag", help="a rosbag2 directory, or one .mcap/.db3 file")
    p.add_argument("--query", required=True, help="the object in words, e.g. 'red ball'")
    p.add_argument("--detector", default="yolo", help="yolo (default), yolo-int8, or a .onnx/.pt model path")
    p.add_argument("--vlm", default="none", choices=["none", "openai"],
                   help="none (default: the detector alone, pattern yolo_only) or an OpenAI-compatible server")
    p.add_argument("--vlm-url", default=None, help="server base URL (default: $TREEHOUND_VLM_URL or $OPENAI_BASE_URL)")
    p.add_argument("--vlm-model", default=None, help="served model name (default: $TREEHOUND_VLM_MODEL)")
    p.add_argument("--pattern", default=None, help="sequential (default with a VLM), parallel, adaptive, vlm_only, "
                   "yolo_only (the only one with --vlm none)")
    p.add_argument("--camera-topic", default=None, help="the colour camera topic (default: the bag's only one)")
    p.add_argument("--no-depth", action="store_true", help="ignore the bag's depth (the monocular path)")
    p.add_argument("--labels", default=None, metavar="FILE.jsonl",
                   help='per-frame boxes, one JSON object a line: {"stamp": s, "boxes": [{"label", "x1", ...}]}')
    p.add_argument("--frames", action="store_true", help="also write each detected frame, annotated, as PNG")
    p.add_argument("--out", required=True, metavar="DIR", help="where the summary, the MCAP and the PNGs go")



def check_inputs(ns: argparse.Namespace) -> dict[str, Any]:
    """Every check before any work: options, output folder, labels, then the bag itself.

    Returns:
        ``{"bag", "labels", "pattern"}``.

    Raises:
        UsageError: the first thing wrong, in one line.
    """
    from perception.params import require_query
    from ros2.bag import BagError, open_bag
    from sim.episode import check_detector
    from trees.patterns import PatternSettings
    from treehound.cli_checks import check_output_dir
    from treehound.perceive_output import read_labels

    try:
        require_query(ns.query, name="--query")
    except ValueError as error:
        raise UsageError(str(error)) from None
    if ns.detector == "truth":
        raise UsageError("--detector truth is the simulator's; a bag needs a model (yolo, yolo-int8 or a path)")
    try:
        check_detector(ns.detector)
    except ValueError as error:
        raise UsageError(f"--detector: {error}") from None
    pattern = ns.pattern or ("yolo_only" if ns.vlm == "none" else "sequential")
    if ns.vlm == "none" and pattern != "yolo_only":
        raise UsageError(f"--pattern {pattern} asks a VLM: give --vlm openai, or leave --pattern out")
    if ns.vlm == "none" and (ns.vlm_url or ns.vlm_model):
        raise UsageError("--vlm-url and --vlm-model need --vlm openai")
    PatternSettings.from_mapping({"pattern": pattern})
    out = Path(ns.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} is a file, not a folder")
    check_output_dir(out, "--out")
    labels = read_labels(Path(ns.labels)) if ns.labels is not None else None
    if labels is not None and not Path(ns.labels).is_file():
        raise UsageError(f"--labels {ns.labels}: no such file")
    from treehound.perceive_recording import is_recording, open_recording

    try:
        bag = open_recording(ns.bag) if is_recording(ns.bag) else open_bag(ns.bag, ns.camera_topic)
    except BagError as error:
        raise UsageError(str(error)) from None
    return {"bag": bag, "labels": labels, "pattern": pattern}


def cmd_perceive(ns: argparse.Namespace) -> int:
    """Runs ``treehound perceive``; prints one line and the summary's path."""
    checked = check_inputs(ns)
    summary = run_perceive(checked["bag"], ns.query, ns.detector, checked["pattern"], Path(ns.out),
                           vlm=ns.vlm, vlm_options={"base_url": ns.vlm_url, "model": ns.vlm_model},
                           labels=checked["labels"], frames=ns.frames, depth=not ns.no_depth)
    target = summary["target"]
    print(f"perceived {summary['frames']['detected']} of {summary['frames']['in_bag']} frames of "
          f"{summary['camera_topic']}: target " + (f"track {target['track_id']} ({target['label']}, {target['hits']} hits)"
                                                   if target else "none") + f"; wrote {Path(ns.out) / 'summary.json'}")
    return 0


def run_perceive(bag: Any, query: str, detector: str, pattern: str, out: Path, vlm: str = "none",
                 vlm_options: Optional[dict] = None, labels: Optional[list] = None, frames: bool = False,
                 depth: bool = True) -> dict[str, Any]:
    """Plays ``bag`` to the pattern's tree and writes the summary, the MCAP and the PNGs into ``out``.

    Args:
        bag: the opened :class:`ros2.bag.CameraBag`.
        query: the object in words.
        detector: ``yolo``, ``yolo-int8`` or a model path.
        pattern: the pattern's name (``yolo_only`` without a VLM).
        out: the output folder (created).
        vlm: ``none`` or ``openai``.
        vlm_options: ``base_url`` and ``model`` for ``openai``.
        labels: read labels (:func:`treehound.perceive_output.read_labels`); None: the bag's truth, if any.
        frames: also write annotated PNGs.
        depth: use the bag's depth.

    Returns:
        The summary (as written to ``summary.json``).
    """
    from behaviours import keys
    from perception.latency import LatencyMonitor
    from perception.vlm.client import Vlm
    from robot_api.mux import VelocityMux
    from sim.episode import make_detector
    from trees.driver import run_tree
    from trees.missions import find_object
    from treehound.perceive_output import BagRecorder, annotation_boxes, write_png
    from treehound.perceive_robot import BagRobot, PacedVlmBackend

    out.mkdir(parents=True, exist_ok=True)
    monitor = LatencyMonitor()
    pacer = client = None
    if vlm == "openai":
        from perception.vlm.openai_backend import OpenAIVlmBackend, OpenAIVlmSettings

        options = {k: v for k, v in (vlm_options or {}).items() if v is not None}
        pacer = PacedVlmBackend(OpenAIVlmBackend(OpenAIVlmSettings.from_env(**options)))
    robot = BagRobot(bag, depth=depth, pacer=pacer, lead_s=1.0 / TICK_HZ)
    if pacer is not None:
        client = Vlm(pacer, robot.now, timeout_s=20.0, monitor=monitor)
    det = make_detector(detector, None, 0, monitor)  # type: ignore[arg-type]
    mux = VelocityMux(robot)
    duration = bag.end - bag.start + 1.0 / TICK_HZ
    mission = find_object(mux, det, query=query, vlm=client, pattern=pattern, budget_s=duration + 1.0)
    if mission.vlm is None:
        mission.vlm = client
    from perception.vocabulary import detector_class_for

    target_class = detector_class_for(query, list(getattr(det, "class_names", []) or [])) or "object"
    recorder = BagRecorder(out / "perceive.mcap")
    recorder.start(robot, mux, client, metadata={"bag": str(bag.path), "camera_topic": bag.camera_topic,
                                                 "query": query, "detector": detector, "pattern": pattern,
                                                 "vlm": vlm, "tick_hz": TICK_HZ})
    if frames:
        (out / "frames").mkdir(exist_ok=True)
    state: dict[str, Any] = {"calls": 0, "detected": [], "track": None, "tracks": [], "verdicts": [], "per_class": {}}

    def on_tick(tick: int, root: Any) -> None:
        calls = keys.peek(keys.DETECTOR_CALLS) or 0
        observation = keys.peek(keys.OBSERVATION)
        if calls != state["calls"] and observation is not None:
            state["calls"] = calls
            dets = tuple(keys.peek(keys.DETECTIONS) or ())
            if not state["detected"] or state["detected"][-1][0] != observation.stamp:
                state["detected"].append((observation.stamp, dets))
                for d in dets:
                    state["per_class"][d.label] = state["per_class"].get(d.label, 0) + 1
                if frames:
                    write_png(out / "frames" / f"{len(state['detected']):06d}.png", robot.rgb(robot.frame_index),
                              annotation_boxes(robot.now()))
        track = keys.peek(keys.TARGET_TRACK)
        if track is not None:
            state["track"] = track
            last = state["tracks"][-1] if state["tracks"] else None
            if last is None or last["track_id"] != track.track_id or last["label"] != track.label:
                state["tracks"].append({"t": round(robot.now(), 3), "track_id": track.track_id, "label": track.label,
                                        "hits": track.hits, "last_seen": round(track.last_seen, 3)})
            else:
                last.update(hits=track.hits, last_seen=round(track.last_seen, 3), until=round(robot.now(), 3))
        verdict = keys.peek(keys.VERDICT)
        if verdict is not None and (not state["verdicts"] or state["verdicts"][-1]["stamp"] != round(verdict.stamp, 3)):
            state["verdicts"].append({"t": round(robot.now(), 3), "track_id": verdict.track_id, "match": verdict.match,
                                      "confidence": round(verdict.confidence, 3), "stamp": round(verdict.stamp, 3),
                                      "reason": verdict.reason[:200]})

    try:
        result = run_tree(mission, mux, tick_hz=TICK_HZ, time_limit_s=duration, on_tick=recorder.chain(on_tick),
                          settle_s=0.0, monitor=monitor)
        summary = _summary(bag, robot, result, state, monitor, client, labels, target_class, query, detector, pattern)
        recorder.finish(summary)
    finally:
        recorder.close()
        close = getattr(getattr(client, "backend", None), "close", None)
        if close is not None:
            close()
    summary["recording_error"] = recorder.error
    (out / "summary.json").write_text(json.dumps(summary, indent=2, sort_keys=True, default=str) + "\n")
    return summary


def _summary(bag: Any, robot: Any, result: Any, state: dict, monitor: Any, client: Any, labels: Optional[list],
             target_class: str, query: str, detector: str, pattern: str) -> dict[str, Any]:
    from perception.latency import fps
    from treehound.perceive_output import detector_scores, labels_at, target_truth

    size = (robot.intrinsics.width, robot.intrinsics.height)
    if labels is not None:
        source = "labels"
        truth_of = lambda t: labels_at(labels, t)  # noqa: E731
    elif bag.truth:
        source = "/truth/detections"
        truth_of = lambda t: (None if (d := bag.truth_for(t, size)) is None  # noqa: E731
                              else tuple((x.label, x.box) for x in d))
    else:
        source, truth_of = None, None
    track = state["track"]
    verdicts = state["verdicts"]
    latency = monitor.summary()
    summary: dict[str, Any] = {
        "bag": str(bag.path), "camera_topic": bag.camera_topic, "query": query, "target_class": target_class,
        "detector": detector, "pattern": pattern, "tick_hz": TICK_HZ,
        "bag_time_s": [round(bag.start, 3), round(bag.end, 3)],
        "depth": "bag" if robot.use_depth else "none (monocular path)",
        "camera_info": "bag" if bag.intrinsics is not None else "assumed (60 deg horizontal field of view)",
        "mount": "/tf_static" if bag.mount is not None else "assumed (0.3 m above the base, level)",
        "odometry": bool(bag.odometry),
        "frames": {"in_bag": len(bag.frames), "detected": len(state["detected"])},
        "detections_per_class": dict(sorted(state["per_class"].items())),
        "tracks": state["tracks"],
        "target": None if track is None else {"track_id": track.track_id, "label": track.label, "hits": track.hits,
                                              "last_seen": round(track.last_seen, 3),
                                              "box": [round(v, 1) for v in (track.box.x1, track.box.y1,
                                                                            track.box.x2, track.box.y2)]},
        "verdicts": verdicts, "verified": any(v["match"] for v in verdicts),
        "mission_status": result.status.name.lower(), "timed_out": result.timed_out, "ticks": result.ticks,
        "error": result.error,
        "commands_recorded": len(robot.commands),
        "vlm_calls": 0 if client is None else client.stats.calls,
        "vlm_rejections": 0 if client is None else client.stats.rejections,
        "vlm_errors": result.vlm_errors,
        "detector_errors": result.detector_errors,
        "latency_ms": latency, "detector_fps": fps(latency),
        "truth_source": source,
    }
    if truth_of is not None:
        scored = [(dets, t) for stamp, dets in state["detected"] if (t := truth_of(stamp)) is not None]
        summary["detector_scores"] = detector_scores(scored)
        summary["target_scores"] = None if track is None else target_truth(track, truth_of(track.stamp), target_class)
    return summary

"""The recorder: writes a run as MCAP with the Foxglove SDK while the runner ticks, and serves it live.

Why: an engineer looks at a failed mission in Foxglove, the field's viewer, which knows the
well-known Foxglove schemas without a plugin. The recorder observes the tick (after the tree
has ticked, through the runner's ``on_tick``), the VLM client (its ``observer``), the LLM's
verdict and the log, and never changes the run: it reads state, renders nothing the run
would see (a colour frame it needs is rendered beside the run's and its frame counter left
as it was), consumes no random numbers, and every stamp is ROBOT time (the sim clock). The
trace hash is the same with and without it. A live viewer (``--live``) gets the same
messages through the same context (:mod:`treehound.recording.live`).

What survives a crash: the SDK's writer buffers messages in chunks and writes a chunk when
it is full; the recorder also finishes a chunk every ``flush_every_s`` robot seconds. A run
killed with SIGKILL leaves a file without its summary section, whose complete chunks a
streaming reader (``mcap``'s ``StreamReader``) still reads; only the last seconds are lost.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any, Callable, Mapping, Optional

import cv2
import foxglove
import numpy as np
import py_trees
from foxglove import channels as fxc
from foxglove import messages as fxm

from behaviours import keys
from treehound.recording import topics
from treehound.recording.live import Sinks
from treehound.recording.messages import answer_record, box_points, json_schema_channel, robot_transforms, stamp, world_scene
from treehound.recording.seen_grid import GridWriter
from treehound.recording.tree_state import feedback, statuses, structure

#: JPEG quality of the camera channel: boxes and colours stay readable at a few MB per minute.
JPEG_QUALITY = 80
#: Target uncompressed chunk size: small, so a killed run loses little.
CHUNK_SIZE = 256 * 1024
#: Robot seconds between forced chunk ends (what a SIGKILL can lose at most, roughly).
FLUSH_EVERY_S = 2.0
#: Robot seconds a VLM box stays drawn on the camera after its answer came.
VLM_BOX_HOLD_S = 2.0

_MUJOCO_TO_OPTICAL = np.diag([1.0, -1.0, -1.0])

_log = logging.getLogger(__name__)


class RecordingError(RuntimeError):
    """The recording could not be opened or written (the run itself is not affected)."""


class ObservedToolsBackend:
    """An LLM tools backend that hands each request and raw reply to a recorder, unchanged.

    Args:
        backend: the real backend (``complete(payload) -> body``).
        recorder: gets ``(payload, body)`` of each exchange.
    """

    def __init__(self, backend: Any, recorder: "Recorder") -> None:
        self._backend = backend
        self._recorder = recorder

    def complete(self, payload: Any) -> Any:
        body = self._backend.complete(payload)
        self._recorder.llm_exchange(payload, body)
        return body

    def __getattr__(self, name: str) -> Any:
        return getattr(self._backend, name)


class _LogHandler(logging.Handler):
    """Python log records onto the recording's Log channel, stamped with robot time."""

    def __init__(self, recorder: "Recorder") -> None:
        super().__init__(level=logging.INFO)
        self.recorder = recorder

    def emit(self, record: logging.LogRecord) -> None:
        try:
            self.recorder.log(record.getMessage(), level=record.levelno, name=record.name,
                              file=record.pathname, line=record.lineno)
        except Exception:  # a log line must never break the run
            pass


class Recorder:
    """Writes one run to an MCAP file, serves it live, or both (see the module docstring for what and why).

    Args:
        path: the ``.mcap`` file (overwritten if it exists), or None (live only).
        chunk_size: target uncompressed chunk size in bytes.
        flush_every_s: robot seconds between forced chunk ends.
        jpeg_quality: the camera channel's JPEG quality.
        live: ``(host, port)`` to serve the channels on (:mod:`treehound.recording.live`), or None.

    Raises:
        RecordingError: the file cannot be created or the address cannot be served on.

    Use: ``start(...)`` once the robot, mux and VLM exist; ``on_tick`` after every tick
    (:meth:`chain` wraps a caller's own ``on_tick``); ``llm(...)`` when a verdict comes;
    ``finish(summary)`` at the end; ``close()`` always (also a context manager). The robot is
    the simulator's (rendered frames, the world as a scene) or a ROS 2 robot (the frames the
    tree observed, with their own stamps; no scene).
    """

    def __init__(self, path: "str | Path | None", chunk_size: int = CHUNK_SIZE, flush_every_s: float = FLUSH_EVERY_S,
                 jpeg_quality: int = JPEG_QUALITY, live: Optional[tuple[str, int]] = None) -> None:
        self.path = None if path is None else Path(path)
        self.flush_every_s = flush_every_s
        self.jpeg_quality = int(jpeg_quality)
        self.context = foxglove.Context()
        options = foxglove.mcap.MCAPWriteOptions(chunk_size=chunk_size, compression=foxglove.mcap.MCAPCompression.Zstd,
                                                 profile="", compression_threads=0)
        try:
            self.writer = Sinks(self.context, self.path, live, options)  # one context: the file and the viewers
        except RuntimeError as error:
            raise RecordingError(str(error)) from None
        ctx = self.context
        self.camera = fxc.CompressedImageChannel(topics.CAMERA, context=ctx)
        self.camera_info = fxc.CameraCalibrationChannel(topics.CAMERA_INFO, context=ctx)
        self.annotations = fxc.ImageAnnotationsChannel(topics.ANNOTATIONS, context=ctx)
        self.tf = fxc.FrameTransformsChannel(topics.TF, context=ctx)
        self.scene = fxc.SceneUpdateChannel(topics.SCENE, context=ctx)
        self.seen_map = GridWriter(fxc.GridChannel(topics.SEEN_MAP, context=ctx), lambda: keys.peek(keys.SEEN_MAP))
        self.log_channel = fxc.LogChannel(topics.LOG, context=ctx)
        self.cmd_vel = json_schema_channel(topics.CMD_VEL, ctx, {"vx": {"type": "number"}, "wz": {"type": "number"},
                                                                  "source": {"type": ["string", "null"]}})
        self.mux_channel = json_schema_channel(topics.MUX, ctx, {"active": {"type": ["string", "null"]},
                                                                  "live": {"type": "array"},
                                                                  "locks": {"type": "array"},
                                                                  "output": {"type": "array"}})
        self.tree = json_schema_channel(topics.TREE, ctx, {"tick": {"type": "integer"}, "t": {"type": "number"},
                                                            "statuses": {"type": "string"},
                                                            "feedback": {"type": "array"},
                                                            "line": {"type": "string"}, "phase": {"type": "string"},
                                                            "blackboard": {"type": "object"},
                                                            "extra": {"type": "object"}})
        self.tree_structure = json_schema_channel(topics.TREE_STRUCTURE, ctx, {"names": {"type": "string"},
                                                                                "root": {"type": "object"}})
        self.vlm_channel = json_schema_channel(topics.VLM, ctx, {"event": {"type": "string"},
                                                                  "id": {"type": "integer"},
                                                                  "kind": {"type": "string"}})
        self.llm_channel = json_schema_channel(topics.LLM, ctx, {"sentence": {"type": "string"},
                                                                  "verdict": {"type": "object"}})
        self.summary_channel = json_schema_channel(topics.SUMMARY, ctx, {"outcome": {"type": "string"}})
        self.robot: Any = None  # the robot, mux and VLM client are bound by start()
        self.mux = self.vlm = None
        self.frames = self.ticks = 0
        self.error: Optional[str] = None
        self._pending: list[Callable[[], None]] = []
        self._llm_exchanges: list[dict[str, Any]] = []
        self._vlm_regions: dict[int, tuple[Any, float]] = {}
        self._vlm_boxes: list[tuple[float, str, float, tuple[float, float, float, float]]] = []
        self._last_flush = 0.0
        self._last_phase: Optional[str] = None
        self._last_source: Any = ()
        self._last_frame: Optional[float] = None
        self._handler: Optional[_LogHandler] = None
        self._closed = False

    # ------------------------------------------------------------------ lifecycle

    def start(self, robot: Any, mux: Any, vlm: Any = None, metadata: Optional[Mapping[str, Any]] = None) -> None:
        """Binds the run: the simulated robot (its clock, camera, world), the mux, the VLM client.

        Args:
            robot: the :class:`sim.robot.SimRobot`.
            mux: the :class:`robot_api.mux.VelocityMux` in front of it.
            vlm: the :class:`perception.vlm.client.Vlm` client (its ``observer`` is set here).
            metadata: written as the file's ``treehound.run`` metadata record (values as text).
        """
        self.robot, self.mux, self.vlm = robot, mux, vlm
        self._last_flush = robot.now()
        if metadata:
            self.writer.write_metadata(topics.METADATA_NAME, {str(k): str(v) for k, v in metadata.items()})
        if vlm is not None:
            vlm.observer = self._on_vlm
        self._handler = _LogHandler(self)
        logging.getLogger().addHandler(self._handler)
        self._guard(self._write_scene)
        self.log("recording started")
        for write in self._pending:
            self._guard(write)
        self._pending.clear()

    def chain(self, on_tick: Optional[Callable[[int, py_trees.behaviour.Behaviour], None]]
              ) -> Callable[[int, py_trees.behaviour.Behaviour], None]:
        """An ``on_tick`` that records the tick, then calls the caller's ``on_tick`` (if any)."""
        def both(tick: int, root: py_trees.behaviour.Behaviour) -> None:
            self.on_tick(tick, root)
            if on_tick is not None:
                on_tick(tick, root)
        return both

    def finish(self, summary: Mapping[str, Any]) -> None:
        """Writes the world as it ended and the run's summary, then closes the file."""
        if self.robot is not None and not self._closed:
            self.log(f"run ended: {summary.get('outcome')}")
            self._guard(self._write_scene)
            now = self.robot.now()
            self._guard(lambda: self.seen_map.tick(now, force=True))
            self._guard(lambda: self.summary_channel.log(json.dumps(dict(summary), sort_keys=True, default=str),
                                                         log_time=topics.to_ns(now)))
        self.close()

    def close(self) -> None:
        """Closes the file (idempotent); the VLM observer and log handler are removed."""
        if self._closed:
            return
        self._closed = True
        if self._handler is not None:
            logging.getLogger().removeHandler(self._handler)
        if self.vlm is not None and getattr(self.vlm, "observer", None) == self._on_vlm:
            self.vlm.observer = None
        try:
            self.writer.close()
        except Exception as error:
            self.error = self.error or f"closing the recording failed: {error}"

    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def _guard(self, write: Callable[[], None]) -> None:
        """Runs one write; the first failure stops the recording (never the run) and is kept in ``error``."""
        if self.error is not None or self._closed:
            return
        try:
            write()
        except Exception as error:
            self.error = f"recording stopped: {type(error).__name__}: {error}"

    # ------------------------------------------------------------------ the tick

    def on_tick(self, tick: int, root: py_trees.behaviour.Behaviour) -> None:
        """Records one tick: the tree, the command, the mux, the transforms, a rendered frame."""
        if self.robot is None:
            raise RecordingError("Recorder.start() was not called before the first tick")
        self._guard(lambda: self._record_tick(tick, root))

    def _record_tick(self, tick: int, root: py_trees.behaviour.Behaviour) -> None:
        from trees.driver import trace_line
        from treehound.watch import robot_lines
        from trees.render import blackboard_values, mission_phase

        robot, mux = self.robot, self.mux
        now = robot.now()
        ns = topics.to_ns(now)
        if tick == 1 or self.ticks == 0:
            self.tree_structure.log(json.dumps({"names": " ".join(n.name for n in root.iterate()),
                                                "root": structure(root)}), log_time=ns)
        self.ticks += 1
        machine_phase = keys.peek(keys.MISSION_PHASE)
        if machine_phase is not None and root.status == py_trees.common.Status.RUNNING:
            phase = f"{machine_phase} (state machine)"
        else:
            phase = mission_phase(root)
        pose, cmd = robot.pose(), robot.last_command
        mux_status = mux.status() if mux is not None else None
        self.tree.log(json.dumps({
            "tick": tick, "t": now, "statuses": statuses(root), "feedback": feedback(root),
            "line": trace_line(tick, robot, root, mux), "phase": phase, "mux": mux_status,
            "blackboard": blackboard_values(), "extra": robot_lines(pose, cmd),
        }), log_time=ns)
        source = None if mux is None else mux.active
        self.cmd_vel.log(json.dumps({"vx": cmd.vx, "wz": cmd.wz, "source": source}), log_time=ns)
        if mux_status is not None:
            self.mux_channel.log(json.dumps(mux_status, default=list), log_time=ns)
        if phase != self._last_phase:
            self.log(f"phase: {phase}")
            self._last_phase = phase
        if source != self._last_source and mux is not None:
            self.log(f"mux: {source or 'none (zero)'} drives the robot")
            self._last_source = source
        self._write_tf(now, pose)
        self.seen_map.tick(now)
        frame = self._rendered_rgb(now)
        if frame is not None:
            self._write_frame(now, *frame)
        if now - self._last_flush >= self.flush_every_s - 1e-9:
            self.writer.flush()
            self._last_flush = now

    def _rendered_rgb(self, now: float) -> Optional[tuple[np.ndarray, float, Any]]:
        """``(rgb, its stamp, intrinsics)`` of this step's colour frame if the run took one, else None.

        A simulated run that rendered only segmentation (the ground-truth detector) gets a colour
        pass here, beside the run's: it consumes no random numbers and the camera's frame count is
        restored, so the run's summary and trace do not change. A ROS 2 robot renders nothing: its
        frame is the observation the tree took, once, with the frame's own stamp.
        """
        robot = self.robot
        if not hasattr(robot, "rendered_channels"):
            observation = keys.peek(keys.OBSERVATION)
            if observation is None or observation.stamp == self._last_frame:
                return None
            self._last_frame = observation.stamp
            return observation.rgb, observation.stamp, observation.intrinsics
        frame = robot.rendered_channels()
        if not frame:
            return None
        if "rgb" in frame:
            return frame["rgb"], now, robot.intrinsics
        camera = robot.camera
        counted = camera.frames
        rgb, _ = camera.render_rgbd(robot.data)
        camera.frames = counted
        return rgb, now, robot.intrinsics

    def _write_tf(self, now: float, pose: Any) -> None:
        robot = self.robot
        camera = None
        if hasattr(robot, "data"):  # the simulator: MuJoCo's camera, every tick
            cam_id = robot.camera.camera_id
            camera = (robot.data.cam_xpos[cam_id],
                      np.asarray(robot.data.cam_xmat[cam_id], dtype=np.float64).reshape(3, 3) @ _MUJOCO_TO_OPTICAL)
        elif (observation := keys.peek(keys.OBSERVATION)) is not None:  # a ROS 2 robot: the last frame's mount
            camera = (observation.camera_pose.position, observation.camera_pose.rotation)
        self.tf.log(robot_transforms(now, pose.x, pose.y, pose.yaw, camera), log_time=topics.to_ns(now))

    def _write_frame(self, now: float, rgb: np.ndarray, frame_t: float, k: Any) -> None:
        """The frame (JPEG), its calibration and boxes: logged at tick time, stamped with the frame's time."""
        ns, ts = topics.to_ns(now), stamp(frame_t)
        ok, jpeg = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR),
                                [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
        if not ok:
            raise RecordingError("JPEG encoding of a camera frame failed")
        self.camera.log(fxm.CompressedImage(timestamp=ts, frame_id=topics.CAMERA_FRAME, data=jpeg.tobytes(),
                                            format="jpeg"), log_time=ns)
        self.frames += 1
        self.camera_info.log(fxm.CameraCalibration(
            timestamp=ts, frame_id=topics.CAMERA_FRAME, width=k.width, height=k.height, distortion_model="plumb_bob",
            D=[0.0] * 5, K=[k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0], R=[1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0],
            P=[k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0]), log_time=ns)
        self.annotations.log(self._annotations(now, frame_t), log_time=ns)

    def _annotations(self, now: float, frame_t: float) -> fxm.ImageAnnotations:
        """The detector's boxes of this frame (when it ran on it) and the VLM's recent boxes."""
        observation = keys.peek(keys.OBSERVATION)
        boxes: list[tuple[str, float, str, tuple[float, float, float, float]]] = []
        if observation is not None and abs(observation.stamp - frame_t) < 1e-9:
            for det in keys.peek(keys.DETECTIONS) or ():
                boxes.append((det.label, float(det.score), det.source or "detector",
                              (det.box.x1, det.box.y1, det.box.x2, det.box.y2)))
        self._vlm_boxes = [b for b in self._vlm_boxes if now - b[0] <= VLM_BOX_HOLD_S]
        boxes.extend((label, score, "vlm", box) for _, label, score, box in self._vlm_boxes)
        ts = stamp(frame_t)
        points, texts = [], []
        for label, score, source, (x1, y1, x2, y2) in boxes:
            color = fxm.Color(r=1.0, g=0.3, b=0.9, a=1.0) if source == "vlm" else fxm.Color(r=0.1, g=1.0, b=0.2, a=1.0)
            meta = [fxm.KeyValuePair(key="label", value=label), fxm.KeyValuePair(key="score", value=f"{score:.3f}"),
                    fxm.KeyValuePair(key="source", value=source)]
            points.append(fxm.PointsAnnotation(timestamp=ts, type=fxm.PointsAnnotationType.LineLoop,
                                               points=box_points(x1, y1, x2, y2), outline_color=color,
                                               thickness=2.0, metadata=meta))
            texts.append(fxm.TextAnnotation(timestamp=ts, position=fxm.Point2(x=x1, y=max(y1 - 2.0, 10.0)),
                                            text=f"{source}: {label} {score:.2f}", font_size=10.0, text_color=color,
                                            background_color=fxm.Color(r=0.0, g=0.0, b=0.0, a=0.6), metadata=meta))
        return fxm.ImageAnnotations(timestamp=ts, points=points, texts=texts)

    def _write_scene(self) -> None:
        """The world's walls, crates and objects as a scene (from the MuJoCo model; no scene on a ROS 2 robot)."""
        if not hasattr(self.robot, "model"):
            return
        now = self.robot.now()
        self.scene.log(world_scene(self.robot, now), log_time=topics.to_ns(now))

    # ------------------------------------------------------------------ models and log

    def _on_vlm(self, event: str, info: Mapping[str, Any]) -> None:
        """The VLM client's observer: a request or an answer onto the VLM channel."""
        def write() -> None:
            record = {k: v for k, v in info.items() if k not in ("answer", "region")}
            record["event"] = event
            region = info.get("region")
            if region is not None:
                record["region"] = [region.x1, region.y1, region.x2, region.y2]
            if event == "request":
                self._vlm_regions[info["id"]] = (region, float(info["stamp"]))
            answer = info.get("answer")
            if answer is not None:
                record["verdict"] = answer_record(answer)
                region, asked = self._vlm_regions.pop(info["id"], (None, float(info["stamp"])))
                self._remember_vlm_box(info, answer, region, asked)
            self.vlm_channel.log(json.dumps(record, default=str), log_time=topics.to_ns(info["stamp"]))
        self._guard(write)

    def _remember_vlm_box(self, info: Mapping[str, Any], answer: Any, region: Any, asked: float) -> None:
        """Keeps an answered box to draw for a while; its label names the frame it was asked about,
        since the answer comes seconds later and the robot may have moved since."""
        t = float(info["stamp"])
        if hasattr(answer, "said"):  # the open question: logged, never drawn (the verify box is)
            self.log(f"VLM open question (for {info['description']!r}): "
                     + ("rejected: " + answer.rejected if answer.rejected else f"said {answer.said.summary()!r}"))
        elif hasattr(answer, "found"):
            if answer.found and answer.box is not None:
                b = answer.box
                self._vlm_boxes.append((t, f"{answer.label or info['description']} @{asked:.1f}s", 1.0,
                                        (b.x1, b.y1, b.x2, b.y2)))
            self.log(f"VLM locate {info['description']!r}: "
                     + ("rejected: " + answer.rejected if answer.rejected else ("found" if answer.found else "not found")))
        else:
            if region is not None and not answer.rejected:
                self._vlm_boxes.append((t, f"{info['description']}? {'yes' if answer.match else 'no'} @{asked:.1f}s",
                                        float(answer.confidence), (region.x1, region.y1, region.x2, region.y2)))
            self.log(f"VLM verify {info['description']!r}: "
                     + ("rejected: " + answer.rejected if answer.rejected
                        else f"{'yes' if answer.match else 'no'} ({answer.confidence:.2f})"))

    def llm_exchange(self, payload: Any, body: Any) -> None:
        """One request to the LLM and its raw reply (see :class:`ObservedToolsBackend`)."""
        self._llm_exchanges.append({"request": payload, "raw_answer": body})

    def llm(self, sentence: str, verdict: Any) -> None:
        """The LLM's request (the sentence and what was sent), its raw answer and the validation verdict."""
        exchanges, self._llm_exchanges = self._llm_exchanges, []

        def write() -> None:
            call = getattr(verdict, "call", None)
            record = {"sentence": sentence, "verdict": verdict.to_dict(),
                      "tool_call": call.to_dict() if call is not None else None, "exchanges": exchanges}
            self.llm_channel.log(json.dumps(record, default=str), log_time=topics.to_ns(self.robot.now()))
            self.log(f"LLM verdict on {sentence!r}: {'accepted' if verdict.accepted else 'refused'} - "
                     f"{verdict.reason}")
        if self.robot is None:
            self._pending.append(write)
        else:
            self._guard(write)

    def log(self, message: str, level: int = logging.INFO, name: str = "treehound", file: str = "",
            line: int = 0) -> None:
        """One line on the Log channel at the current robot time."""
        if self.robot is None or self._closed or self.error is not None:
            return
        now = self.robot.now()
        fx_level = (fxm.LogLevel.Error if level >= logging.ERROR else fxm.LogLevel.Warning if level >= logging.WARNING
                    else fxm.LogLevel.Info if level >= logging.INFO else fxm.LogLevel.Debug)
        self._guard(lambda: self.log_channel.log(fxm.Log(timestamp=stamp(now), level=fx_level, message=message,
                                                         name=name, file=file, line=line),
                                                 log_time=topics.to_ns(now)))

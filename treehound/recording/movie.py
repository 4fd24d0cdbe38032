"""``treehound movie``: a recorded run as a video a person can watch (SIMULATION).

Why: a failure is often clearest as motion: the camera with the detector's (green) and the
VLM's (magenta) boxes, a top-down inset with the walls, crates, objects and the path so far,
the tree's running branch as text, and the robot time. Frames are taken on a fixed grid of
robot time (``speed`` robot seconds per video second), each showing the latest recorded state
at that instant; the inset's seen map is the latest ``/seen_map`` grid at or before it (seen floor
green, free but not yet seen amber, occupied dark), so what was searched grows as the run goes. The file's extension picks the writer: ``.mp4`` is OpenCV's ``mp4v``, ``.gif``
Pillow's; any other is refused, and nothing falls back to another file.

The file written is exactly the one named: the video goes to a temporary file beside it,
is checked (an mp4's frame count read back, since OpenCV's writer reports no write error)
and then renamed over it, so a full disk leaves an error and no half-written file. The
options are bounded (:data:`FPS_RANGE`, :data:`SPEED_RANGE`, :data:`MAX_FRAMES`,
:data:`MAX_GIF_FRAMES`): a frame count is refused before any frame is drawn, not found out
by running out of memory.
"""

from __future__ import annotations

import bisect
import math
import os
import tempfile
from pathlib import Path
from typing import Any, Iterator, Optional, Sequence

import cv2
import numpy as np

from treehound.recording import topics
from treehound.recording.reader import Recording, RecordingFileError, seen_grids
from treehound.recording.seen_grid import SeenGrid, tint

#: The default: the whole run at 4x.
DEFAULT_SPEED = 4.0
DEFAULT_FPS = 10.0
CAMERA_SCALE = 2
PANEL_WIDTH = 320
#: The formats written, by file extension.
FORMATS = (".mp4", ".gif")
#: Video frames per second a movie may have (players show no more than 60).
FPS_RANGE = (1.0, 60.0)
#: Robot seconds per video second: from 100x slow motion to a day in under 9 s.
SPEED_RANGE = (0.01, 10_000.0)
#: Most frames in an mp4 (streamed to the file: bounded for time, about 2 minutes here).
MAX_FRAMES = 20_000
#: Most frames in a GIF (Pillow holds every frame, about 0.5 MB each, until it writes).
MAX_GIF_FRAMES = 600


class MovieError(ValueError):
    """Options no movie is made with: an unknown format, a rate out of range, too many frames, no writer."""


def check_rate(speed: float, fps: float, speed_name: str = "speed", fps_name: str = "fps") -> None:
    """Checks the speed and frame rate against :data:`SPEED_RANGE` and :data:`FPS_RANGE`.

    Args:
        speed: robot seconds per video second.
        fps: video frames per second.
        speed_name: how the message names the speed (the CLI says ``--speed``).
        fps_name: how the message names the frame rate.

    Raises:
        MovieError: either is out of its range, or not a finite number.
    """
    for name, value, (low, high), unit in ((speed_name, speed, SPEED_RANGE, "robot seconds per video second"),
                                           (fps_name, fps, FPS_RANGE, "video frames per second")):
        if not low <= value <= high:  # NaN fails too
            raise MovieError(f"{name} must be in [{low:g}, {high:g}] ({unit}), got {value:g}")


def video_format(out: "str | Path") -> str:
    """The format of ``out`` by its extension: ``.mp4`` or ``.gif``.

    Raises:
        MovieError: any other extension.
    """
    suffix = Path(out).suffix.lower()
    if suffix not in FORMATS:
        found = f"unsupported format '{suffix}'" if suffix else "no file extension"
        raise MovieError(f"{out}: {found} (use {' or '.join(FORMATS)})")
    return suffix


def frame_times(start: float, end: float, speed: float, fps: float) -> list[float]:
    """Robot times of the video's frames: from ``start`` to ``end`` every ``speed / fps`` seconds.

    Raises:
        ValueError: a non-positive speed or frame rate.
    """
    if not (math.isfinite(speed) and speed > 0):
        raise ValueError(f"movie speed must be > 0, got {speed!r}")
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"movie fps must be > 0, got {fps!r}")
    step = speed / fps
    return [start + i * step for i in range(frame_count(start, end, speed, fps))]


def frame_count(start: float, end: float, speed: float, fps: float) -> int:
    """How many frames :func:`frame_times` gives (at least one), computed without listing them."""
    return max(int(math.floor((end - start) / (speed / fps) + 1e-9)) + 1, 1)


def running_branch(shape: dict, status_chars: str) -> list[str]:
    """The names from the root down the chain of RUNNING nodes (the branch the tree is in).

    Args:
        shape: the tree's recorded shape (``tree_state.structure``).
        status_chars: a tick's statuses in ``iterate()`` (post-) order.
    """
    flat: list[tuple[dict, int]] = []

    def visit(node: dict) -> int:
        for child in node["children"]:
            visit(child)
        flat.append((node, len(flat)))
        return len(flat) - 1

    visit(shape)
    index = {id(node): i for node, i in flat}
    branch, node = [], shape
    while True:
        branch.append(node["name"])
        running = [c for c in node["children"] if status_chars[index[id(c)]] == "R"]
        if not running:
            return branch
        node = running[-1]


def _latest(times: Sequence[float], t: float) -> int:
    """Index of the last time at or before ``t`` (-1: none yet)."""
    return bisect.bisect_right(times, t + 1e-9) - 1


def _yaw(q: Any) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


class TopDown:
    """The inset: the world from above, scaled to fit, the seen map of the moment and the path over it.

    Args:
        scene: the recording's first ``/world`` scene (None: no world known, a ROS 2 robot's run).
        size: side of the inset, pixels.
        grids: the seen map over the run, ``(robot time, SeenGrid)`` in order
            (:func:`treehound.recording.reader.seen_grids`); the last one's known cells are
            inside the view, so a run with no scene is framed by what its robot mapped.
    """

    def __init__(self, scene: Any, size: int, grids: Sequence[tuple[float, SeenGrid]] = ()) -> None:
        self.size = size
        self.grids = list(grids)
        self.grid_t = [t for t, _ in self.grids]
        self.shapes: list[tuple[str, float, float, float, float, float, tuple[int, int, int], bool]] = []
        xs, ys = [0.0], [0.0]
        for entity in ([] if scene is None else scene.entities):
            if entity.frame_id != topics.WORLD_FRAME:
                continue
            for kind, items in (("cube", entity.cubes), ("round", list(entity.spheres) + list(entity.cylinders))):
                for item in items:
                    p, s, c = item.pose.position, item.size, item.color
                    color = (int(255 * c.b), int(255 * c.g), int(255 * c.r))
                    self.shapes.append((kind, p.x, p.y, s.x, s.y, _yaw(item.pose.orientation), color,
                                        entity.id.startswith("obj:")))
                    xs += [p.x - s.x / 2, p.x + s.x / 2]
                    ys += [p.y - s.y / 2, p.y + s.y / 2]
        known = self.grids[-1][1].known_bounds() if self.grids else None
        if known is not None:
            xs += [known[0], known[2]]
            ys += [known[1], known[3]]
        self.cx, self.cy = (min(xs) + max(xs)) / 2, (min(ys) + max(ys)) / 2
        self.scale = 0.92 * size / max(max(xs) - min(xs), max(ys) - min(ys), 1.0)
        self.base = self._shapes(np.full((size, size, 3), 235, dtype=np.uint8), objects=None)
        self._mapped: tuple[int, np.ndarray] = (-1, self.base)

    @classmethod
    def of(cls, recording: Recording, size: int = PANEL_WIDTH) -> "TopDown":
        """The inset of a recording: its first scene and its seen map over the run."""
        scene = recording.first(topics.SCENE)
        return cls(None if scene is None else scene.data, size, seen_grids(recording))

    def _shapes(self, image: np.ndarray, objects: Optional[bool]) -> np.ndarray:
        """Draws the shapes (only the objects' with ``objects=True``, all with None) onto ``image``."""
        for kind, x, y, sx, sy, yaw, color, is_object in self.shapes:
            if objects is not None and is_object != objects:
                continue
            if kind == "cube":
                rect = ((*self.px(x, y),), (sx * self.scale, sy * self.scale), -math.degrees(yaw))
                cv2.fillPoly(image, [np.intp(cv2.boxPoints(rect))], color)
            else:
                cv2.circle(image, self.px(x, y), max(2, int(sx / 2 * self.scale)), color, -1)
        return image

    def px(self, x: float, y: float) -> tuple[int, int]:
        return (int(round(self.size / 2 + (x - self.cx) * self.scale)),
                int(round(self.size / 2 - (y - self.cy) * self.scale)))

    def world_of(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (a pixel's centre is ``+ 0.5``) to world ``(x, y)``: :meth:`px` undone."""
        return self.cx + (u - self.size / 2) / self.scale, self.cy - (v - self.size / 2) / self.scale

    def background(self, t: float) -> np.ndarray:
        """The world with the seen map as it was at robot time ``t`` (the objects drawn over the map)."""
        i = _latest(self.grid_t, t)
        if i < 0:
            return self.base
        if self._mapped[0] != i:  # a grid comes once a robot second; a video frame far more often
            image = self.base.copy()
            tint(image, self.grids[i][1], self.world_of)
            self._mapped = (i, self._shapes(image, objects=True))
        return self._mapped[1]

    def draw(self, path: Sequence[tuple[float, float, float]], t: float = -math.inf) -> np.ndarray:
        """The inset at robot time ``t``: the seen map then, and ``path`` (the poses so far) over it."""
        image = self.background(t).copy()
        if len(path) > 1:
            cv2.polylines(image, [np.array([self.px(x, y) for x, y, _ in path], dtype=np.int32)], False,
                          (200, 60, 20), 2)
        if path:
            x, y, yaw = path[-1]
            centre = self.px(x, y)
            cv2.circle(image, centre, 6, (180, 40, 10), -1)
            tip = self.px(x + 0.5 * math.cos(yaw), y + 0.5 * math.sin(yaw))
            cv2.line(image, centre, tip, (0, 0, 0), 2)
        return image


def _draw_boxes(image: np.ndarray, annotations: Any, scale: int) -> None:
    if annotations is None:
        return
    for points, text in zip(annotations.points, annotations.texts):
        c = points.outline_color
        color = (int(255 * c.b), int(255 * c.g), int(255 * c.r))
        corners = np.array([[p.x * scale, p.y * scale] for p in points.points], dtype=np.int32)
        cv2.polylines(image, [corners], True, color, 2)
        x, y = int(text.position.x * scale), max(int(text.position.y * scale), 12)
        cv2.putText(image, text.text, (x, y), cv2.FONT_HERSHEY_SIMPLEX, 0.45, color, 1, cv2.LINE_AA)


def compose(camera: Optional[np.ndarray], annotations: Any, inset: np.ndarray, branch: Sequence[str], t: float,
            phase: str, size: tuple[int, int]) -> np.ndarray:
    """One video frame: camera (with boxes) left, the inset and the text right."""
    width, height = size
    frame = np.zeros((height, width, 3), dtype=np.uint8)
    cam_w, cam_h = width - PANEL_WIDTH, height
    if camera is not None:
        view = cv2.resize(camera, (cam_w, cam_h), interpolation=cv2.INTER_NEAREST)
        _draw_boxes(view, annotations, cam_w // camera.shape[1])
        frame[:, :cam_w] = view
    frame[:PANEL_WIDTH, cam_w:] = inset
    lines = [f"t = {t:6.1f} s (robot)", f"phase: {phase}"] + [("  " * i) + name for i, name in enumerate(branch)]
    y = PANEL_WIDTH + 18
    for line in lines:
        if y > height - 4:
            break
        cv2.putText(frame, line[:44], (cam_w + 6, y), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (255, 255, 255), 1, cv2.LINE_AA)
        y += 16
    return frame


def write_movie(recording: Recording, out: "str | Path", speed: float = DEFAULT_SPEED, fps: float = DEFAULT_FPS,
                start: Optional[float] = None, end: Optional[float] = None) -> dict:
    """Writes the movie of ``recording`` to exactly ``out`` (replaced if it exists).

    Args:
        recording: the run.
        out: ``.mp4`` (mp4v) or ``.gif``.
        speed: robot seconds per video second (:data:`SPEED_RANGE`).
        fps: video frames per second (:data:`FPS_RANGE`).
        start: robot time of the first frame (default: the first tick).
        end: robot time of the last frame (default: the last tick).

    Returns:
        ``{"path", "frames", "width", "height", "fps", "speed"}``.

    Raises:
        RecordingFileError: no tree ticks or no camera frames in the file.
        MovieError: another extension, a rate out of range, more frames than the format's
            limit, no writer for the format here.
        OSError: the file could not be written (its folder, a full disk); ``out`` is left as it was.
    """
    out = Path(out)
    kind = video_format(out)
    check_rate(speed, fps)
    shape, ticks = recording.require_tree()
    frames = recording.topic(topics.CAMERA)
    if not frames:
        raise RecordingFileError(f"{recording.path} has no camera frames to make a movie of")
    tick_t = [r.t for r in ticks]
    start = tick_t[0] if start is None else start
    end = tick_t[-1] if end is None else end
    count, limit = frame_count(start, end, speed, fps), MAX_GIF_FRAMES if kind == ".gif" else MAX_FRAMES
    if count > limit:
        raise MovieError(f"{count} frames for {end - start:.1f} s of robot time at speed {speed:g} and {fps:g} fps; "
                         f"a {kind} holds at most {limit}: raise the speed or lower the frame rate")
    if kind == ".gif":
        _pillow()  # before any frame is drawn
    first = cv2.imdecode(np.frombuffer(frames[0].data.data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if first is None:
        raise RecordingFileError(f"{recording.path}: the first camera frame is not an image")
    cam_h, cam_w = first.shape[:2]
    size = (cam_w * CAMERA_SCALE + PANEL_WIDTH, max(cam_h * CAMERA_SCALE, PANEL_WIDTH + 120))
    handle, name = tempfile.mkstemp(prefix=f".{out.stem[:100]}.", suffix=kind, dir=out.parent)
    os.close(handle)
    part = Path(name)
    try:
        images = _frames(recording, shape, ticks, frames, frame_times(start, end, speed, fps), size)
        if kind == ".gif":
            _write_gif(part, images, fps)
        else:
            _write_mp4(part, images, fps, size, count)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(part, 0o666 & ~umask)  # as a file opened for writing would be (mkstemp makes 0600)
        os.replace(part, out)
    finally:
        part.unlink(missing_ok=True)
    return {"path": str(out), "frames": count, "width": size[0], "height": size[1], "fps": fps, "speed": speed}


def _frames(recording: Recording, shape: dict, ticks: Sequence[Any], frames: Sequence[Any], times: Sequence[float],
            size: tuple[int, int]) -> Iterator[np.ndarray]:
    """The video's frames, one per time in ``times``, drawn as they are asked for."""
    tick_t = [r.t for r in ticks]
    frame_t = [r.t for r in frames]
    notes = recording.topic(topics.ANNOTATIONS)
    note_t = [r.t for r in notes]
    tf = recording.topic(topics.TF)
    tf_t = [r.t for r in tf]
    poses = []
    for record in tf:
        base = record.data.transforms[0]
        poses.append((base.translation.x, base.translation.y, _yaw(base.rotation)))
    inset = TopDown.of(recording)
    decoded: dict[int, Optional[np.ndarray]] = {}
    for t in times:
        i = _latest(frame_t, t)
        camera = None
        if i >= 0:
            if i not in decoded:
                decoded.clear()
                decoded[i] = cv2.imdecode(np.frombuffer(frames[i].data.data, dtype=np.uint8), cv2.IMREAD_COLOR)
            camera = decoded[i]
        j = _latest(note_t, frame_t[i]) if i >= 0 else -1
        annotations = notes[j].data if j >= 0 and abs(note_t[j] - frame_t[i]) < 1e-9 else None
        k = max(_latest(tick_t, t), 0)
        data = ticks[k].data
        path = poses[:_latest(tf_t, t) + 1]
        yield compose(camera, annotations, inset.draw(path, t), running_branch(shape["root"], data["statuses"]),
                      t, data["phase"], size)


def _write_mp4(part: Path, images: Iterator[np.ndarray], fps: float, size: tuple[int, int], count: int) -> None:
    """Streams ``images`` into an mp4v file and reads its frame count back.

    Raises:
        MovieError: OpenCV here has no mp4 writer.
        OSError: the file holds fewer frames than were written (OpenCV's writer reports no error).
    """
    writer = cv2.VideoWriter(str(part), cv2.VideoWriter_fourcc(*"mp4v"), fps, size)
    if not writer.isOpened():
        writer.release()
        raise MovieError("this OpenCV cannot write .mp4 files (built without a video backend); ask for a .gif")
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)  # a failed write is our one line, not 38
    try:
        for image in images:
            writer.write(image)
    finally:
        writer.release()
        cv2.utils.logging.setLogLevel(level)
    if not mp4_boxes_complete(part):
        raise OSError("the file was cut short (is the disk full?)")
    capture = cv2.VideoCapture(str(part))
    written = int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) if capture.isOpened() else 0
    capture.release()
    if written != count:
        raise OSError(f"the file holds {written} of {count} frames (is the disk full?)")


def mp4_boxes_complete(path: Path) -> bool:
    """Whether an MP4 file's top-level boxes fill it exactly and include ``moov`` and ``mdat``.

    A file whose writer ran out of space ends inside a box or lacks its index (``moov``);
    checking this first keeps FFmpeg's own complaints about such a file off stderr.
    """
    seen, size = set(), path.stat().st_size
    with path.open("rb") as stream:
        offset = 0
        while offset < size:
            stream.seek(offset)
            header = stream.read(16)
            if len(header) < 8:
                return False
            length, kind = int.from_bytes(header[:4], "big"), header[4:8]
            if length == 1:
                if len(header) < 16:
                    return False
                length = int.from_bytes(header[8:16], "big")
            elif length == 0:
                length = size - offset  # the last box runs to the end of the file
            if length < 8:
                return False
            seen.add(kind)
            offset += length
    return offset == size and {b"moov", b"mdat"} <= seen


def _pillow() -> Any:
    try:
        from PIL import Image
    except ImportError:
        raise MovieError("a .gif needs Pillow, which is not installed; ask for a .mp4") from None
    return Image


def _write_gif(part: Path, images: Iterator[np.ndarray], fps: float) -> None:
    """Writes ``images`` as an animated GIF (each frame reduced to its own palette as it comes).

    Raises:
        OSError: the file could not be written.
    """
    image_class = _pillow()
    adaptive = image_class.Palette.ADAPTIVE
    pictures = [image_class.fromarray(cv2.cvtColor(im, cv2.COLOR_BGR2RGB)).convert("P", palette=adaptive)
                for im in images]
    pictures[0].save(part, format="GIF", save_all=True, append_images=pictures[1:],
                     duration=int(round(1000 / fps)), loop=0)

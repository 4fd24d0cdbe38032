"""``treehound movie``: a recorded run as a video a person can watch (SIMULATION).

Why: a failure is often clearest as motion: the camera with the detector's (green) and the
VLM's (magenta) boxes, a top-down inset with the walls, crates, objects and the path so far,
the tree's running branch as text, and the robot time. Frames are taken on a fixed grid of
robot time (``speed`` robot seconds per video second), each showing the latest recorded state
at that instant. OpenCV's ``mp4v`` writer makes the file; where it cannot open (an OpenCV
built without a video backend) a GIF is written with Pillow instead, if installed.
"""

from __future__ import annotations

import bisect
import math
from pathlib import Path
from typing import Any, Optional, Sequence

import cv2
import numpy as np

from treehound.recording import topics
from treehound.recording.reader import Recording, RecordingFileError

#: The default: the whole run at 4x.
DEFAULT_SPEED = 4.0
DEFAULT_FPS = 10.0
CAMERA_SCALE = 2
PANEL_WIDTH = 320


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
    count = int(math.floor((end - start) / step + 1e-9)) + 1
    return [start + i * step for i in range(max(count, 1))]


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


class _TopDown:
    """The inset: the world from above, scaled to fit, with the path drawn over it."""

    def __init__(self, scene: Any, size: int) -> None:
        self.size = size
        self.shapes: list[tuple[str, float, float, float, float, float, tuple[int, int, int]]] = []
        xs, ys = [0.0], [0.0]
        for entity in ([] if scene is None else scene.entities):
            if entity.frame_id != topics.WORLD_FRAME:
                continue
            for kind, items in (("cube", entity.cubes), ("round", list(entity.spheres) + list(entity.cylinders))):
                for item in items:
                    p, s, c = item.pose.position, item.size, item.color
                    color = (int(255 * c.b), int(255 * c.g), int(255 * c.r))
                    self.shapes.append((kind, p.x, p.y, s.x, s.y, _yaw(item.pose.orientation), color))
                    xs += [p.x - s.x / 2, p.x + s.x / 2]
                    ys += [p.y - s.y / 2, p.y + s.y / 2]
        self.cx, self.cy = (min(xs) + max(xs)) / 2, (min(ys) + max(ys)) / 2
        self.scale = 0.92 * size / max(max(xs) - min(xs), max(ys) - min(ys), 1.0)
        self.base = np.full((size, size, 3), 235, dtype=np.uint8)
        for kind, x, y, sx, sy, yaw, color in self.shapes:
            if kind == "cube":
                rect = ((*self.px(x, y),), (sx * self.scale, sy * self.scale), -math.degrees(yaw))
                cv2.fillPoly(self.base, [np.intp(cv2.boxPoints(rect))], color)
            else:
                cv2.circle(self.base, self.px(x, y), max(2, int(sx / 2 * self.scale)), color, -1)

    def px(self, x: float, y: float) -> tuple[int, int]:
        return (int(round(self.size / 2 + (x - self.cx) * self.scale)),
                int(round(self.size / 2 - (y - self.cy) * self.scale)))

    def draw(self, path: Sequence[tuple[float, float, float]]) -> np.ndarray:
        image = self.base.copy()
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
    """Writes the movie of ``recording`` to ``out``.

    Args:
        recording: the run.
        out: ``.mp4`` (mp4v) or ``.gif``; an mp4 whose writer cannot open becomes a ``.gif`` beside it.
        speed: robot seconds per video second.
        fps: video frames per second.
        start: robot time of the first frame (default: the first tick).
        end: robot time of the last frame (default: the last tick).

    Returns:
        ``{"path", "frames", "width", "height", "fps", "speed"}``.

    Raises:
        RecordingFileError: no tree ticks or no camera frames in the file.
        ValueError: bad speed or frame rate, or no writer for the file.
    """
    shape, ticks = recording.require_tree()
    frames = recording.topic(topics.CAMERA)
    if not frames:
        raise RecordingFileError(f"{recording.path} has no camera frames to make a movie of")
    tick_t = [r.t for r in ticks]
    start = tick_t[0] if start is None else start
    end = tick_t[-1] if end is None else end
    times = frame_times(start, end, speed, fps)
    frame_t = [r.t for r in frames]
    notes = recording.topic(topics.ANNOTATIONS)
    note_t = [r.t for r in notes]
    tf = recording.topic(topics.TF)
    tf_t = [r.t for r in tf]
    poses = []
    for record in tf:
        base = record.data.transforms[0]
        poses.append((base.translation.x, base.translation.y, _yaw(base.rotation)))
    scene = recording.first(topics.SCENE)
    first = cv2.imdecode(np.frombuffer(frames[0].data.data, dtype=np.uint8), cv2.IMREAD_COLOR)
    cam_h, cam_w = first.shape[:2]
    size = (cam_w * CAMERA_SCALE + PANEL_WIDTH, max(cam_h * CAMERA_SCALE, PANEL_WIDTH + 120))
    inset = _TopDown(None if scene is None else scene.data, PANEL_WIDTH)
    out = Path(out)
    writer = _open_writer(out, fps, size)
    if writer is None:
        out = out.with_suffix(".gif")
    gif: list[np.ndarray] = []
    decoded: dict[int, np.ndarray] = {}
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
        image = compose(camera, annotations, inset.draw(path), running_branch(shape["root"], data["statuses"]),
                        t, data["phase"], size)
        if writer is not None:
            writer.write(image)
        else:
            gif.append(image)
    if writer is not None:
        writer.release()
    else:
        _write_gif(out, gif, fps)
    return {"path": str(out), "frames": len(times), "width": size[0], "height": size[1], "fps": fps, "speed": speed}


def _open_writer(out: Path, fps: float, size: tuple[int, int]) -> Optional[cv2.VideoWriter]:
    if out.suffix.lower() == ".gif":
        return None
    writer = cv2.VideoWriter(str(out), cv2.VideoWriter_fourcc(*"mp4v"), fps, size)
    if not writer.isOpened():
        writer.release()
        return None
    return writer


def _write_gif(out: Path, images: list[np.ndarray], fps: float) -> None:
    try:
        from PIL import Image
    except ImportError:
        raise ValueError(f"OpenCV cannot write {out.with_suffix('.mp4').name} here and Pillow is not installed "
                         f"for the GIF fallback") from None
    pictures = [Image.fromarray(cv2.cvtColor(im, cv2.COLOR_BGR2RGB)) for im in images]
    pictures[0].save(out, save_all=True, append_images=pictures[1:], duration=int(round(1000 / fps)), loop=0)

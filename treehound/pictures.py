"""Pictures of a run: the top-down path and the last camera frame, annotated (SIMULATION).

Why: a path is easier to judge looked at than read as numbers. ``treehound run --save DIR``
writes ``path.png`` (arena, obstacles, objects, the robot's path from the trace, the goal)
and ``last_frame.png`` (the final camera image with the latest detections drawn).

The folder is checked before the mission runs (``treehound.cli_checks``); a write that still
fails afterwards (a full disk) is reported as one warning line and in the summary
(``pictures_error``), and the run's summary is printed as always: the mission is not lost
for its pictures.
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np

from behaviours import keys
from trees.driver import trace_poses


def save_pictures(episode, out: Path, scale: int = 60) -> list[Path]:
    """Writes ``path.png`` and ``last_frame.png`` for a finished episode (robot not yet closed).

    Args:
        episode: a :class:`sim.episode.Episode` whose robot is still open.
        out: the folder to write to.
        scale: pixels per metre of the top-down view.

    Returns:
        The files written.

    Raises:
        OSError: the folder cannot be made, or a picture cannot be written.
    """
    out.mkdir(parents=True, exist_ok=True)
    scenario = episode.scenario
    w, d = scenario.arena
    size = (int(d * scale) + 20, int(w * scale) + 20)
    img = np.full((size[0], size[1], 3), 235, np.uint8)

    def px(x: float, y: float) -> tuple[int, int]:
        return (int(10 + (x + w / 2) * scale), int(10 + (d / 2 - y) * scale))

    cv2.rectangle(img, px(-w / 2, d / 2), px(w / 2, -d / 2), (90, 90, 90), 2)
    for obstacle in scenario.obstacles:
        sx, sy = obstacle.size[0] / 2, obstacle.size[1] / 2
        cv2.rectangle(img, px(obstacle.x - sx, obstacle.y + sy), px(obstacle.x + sx, obstacle.y - sy), (120, 140, 160), -1)
    for obj in scenario.objects:
        color = tuple(int(255 * c) for c in reversed(obj.color))
        cv2.circle(img, px(obj.x, obj.y), 6, color, -1)
        if obj.name == scenario.goal:
            cv2.circle(img, px(obj.x, obj.y), int(scenario.success_radius_m * scale), (0, 160, 0), 1)
        cv2.putText(img, obj.cls, (px(obj.x, obj.y)[0] + 8, px(obj.x, obj.y)[1]), cv2.FONT_HERSHEY_PLAIN, 0.8,
                    (40, 40, 40), 1)
    path = np.array([pose[:2] for pose in trace_poses(episode.result.trace)]).reshape(-1, 2)
    for a, b in zip(path[:-1], path[1:]):
        cv2.line(img, px(*a), px(*b), (200, 60, 30), 2)
    if len(path):
        cv2.circle(img, px(*path[0]), 5, (0, 0, 0), 2)
        pose = episode.robot.pose()
        tip = (pose.x + 0.4 * np.cos(pose.yaw), pose.y + 0.4 * np.sin(pose.yaw))
        cv2.arrowedLine(img, px(pose.x, pose.y), px(*tip), (0, 0, 200), 2, tipLength=0.4)
    cv2.putText(img, f"{scenario.name}: {episode.summary['outcome']}", (14, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.6,
                (0, 0, 0), 1)
    files = [out / "path.png"]
    _write_png(files[0], img)

    frame = cv2.cvtColor(episode.robot.observe().rgb, cv2.COLOR_RGB2BGR).copy()
    for det in keys.peek(keys.DETECTIONS, ()):
        b = det.box
        cv2.rectangle(frame, (int(b.x1), int(b.y1)), (int(b.x2), int(b.y2)), (0, 220, 220), 1)
        cv2.putText(frame, f"{det.label} {det.score:.2f}", (int(b.x1), max(10, int(b.y1) - 3)),
                    cv2.FONT_HERSHEY_PLAIN, 0.8, (0, 220, 220), 1)
    files.append(out / "last_frame.png")
    _write_png(files[1], frame)
    return files


def _write_png(path: Path, image: np.ndarray) -> None:
    """Encodes in memory and writes with Python, so a failed write raises with its reason
    (``cv2.imwrite`` returns False, and libpng prints a line of its own)."""
    ok, data = cv2.imencode(".png", image)
    if not ok:
        raise OSError(f"could not encode {path.name}")
    try:
        path.write_bytes(data.tobytes())
    except OSError as error:
        path.unlink(missing_ok=True)  # no half picture left behind
        raise OSError(f"{path}: {error.strerror or error}") from None


def save_pictures_or_warn(episode, out: Path) -> None:
    """Saves the pictures, closes the episode's robot, and records the result in ``episode.summary``.

    ``summary["pictures"]`` lists the files written; when writing fails it is empty,
    ``summary["pictures_error"]`` says why and one warning line goes to stderr.
    """
    summary = episode.summary
    try:
        summary["pictures"] = [str(p) for p in save_pictures(episode, out)]
    except OSError as error:
        reason = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        summary["pictures"], summary["pictures_error"] = [], reason
        print(f"treehound: warning: --save {out}: pictures not written ({reason})", file=sys.stderr)
    finally:
        episode.robot.close()

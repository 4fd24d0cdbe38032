"""Pictures of a run: the top-down path and the last camera frame, annotated (SIMULATION).

Why: a path is easier to judge looked at than read as numbers. ``treehound run --save DIR``
writes ``path.png`` (arena, obstacles, objects, the robot's path from the trace, the goal)
and ``last_frame.png`` (the final camera image with the latest detections drawn). Under the
path, ``path.png`` shows the search's seen map as the run left it (the blackboard's
``/seen_map``): floor the camera has seen tinted green, floor known free but not seen amber,
occupied cells dark, unknown left as it is; the views the search looked from and the view it
chose next are marked, with a legend line. What was not searched is then plain to see.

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
from perception.exploration.explorer import Explorer
from treehound.recording.seen_grid import SeenGrid, legend, tint
from trees.driver import trace_poses

#: Pixels of margin round the arena, and the height of the legend line under it.
MARGIN = 10
LEGEND_H = 22
#: BGR of the views looked from and of the view chosen next.
VIEW_BGR = (150, 40, 120)
NEXT_VIEW_BGR = (0, 140, 255)


class Projection:
    """World metres to the top-down picture's pixels and back (x right, y up, arena centred).

    Args:
        arena: ``(width, depth)`` of the arena, metres.
        scale: pixels per metre.
    """

    def __init__(self, arena: tuple[float, float], scale: int) -> None:
        self.w, self.d = float(arena[0]), float(arena[1])
        self.scale = scale

    @property
    def size(self) -> tuple[int, int]:
        """``(rows, columns)`` of the arena's part of the picture, margins included."""
        return int(self.d * self.scale) + 2 * MARGIN, int(self.w * self.scale) + 2 * MARGIN

    def px(self, x: float, y: float) -> tuple[int, int]:
        return (int(MARGIN + (x + self.w / 2) * self.scale), int(MARGIN + (self.d / 2 - y) * self.scale))

    def world_of(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (column, row; a pixel's centre is ``+ 0.5``) to world ``(x, y)``."""
        return (u - MARGIN) / self.scale - self.w / 2, self.d / 2 - (v - MARGIN) / self.scale


def views_looked_from(root) -> list[tuple[float, float]]:
    """The places the mission's exploration looked from (the start included; none without one)."""
    for node in root.iterate():
        explorer = getattr(node, "explorer", None)
        if isinstance(explorer, Explorer):
            return list(explorer.views)
    return []


def draw_views(img: np.ndarray, px, views, next_view) -> None:
    """Marks the views looked from (numbered rings) and the view chosen next (a cross and its way there)."""
    for i, (x, y) in enumerate(views):
        cv2.circle(img, px(x, y), 7, VIEW_BGR, 2)
        cv2.putText(img, str(i), (px(x, y)[0] - 4, px(x, y)[1] - 9), cv2.FONT_HERSHEY_PLAIN, 0.8, VIEW_BGR, 1)
    if next_view is not None:
        points = np.array([px(*p) for p in (views[-1:] if views else []) + list(next_view.waypoints)], np.int32)
        if len(points) > 1:
            cv2.polylines(img, [points], False, NEXT_VIEW_BGR, 1, cv2.LINE_AA)
        cv2.drawMarker(img, px(*next_view.world_point), NEXT_VIEW_BGR, cv2.MARKER_TILTED_CROSS, 14, 2)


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
    files = [out / "path.png"]
    _write_png(files[0], path_picture(episode, scale))

    frame = cv2.cvtColor(episode.robot.observe().rgb, cv2.COLOR_RGB2BGR).copy()
    for det in keys.peek(keys.DETECTIONS, ()):
        b = det.box
        cv2.rectangle(frame, (int(b.x1), int(b.y1)), (int(b.x2), int(b.y2)), (0, 220, 220), 1)
        cv2.putText(frame, f"{det.label} {det.score:.2f}", (int(b.x1), max(10, int(b.y1) - 3)),
                    cv2.FONT_HERSHEY_PLAIN, 0.8, (0, 220, 220), 1)
    files.append(out / "last_frame.png")
    _write_png(files[1], frame)
    return files


def path_picture(episode, scale: int = 60) -> np.ndarray:
    """The top-down picture of a finished episode (BGR): the arena, its seen map, the path, the views.

    The seen map is the blackboard's ``/seen_map`` (the run's last); the legend line under the
    arena is drawn when there is one.
    """
    scenario = episode.scenario
    w, d = scenario.arena
    view = Projection(scenario.arena, scale)
    px = view.px
    grid = SeenGrid.from_map(keys.peek(keys.SEEN_MAP))
    rows, cols = view.size
    img = np.full((rows + (LEGEND_H if grid is not None else 0), cols, 3), 235, np.uint8)
    for obstacle in scenario.obstacles:
        sx, sy = obstacle.size[0] / 2, obstacle.size[1] / 2
        cv2.rectangle(img, px(obstacle.x - sx, obstacle.y + sy), px(obstacle.x + sx, obstacle.y - sy), (120, 140, 160), -1)
    tint(img[:rows], grid, view.world_of)
    cv2.rectangle(img, px(-w / 2, d / 2), px(w / 2, -d / 2), (90, 90, 90), 2)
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
    if grid is not None:
        draw_views(img, px, views_looked_from(episode.root), keys.peek(keys.NEXT_VIEW))
        legend(img, MARGIN, rows + LEGEND_H - 7, (("looked from", VIEW_BGR), ("next view", NEXT_VIEW_BGR)))
    if len(path):
        cv2.circle(img, px(*path[0]), 5, (0, 0, 0), 2)
        pose = episode.robot.pose()
        tip = (pose.x + 0.4 * np.cos(pose.yaw), pose.y + 0.4 * np.sin(pose.yaw))
        cv2.arrowedLine(img, px(pose.x, pose.y), px(*tip), (0, 0, 200), 2, tipLength=0.4)
    cv2.putText(img, f"{scenario.name}: {episode.summary['outcome']}", (14, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.6,
                (0, 0, 0), 1)
    return img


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

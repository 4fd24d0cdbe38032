"""Benchmark of monocular ranging and monocular missions: prints figures, asserts nothing.

Figures, measured side by side in one run:
    * the planar error of a box's world point against the ball's true centre, at 1, 2 and 3 m
      from the camera on generated placements (bearings across the field of view, seeded
      headings): from the ground plane (depth withheld) with the ground-truth detector's
      boxes (1 px jitter, as in every mission) and the shipped YOLO model's boxes, and from
      depth with the same YOLO boxes (the depth point lies on the ball's surface, about one
      radius, 0.11 m, nearer than its centre);
    * each obstacle-free named world run with depth and without (SIMULATION of a monocular
      robot: ``run_episode(depth=False)``): outcome, ticks and simulated seconds.

Run: ``nice -n 10 .venv/bin/python bench/bench_monocular.py [--placements N] [--detector yolo|truth]``
"""

from __future__ import annotations

import argparse
import math
import statistics

import numpy as np

import sim  # noqa: F401  (headless GL)
from perception.geometry import box_to_world
from perception.yolo import DEFAULT_MODEL, YoloOnnxDetector
from sim.episode import run_episode
from sim.robot import SimRobot
from sim.scene import RobotBody
from sim.scenarios import get_scenario
from sim.truth_detector import GroundTruthDetector

#: The named worlds without obstacles (ball_behind_obstacle is the one with a crate).
WORLDS = ("ball_in_view", "ball_behind_robot", "ball_far", "red_among_distractors", "extinguisher_in_room",
          "red_among_distractors_revisit", "red_ball_moved", "no_ball", "only_blue_ball")


def placements(robot: SimRobot, target: np.ndarray, range_m: float, count: int, rng: np.random.Generator):
    """Teleports the base ``count`` times so that ``target`` is ``range_m`` (planar) from the
    camera, at bearings spread across the field of view; yields after each."""
    half_fov = 0.5 * robot.intrinsics.horizontal_fov - math.radians(8)
    camera_x = RobotBody().camera_x
    for bearing in np.linspace(-half_fov, half_fov, count):
        while True:
            yaw = rng.uniform(-math.pi, math.pi)
            cx = target[0] - range_m * math.cos(yaw + bearing)
            cy = target[1] - range_m * math.sin(yaw + bearing)
            bx, by = cx - camera_x * math.cos(yaw), cy - camera_x * math.sin(yaw)
            if max(abs(bx), abs(by)) < 3.4:
                break
        robot.teleport(bx, by, yaw)
        yield


def ranging_errors(count: int) -> None:
    yolo = YoloOnnxDetector(DEFAULT_MODEL)
    print(f"planar error of the ball's world point vs its centre, m ({count} placements per range)")
    print(f"{'range':>6} {'source':<28} {'median':>7} {'p95':>7} {'max':>7} {'found':>6}")
    for range_m in (1.0, 2.0, 3.0):
        errors: dict[str, list[float]] = {"ground plane, truth boxes": [], "ground plane, YOLO boxes": [],
                                          "depth, YOLO boxes": []}
        rng = np.random.default_rng(int(range_m * 100))
        with SimRobot(get_scenario("ball_in_view"), seed=3) as robot:
            truth_detector = GroundTruthDetector(robot, seed=5, miss_rate=0.0)
            truth = robot.object_position("ball")
            for _ in placements(robot, truth, range_m, count, rng):
                frame = robot.observe()
                boxes = {"truth": [d for d in truth_detector.detect_observation(frame) if d.object_id == "ball"],
                         "yolo": sorted((d for d in yolo.detect(frame.rgb) if d.label == "sports ball"),
                                        key=lambda d: -d.score)[:1]}
                for name, depth, source in (("ground plane, truth boxes", None, "truth"),
                                            ("ground plane, YOLO boxes", None, "yolo"),
                                            ("depth, YOLO boxes", frame.depth, "yolo")):
                    if not boxes[source]:
                        continue
                    det = boxes[source][0]
                    point = box_to_world(det.box, depth, frame.intrinsics, frame.camera_pose, label=det.label)
                    if point is not None:
                        errors[name].append(math.hypot(point[0] - truth[0], point[1] - truth[1]))
        for name, values in errors.items():
            if values:
                values.sort()
                p95 = values[min(len(values) - 1, int(math.ceil(0.95 * len(values))) - 1)]
                print(f"{range_m:>5.0f}m {name:<28} {statistics.median(values):>7.3f} {p95:>7.3f} "
                      f"{max(values):>7.3f} {len(values):>3}/{count}")


def missions(detector: str) -> None:
    print(f"\nobstacle-free named worlds, detector {detector}, seed 0: with depth | depth withheld")
    print(f"{'world':<32} {'outcome':>9} {'ticks':>6} {'sim s':>7} | {'outcome':>9} {'ticks':>6} {'sim s':>7}")
    for world in WORLDS:
        row = []
        for depth in (True, False):
            summary = run_episode(world, detector=detector, depth=depth).summary
            row.append(f"{summary['outcome']:>9} {summary['ticks']:>6} {summary['sim_time_s']:>7.1f}")
        print(f"{world:<32} {row[0]} | {row[1]}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--placements", type=int, default=40, help="placements per range (default 40)")
    parser.add_argument("--detector", default="yolo", help="detector of the missions (default yolo)")
    parser.add_argument("--no-missions", action="store_true", help="only the ranging figures")
    args = parser.parse_args()
    ranging_errors(args.placements)
    if not args.no_missions:
        missions(args.detector)


if __name__ == "__main__":
    main()

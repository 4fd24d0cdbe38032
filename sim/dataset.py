"""The dataset generator: randomised MuJoCo scenes rendered into Ultralytics-format datasets (SIMULATION).

Why: no pretrained weights can be downloaded here, and a detector trained on the robot's own
simulated camera is the honest way to put a real model in the loop. Every image comes from a
random world (object classes, colours, sizes, counts, distances, partial occlusion by crates
and the image border, camera height and pitch, heading, floor texture, lighting); its labels
come from the segmentation render of the same frame, so they are exact. Objects whose visible
part is only a few pixels (fewer than 25 pixels, or a box side under 5 px) are left out, as a
labeller would.

Layout written (``treehound make-dataset OUT``)::

    OUT/data.yaml                  # path, train/val/test, names (COCO class names)
    OUT/images/{train,val,test}/<seed>.png
    OUT/labels/{train,val,test}/<seed>.txt   # "class cx cy w h", normalised

Splits are by seed ranges, so a test split never shares a world with training.

Far objects are the detector's hardest case and uniform random worlds hold few of them, so
``--far-balls N`` adds N training frames that each hold a sports ball under 16 px on its
shorter side, taken in seed order from the training seeds after the first ``--train``
(a labeller's "mine the hard cases"; the test split is never filtered).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Optional

import numpy as np

from perception.types import Box
from sim.robot import SimRobot
from sim.scenarios import COLORS, OBJECT_CLASSES, ObjectSpec, ObstacleSpec, Scenario
from sim.scene import Lighting, RobotBody, build_mjcf
from sim.truth_detector import boxes_from_segmentation, object_geoms

#: The detector's classes, in label-index order (COCO names).
CLASS_NAMES: tuple[str, ...] = tuple(OBJECT_CLASSES)

#: Seed ranges of the splits: worlds in one split are never seen in another.
SPLIT_SEEDS = {"train": 0, "val": 100_000, "test": 200_000}

#: A ball whose box is shorter than this on its shorter side counts as far.
FAR_BALL_SIDE_PX = 16.0


@dataclass(frozen=True)
class LabelledFrame:
    """One rendered frame and its exact labels."""

    seed: int
    rgb: np.ndarray
    boxes: tuple[tuple[int, Box], ...]  # (class index, box in pixels)
    object_ids: tuple[str, ...]


def _random_color(rng: np.random.Generator) -> tuple[float, float, float]:
    if rng.random() < 0.6:
        names = sorted(COLORS)
        return COLORS[names[int(rng.integers(len(names)))]]
    return tuple(float(c) for c in rng.uniform(0.05, 0.95, size=3))  # type: ignore[return-value]


def random_world(seed: int) -> tuple[Scenario, RobotBody, Lighting, tuple, tuple]:
    """A random world in which several objects lie inside the camera's view.

    Returns:
        ``(scenario, robot body, lighting, floor colours, wall colour)``.
    """
    rng = np.random.default_rng(seed)
    arena = 12.0
    x0, y0 = rng.uniform(-2.0, 2.0, size=2)
    yaw = rng.uniform(-math.pi, math.pi)
    body = RobotBody(camera_z=float(rng.uniform(0.25, 0.55)), camera_pitch_deg=float(rng.uniform(0.0, 20.0)))
    half_hfov = math.atan(160.0 / (120.0 / math.tan(math.radians(body.fovy_deg / 2.0))))
    objects = []
    n_objects = int(rng.integers(2, 9))
    for i in range(n_objects):
        cls = CLASS_NAMES[int(rng.integers(len(CLASS_NAMES)))]
        if rng.random() < 0.85:
            # In view: along a ray inside the horizontal field of view (a little beyond, so
            # objects are cut by the image border too).
            distance = float(rng.uniform(0.6, 7.5) if rng.random() < 0.7 else rng.uniform(0.6, 3.0))
            angle = yaw + float(rng.uniform(-1.15, 1.15) * half_hfov)
            x, y = x0 + distance * math.cos(angle), y0 + distance * math.sin(angle)
        else:
            x, y = rng.uniform(-5.5, 5.5, size=2)
        x, y = float(np.clip(x, -5.7, 5.7)), float(np.clip(y, -5.7, 5.7))
        objects.append(ObjectSpec(name=f"o{i}", cls=cls, color=_random_color(rng), x=x, y=y,
                                  size=float(rng.uniform(0.75, 1.35)), yaw_deg=float(rng.uniform(0, 360))))
    obstacles = []
    for i in range(int(rng.integers(0, 3))):
        distance = float(rng.uniform(1.0, 5.0))
        angle = yaw + float(rng.uniform(-1.0, 1.0) * half_hfov)
        obstacles.append(ObstacleSpec(name=f"crate{i}", x=float(np.clip(x0 + distance * math.cos(angle), -5.5, 5.5)),
                                      y=float(np.clip(y0 + distance * math.sin(angle), -5.5, 5.5)),
                                      size=tuple(float(s) for s in rng.uniform([0.3, 0.3, 0.15], [1.2, 1.2, 0.9])),
                                      yaw_deg=float(rng.uniform(0, 360)),
                                      color=tuple(float(c) for c in rng.uniform(0.2, 0.8, size=3))))
    # Keep the robot itself clear of objects and crates.
    objects = [o for o in objects if math.hypot(o.x - x0, o.y - y0) > 0.5]
    obstacles = [o for o in obstacles if math.hypot(o.x - x0, o.y - y0) > 0.6 + 0.5 * max(o.size[:2])]
    scenario = Scenario(name=f"dataset_{seed}", objects=tuple(objects), arena=(arena, arena),
                        robot=(float(x0), float(y0), math.degrees(yaw)), obstacles=tuple(obstacles))
    ambient = float(rng.uniform(0.2, 0.5))
    lighting = Lighting(ambient=ambient, diffuse=float(rng.uniform(0.4, 0.8)),
                        direction=(float(rng.uniform(-0.6, 0.6)), float(rng.uniform(-0.6, 0.6)), -1.0))
    base = rng.uniform(0.25, 0.75, size=3)
    floor = (tuple(float(c) for c in np.clip(base + 0.06, 0, 1)), tuple(float(c) for c in np.clip(base - 0.06, 0, 1)))
    wall = tuple(float(c) for c in rng.uniform(0.5, 0.9, size=3))
    return scenario, body, lighting, floor, wall


def render_labelled(seed: int, width: int = 320, height: int = 240, min_pixels: int = 25,
                    min_side_px: float = 5.0) -> LabelledFrame:
    """Renders the random world of ``seed`` and labels it from its segmentation.

    Args:
        seed: the world's seed.
        width: image width.
        height: image height.
        min_pixels: objects with fewer visible pixels are not labelled.
        min_side_px: objects whose visible box is thinner than this are not labelled.

    Returns:
        The frame and its labels.
    """
    scenario, body, lighting, floor, wall = random_world(seed)
    mjcf = build_mjcf(scenario, body=body, lighting=lighting, floor_rgb=floor, wall_rgb=wall)
    with SimRobot(scenario, seed=seed, width=width, height=height, body=body, mjcf=mjcf, depth_noise=0.0) as robot:
        observation = robot.observe()
        rgb = observation.rgb
        segmentation = robot.segmentation(observation)
        found = boxes_from_segmentation(segmentation, object_geoms(robot.geom_names), min_pixels, min_side_px)
    # Kinds no detector knows are in the picture but get no label (they are background to YOLO).
    class_of = {o.name: CLASS_NAMES.index(o.cls) for o in scenario.objects if o.cls in CLASS_NAMES}
    names = sorted(n for n in found if n in class_of)
    return LabelledFrame(seed=seed, rgb=rgb, boxes=tuple((class_of[n], found[n][0]) for n in names),
                         object_ids=tuple(names))


def yolo_label_lines(boxes: tuple[tuple[int, Box], ...], width: int, height: int) -> list[str]:
    """Ultralytics label lines ``"class cx cy w h"`` (normalised) for pixel boxes."""
    lines = []
    for cls, box in boxes:
        cx, cy = box.center
        lines.append(f"{cls} {cx / width:.6f} {cy / height:.6f} {box.width / width:.6f} {box.height / height:.6f}")
    return lines


def holds_far_ball(frame: LabelledFrame, max_side_px: float = FAR_BALL_SIDE_PX) -> bool:
    """Whether a labelled frame holds a sports ball whose shorter box side is under ``max_side_px``."""
    ball = CLASS_NAMES.index("sports ball")
    return any(cls == ball and min(box.width, box.height) < max_side_px for cls, box in frame.boxes)


def far_ball_frames(first_seed: int, count: int, max_side_px: float = FAR_BALL_SIDE_PX) -> Iterator[LabelledFrame]:
    """The first ``count`` training frames from ``first_seed`` on that hold a far ball.

    Args:
        first_seed: the first training seed looked at.
        count: how many frames to yield.
        max_side_px: see :func:`holds_far_ball`.

    Returns:
        An iterator of labelled frames, in seed order.
    """
    seed, found = first_seed, 0
    while found < count:
        if seed >= SPLIT_SEEDS["val"]:
            raise ValueError("ran out of training seeds looking for far-ball frames")
        frame = render_labelled(seed)
        if holds_far_ball(frame, max_side_px):
            found += 1
            yield frame
        seed += 1


def split_seeds(split: str, count: int) -> Iterator[int]:
    """The seeds of a split."""
    if split not in SPLIT_SEEDS:
        raise ValueError(f"unknown split {split!r} (known: {', '.join(SPLIT_SEEDS)})")
    return iter(range(SPLIT_SEEDS[split], SPLIT_SEEDS[split] + count))


def write_dataset(out: Path, train: int = 600, val: int = 100, test: int = 150,
                  progress: Optional[callable] = None, far_balls: int = 0) -> Path:
    """Writes an Ultralytics-format dataset and its ``data.yaml``.

    Args:
        out: the dataset folder.
        train: number of training images.
        val: number of validation images.
        test: number of test images.
        progress: called with ``(split, done, total)``.
        far_balls: extra training images that each hold a far ball (see :func:`far_ball_frames`).

    Returns:
        The path of ``data.yaml``.

    Raises:
        ValueError: a negative count.
        OSError: a folder or file cannot be written (``out`` under a file, a full disk).
    """
    import cv2

    if min(train, val, test, far_balls) < 0:
        raise ValueError("image counts must be >= 0")
    out = Path(out)

    def save(split: str, frame: LabelledFrame) -> None:
        image = out / "images" / split / f"{frame.seed}.png"
        # Encoded in memory and written by Python: a failed write raises with its reason
        # (cv2.imwrite only returns False).
        ok, data = cv2.imencode(".png", cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
        if not ok:
            raise OSError(f"could not encode {image}")
        _write(image, data.tobytes())
        h, w = frame.rgb.shape[:2]
        _write(out / "labels" / split / f"{frame.seed}.txt",
               ("\n".join(yolo_label_lines(frame.boxes, w, h)) + ("\n" if frame.boxes else "")).encode())

    for split, count in (("train", train), ("val", val), ("test", test)):
        (out / "images" / split).mkdir(parents=True, exist_ok=True)
        (out / "labels" / split).mkdir(parents=True, exist_ok=True)
        for done, seed in enumerate(split_seeds(split, count), start=1):
            save(split, render_labelled(seed))
            if progress is not None:
                progress(split, done, count)
    for done, frame in enumerate(far_ball_frames(SPLIT_SEEDS["train"] + train, far_balls), start=1):
        save("train", frame)
        if progress is not None:
            progress("train (far balls)", done, far_balls)
    names = "\n".join(f"  {i}: {name}" for i, name in enumerate(CLASS_NAMES))
    data_yaml = out / "data.yaml"
    _write(data_yaml, f"path: {out.resolve()}\ntrain: images/train\nval: images/val\ntest: images/test\n"
                      f"names:\n{names}\n".encode())
    return data_yaml


def _write(path: Path, data: bytes) -> None:
    """Writes a file whole or not at all: a failed write (a full disk) removes the part written
    and raises naming the file."""
    try:
        path.write_bytes(data)
    except OSError as error:
        path.unlink(missing_ok=True)
        raise OSError(f"{path}: {error.strerror or error}") from None

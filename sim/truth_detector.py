"""The ground-truth detector: boxes from MuJoCo's segmentation render (SIMULATION).

Why: mission logic should be testable before a learned detector exists, and separately from
a learned detector's errors. This detector knows exactly which pixels belong to which object
(so occlusion and the field of view are respected) and then *behaves like a detector*:
tiny or barely visible objects are missed, boxes jitter by seeded noise, a seeded fraction of
objects is missed per frame, and scores fall for small, partly visible objects.
"""

from __future__ import annotations

import re
from typing import Optional

import numpy as np

from perception.types import Box, Detection, Observation
from sim.robot import SimRobot
from sim.scenarios import OBJECT_CLASSES

_OBJ_GEOM = re.compile(r"^obj:(?P<name>.+):\d+$")


def boxes_from_segmentation(segmentation: np.ndarray, geom_to_object: dict[int, str],
                            min_pixels: int = 12, min_side_px: float = 3.0) -> dict[str, tuple[Box, int]]:
    """Tight boxes of each object's visible pixels.

    Args:
        segmentation: ``(H, W)`` geom id per pixel, -1 for background.
        geom_to_object: which object each geom id belongs to (others are ignored).
        min_pixels: objects with fewer visible pixels are left out, as a labeller would.
        min_side_px: objects whose box is narrower or shorter than this are left out.

    Returns:
        ``{object name: (box, visible pixel count)}``; box edges are pixel edges
        (``x2 = last column + 1``).
    """
    result: dict[str, tuple[Box, int]] = {}
    if not geom_to_object:
        return result
    lut = np.full(max(geom_to_object) + 2, -1, dtype=np.int32)
    names = sorted(set(geom_to_object.values()))
    index = {name: i for i, name in enumerate(names)}
    for geom, name in geom_to_object.items():
        lut[geom] = index[name]
    ids = np.where((segmentation >= 0) & (segmentation < lut.size - 1), segmentation, lut.size - 1)
    objects = lut[ids]
    for i, name in enumerate(names):
        mask = objects == i
        count = int(np.count_nonzero(mask))
        if count < min_pixels:
            continue
        rows = np.flatnonzero(mask.any(axis=1))
        cols = np.flatnonzero(mask.any(axis=0))
        box = Box(float(cols[0]), float(rows[0]), float(cols[-1] + 1), float(rows[-1] + 1))
        if box.width < min_side_px or box.height < min_side_px:
            continue
        result[name] = (box, count)
    return result


def object_geoms(geom_names: list[str]) -> dict[int, str]:
    """Maps geom ids named ``obj:<name>:<i>`` to ``<name>``."""
    mapping = {}
    for geom_id, geom_name in enumerate(geom_names):
        match = _OBJ_GEOM.match(geom_name)
        if match:
            mapping[geom_id] = match.group("name")
    return mapping


class GroundTruthDetector:
    """Detector over the simulator's segmentation (SIMULATION, not a model).

    Args:
        robot: the :class:`SimRobot` whose frames are detected.
        seed: seeds noise and misses.
        miss_rate: probability an otherwise visible object is missed in a frame.
        box_noise_px: standard deviation of each box edge's jitter, pixels.
        min_pixels: fewer visible pixels than this is never detected.
        min_side_px: a box side shorter than this is never detected.
        classes: only these classes are reported (default: all).
    """

    source = "truth"

    def __init__(self, robot: SimRobot, seed: int = 0, miss_rate: float = 0.05, box_noise_px: float = 1.0,
                 min_pixels: int = 12, min_side_px: float = 3.0, classes: Optional[list[str]] = None) -> None:
        if not 0.0 <= miss_rate < 1.0:
            raise ValueError(f"miss_rate must be in [0, 1), got {miss_rate!r}")
        if box_noise_px < 0.0:
            raise ValueError(f"box_noise_px must be >= 0, got {box_noise_px!r}")
        self.robot = robot
        self.rng = np.random.default_rng(seed)
        self.miss_rate = miss_rate
        self.box_noise_px = box_noise_px
        self.min_pixels = min_pixels
        self.min_side_px = min_side_px
        self._geom_to_object = object_geoms(robot.geom_names)
        # Kinds no detector knows (a fire extinguisher, a traffic cone) carry no class: never reported.
        self._class_of = {o.name: o.cls for o in robot.scenario.objects if o.cls in OBJECT_CLASSES}
        self.class_names = sorted(set(self._class_of.values())) if classes is None else list(classes)

    def detect(self, image: np.ndarray) -> list[Detection]:
        """Detects on the robot's current observation (``image`` must be that frame's RGB)."""
        return self.detect_observation(self.robot.observe())

    def detect_observation(self, observation: Observation) -> list[Detection]:
        """Detections in ``observation``'s frame, from its segmentation."""
        segmentation = self.robot.segmentation(observation)
        height, width = segmentation.shape
        found = boxes_from_segmentation(segmentation, self._geom_to_object, self.min_pixels, self.min_side_px)
        detections = []
        for name in sorted(found):
            box, count = found[name]
            label = self._class_of.get(name, "")
            if label not in self.class_names:
                continue
            # Draw every random number whether or not the object is kept, so one object's
            # miss does not shift the noise of the others (traces stay comparable).
            miss, noise, score_noise = self.rng.random(), self.rng.standard_normal(4), self.rng.standard_normal()
            if miss < self.miss_rate:
                continue
            jitter = noise * self.box_noise_px
            noisy = Box(box.x1 + jitter[0], box.y1 + jitter[1], box.x2 + jitter[2], box.y2 + jitter[3]).clipped(width, height)
            if noisy.width < 1.0 or noisy.height < 1.0:
                continue
            score = float(np.clip(0.55 + 0.4 * min(1.0, count / 300.0) + 0.03 * score_noise, 0.0, 1.0))
            detections.append(Detection(box=noisy, label=label, score=score, source=self.source, object_id=name))
        return detections

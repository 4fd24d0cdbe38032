"""Mission factories with a broken detector, for the detector-error tests (``tests.detector_trees:NAME``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from perception.types import Detection
from trees.missions import find_object


class RaisingDetector:
    """Raises on every frame, or on every other frame with ``every=2``."""

    class_names = ["sports ball", "bottle", "cup", "suitcase"]

    def __init__(self, every: int = 1) -> None:
        self.every = every
        self.calls = 0

    def detect(self, image: np.ndarray) -> list[Detection]:
        self.calls += 1
        if self.calls % self.every == 0:
            raise RuntimeError("sensor unplugged")
        return []


def always_raising(robot: Any, vantage_points: Any, budget_s: float = 30.0) -> Any:
    return find_object(robot, RaisingDetector(), vantage_points=vantage_points, budget_s=budget_s)


def sometimes_raising(robot: Any, vantage_points: Any, budget_s: float = 5.0) -> Any:
    return find_object(robot, RaisingDetector(every=2), vantage_points=vantage_points, budget_s=budget_s)

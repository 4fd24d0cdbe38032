"""The detector contract: an image in, a list of detections out.

Why: missions must not care whether boxes come from a YOLO model run by onnxruntime, an
Ultralytics ``.pt`` file on a robot with a GPU, or the simulator's ground truth. They all
satisfy this protocol structurally.
"""

from __future__ import annotations

from typing import Protocol, Sequence, runtime_checkable

import numpy as np

from perception.types import Detection


@runtime_checkable
class Detector(Protocol):
    """Anything that finds objects of fixed classes in an RGB frame."""

    #: Class names this detector can report.
    class_names: Sequence[str]

    def detect(self, image: np.ndarray) -> list[Detection]:
        """Detects objects in an ``(H, W, 3) uint8`` RGB image.

        Args:
            image: the frame, RGB channel order.

        Returns:
            Detections with boxes in the image's pixel coordinates.
        """
        ...

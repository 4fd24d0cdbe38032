"""A detector that reads the robot's own detections topic instead of running a model here.

Why: the Pupper's accelerator runs YOLO on board and publishes ``vision_msgs/Detection2DArray``
on ``/detections``; running YOLO again on the Raspberry Pi's CPU costs about 230 ms a frame.
:class:`TopicDetector` satisfies ``perception.detector.Detector`` and is chosen like any other
detector (``--detector topic``): for each observation it answers with the detections stamped
nearest the frame's stamp (within ``max_age_s``), in the frame's pixels, so the tracker and
the servo cannot tell it from a model run in this process. Detections older than that, or
none at all, are an empty answer: the mission sees nothing, and stops when its target is gone.
"""

from __future__ import annotations

import threading
from collections import deque
from typing import Any, Optional

import numpy as np

from perception.types import Detection, Observation
from ros2 import convert, messages as msg
from ros2.link import DdsLink
from ros2.qos import SENSOR_DATA


class TopicDetector:
    """Detections from a ``Detection2DArray`` topic.

    Args:
        link: the robot's DDS link.
        config: the robot config's ``detections`` (``topic``, ``labels``, ``max_age_s``, ``image_size``).
    """

    def __init__(self, link: DdsLink, config: Any) -> None:
        self.config = config
        self.class_names = tuple(config.labels or ())
        self._lock = threading.Lock()
        self._arrays: deque[tuple[float, Any]] = deque(maxlen=30)
        #: Arrays received, detections dropped as malformed, and frames answered with nothing.
        self.received = 0
        self.dropped = 0
        self.stale = 0
        link.reader(config.topic, msg.Detection2DArray, SENSOR_DATA, self._on_array)

    def _on_array(self, message: Any) -> None:
        stamp = convert.stamp_to_seconds(message.header.stamp)
        with self._lock:
            self._arrays.append((stamp, message))
            self.received += 1

    def nearest(self, stamp: float) -> Optional[Any]:
        """The array stamped nearest ``stamp`` within ``max_age_s``, or None."""
        with self._lock:
            if not self._arrays:
                return None
            found_stamp, found = min(self._arrays, key=lambda item: abs(item[0] - stamp))
        return found if abs(found_stamp - stamp) <= self.config.max_age_s else None

    def detect_observation(self, observation: Observation) -> list[Detection]:
        """The detections for the frame of ``observation`` (by stamp), in its pixels."""
        message = self.nearest(observation.stamp)
        if message is None:
            self.stale += 1
            return []
        size = (observation.intrinsics.width, observation.intrinsics.height)
        given = tuple(self.config.image_size) if self.config.image_size else size
        decoded = convert.detections_from_message(message, image_size=given, labels=self.config.labels)
        self.dropped += decoded.dropped
        if given != size:
            return [scale_detection(d, size[0] / given[0], size[1] / given[1]) for d in decoded.detections]
        return list(decoded.detections)

    def detect(self, image: np.ndarray) -> list[Detection]:
        """Without a frame stamp, the newest detections within ``max_age_s`` of the newest array."""
        with self._lock:
            if not self._arrays:
                return []
            _, message = self._arrays[-1]
        decoded = convert.detections_from_message(message, image_size=(image.shape[1], image.shape[0]),
                                                  labels=self.config.labels)
        self.dropped += decoded.dropped
        return list(decoded.detections)


def scale_detection(detection: Detection, sx: float, sy: float) -> Detection:
    """``detection`` with its box scaled by ``sx``, ``sy`` (boxes given at another resolution)."""
    b = detection.box
    return Detection(type(b)(b.x1 * sx, b.y1 * sy, b.x2 * sx, b.y2 * sy), detection.label, detection.score,
                     detection.source, detection.object_id)

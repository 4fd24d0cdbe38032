"""A Kalman filter (filterpy) that smooths one target's box and coasts through missed frames.

Why: raw detections jitter by pixels and drop out for frames at a time (motion, partial
occlusion, a detector's miss). The servo wants a smooth box and its rate; the mission wants
to know when the target is really lost rather than merely missed once. A constant-velocity
filter over the box centre and size gives both: it predicts through misses and declares the
track lost only after ``max_coast_s`` of robot-clock time without a measurement.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np
from filterpy.kalman import KalmanFilter

from perception.types import Box, iou


class BoxTracker:
    """Constant-velocity Kalman filter over ``[cx, cy, w, h]`` and their rates.

    Args:
        measurement_noise_px: standard deviation of a detection's centre/size, pixels.
        acceleration_noise_px: standard deviation of the box's acceleration, px/s^2 (how fast
            the box may change its motion: robot turns move it by hundreds of px/s).
        max_coast_s: seconds of robot-clock time without a measurement before the track is lost.
        gate_px: a measurement whose centre is farther than this (plus the box size) from the
            prediction is not this target.
    """

    def __init__(self, measurement_noise_px: float = 2.0, acceleration_noise_px: float = 400.0,
                 max_coast_s: float = 1.0, gate_px: float = 60.0) -> None:
        for name, value in (("measurement_noise_px", measurement_noise_px),
                            ("acceleration_noise_px", acceleration_noise_px),
                            ("max_coast_s", max_coast_s), ("gate_px", gate_px)):
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f"BoxTracker {name} must be a finite number > 0, got {value!r}")
        self.measurement_noise_px = measurement_noise_px
        self.acceleration_noise_px = acceleration_noise_px
        self.max_coast_s = max_coast_s
        self.gate_px = gate_px
        self._kf: Optional[KalmanFilter] = None
        self._stamp = 0.0
        self.last_update = 0.0
        self.hits = 0

    @property
    def active(self) -> bool:
        """Whether a track exists (initialised and not lost)."""
        return self._kf is not None

    def reset(self) -> None:
        """Drops the track."""
        self._kf = None
        self.hits = 0

    def _make_filter(self, box: Box) -> KalmanFilter:
        kf = KalmanFilter(dim_x=8, dim_z=4)
        kf.H = np.hstack([np.eye(4), np.zeros((4, 4))])
        kf.R = np.eye(4) * self.measurement_noise_px ** 2
        cx, cy = box.center
        kf.x = np.array([cx, cy, box.width, box.height, 0.0, 0.0, 0.0, 0.0], dtype=float).reshape(8, 1)
        kf.P = np.diag([self.measurement_noise_px ** 2] * 4 + [200.0 ** 2] * 4)
        return kf

    def _predict_to(self, stamp: float) -> None:
        assert self._kf is not None
        dt = stamp - self._stamp
        if dt <= 0.0:
            return
        kf = self._kf
        kf.F = np.eye(8)
        kf.F[:4, 4:] = np.eye(4) * dt
        # Piecewise white-acceleration noise, one block per coordinate.
        q = self.acceleration_noise_px ** 2
        block = np.array([[dt ** 4 / 4.0, dt ** 3 / 2.0], [dt ** 3 / 2.0, dt ** 2]]) * q
        kf.Q = np.zeros((8, 8))
        for i in range(4):
            kf.Q[i, i], kf.Q[i, i + 4] = block[0, 0], block[0, 1]
            kf.Q[i + 4, i], kf.Q[i + 4, i + 4] = block[1, 0], block[1, 1]
        kf.predict()
        # Sizes cannot go negative whatever the rates say.
        kf.x[2, 0] = max(kf.x[2, 0], 1.0)
        kf.x[3, 0] = max(kf.x[3, 0], 1.0)
        self._stamp = stamp

    def predicted_box(self, stamp: float) -> Optional[Box]:
        """The box predicted at ``stamp`` without changing the filter, or ``None`` when inactive."""
        if self._kf is None:
            return None
        dt = max(0.0, stamp - self._stamp)
        x = self._kf.x[:, 0]
        return Box.from_center(x[0] + x[4] * dt, x[1] + x[5] * dt, max(x[2] + x[6] * dt, 1.0),
                               max(x[3] + x[7] * dt, 1.0))

    def matches(self, box: Box, stamp: float) -> bool:
        """Whether a measurement plausibly belongs to the current track (gating)."""
        predicted = self.predicted_box(stamp)
        if predicted is None:
            return True
        if iou(predicted, box) > 0.1:
            return True
        (pu, pv), (mu, mv) = predicted.center, box.center
        reach = self.gate_px + 0.5 * max(predicted.width, predicted.height)
        return math.hypot(pu - mu, pv - mv) <= reach

    def step(self, stamp: float, measurement: Optional[Box]) -> Optional[Box]:
        """Advances the filter to ``stamp`` and folds in a measurement if there is one.

        Args:
            stamp: robot-clock time of the frame.
            measurement: the target's detected box in that frame, or ``None`` for a miss.

        Returns:
            The filtered box, or ``None`` when there is no track (never started, or lost after
            coasting for longer than ``max_coast_s``).
        """
        if self._kf is None:
            if measurement is None:
                return None
            self._kf = self._make_filter(measurement)
            self._stamp = stamp
            self.last_update = stamp
            self.hits = 1
            return measurement
        self._predict_to(stamp)
        if measurement is not None:
            cx, cy = measurement.center
            self._kf.update(np.array([cx, cy, measurement.width, measurement.height], dtype=float))
            self.last_update = stamp
            self.hits += 1
        elif stamp - self.last_update > self.max_coast_s:
            self.reset()
            return None
        x = self._kf.x[:, 0]
        return Box.from_center(x[0], x[1], max(x[2], 1.0), max(x[3], 1.0))

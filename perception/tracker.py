"""A Kalman filter (filterpy) that smooths one target's box and coasts through missed frames.

Why: raw detections jitter by pixels and drop out for frames at a time (motion, partial
occlusion, a detector's miss). The servo wants a smooth box and its rate; the mission wants
to know when the target is really lost rather than merely missed once. A constant-velocity
filter over the box centre and size gives both: it predicts through misses and declares the
track lost only after ``max_coast_s`` of robot-clock time without a measurement.

Why the step is written out here rather than calling ``KalmanFilter.predict``/``update``: the
tracker runs on every camera frame inside the tick, and filterpy's methods allocate a dozen
small arrays per call (a fresh ``F`` and ``Q`` built by this module each frame, the products,
the prior and posterior copies ``x_prior``/``P_prior``/``x_post``/``P_post`` and a deep copy
of ``z``), which together cost more than the maths. The tracker reads none of those copies.
So a filterpy ``KalmanFilter`` still holds the filter (``x``, ``P``, ``F``, ``Q``, ``H``,
``R``, set up the filterpy way), ``F`` and ``Q`` are rebuilt in place only when the frame
interval changes, and the step performs filterpy's own equations, in filterpy's order and
with the same numpy products (``dot`` into preallocated buffers, the Joseph-form covariance
update, ``numpy.linalg.inv`` of the innovation covariance), so the result is the same floating
point result bit for bit; ``tests/test_tracker.py`` checks this against the filterpy calls
on recorded missions.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np
from filterpy.kalman import KalmanFilter

from perception.params import require_positive_finite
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
            require_positive_finite(name, value, "BoxTracker")
        self.measurement_noise_px = measurement_noise_px
        self.acceleration_noise_px = acceleration_noise_px
        self.max_coast_s = max_coast_s
        self.gate_px = gate_px
        self._kf = self._make_filter()
        self._active = False
        self._dt = math.nan  # the interval F and Q currently hold
        self._stamp = 0.0
        self.last_update = 0.0
        self.hits = 0
        # Work buffers of the step: one per intermediate product of filterpy's equations.
        self._z = np.zeros((4, 1))
        self._x8 = np.zeros((8, 1))
        self._y = np.zeros((4, 1))
        self._pht = np.zeros((8, 4))
        self._s = np.zeros((4, 4))
        self._k = np.zeros((8, 4))
        self._kr = np.zeros((8, 4))
        self._a88 = np.zeros((8, 8))
        self._b88 = np.zeros((8, 8))
        self._i_kh = np.zeros((8, 8))

    @property
    def active(self) -> bool:
        """Whether a track exists (initialised and not lost)."""
        return self._active

    def reset(self) -> None:
        """Drops the track."""
        self._active = False
        self.hits = 0

    def _make_filter(self) -> KalmanFilter:
        kf = KalmanFilter(dim_x=8, dim_z=4)
        kf.H = np.hstack([np.eye(4), np.zeros((4, 4))])
        kf.R = np.eye(4) * self.measurement_noise_px ** 2
        kf.F = np.eye(8)
        kf.Q = np.zeros((8, 8))
        return kf

    def _start(self, box: Box) -> None:
        kf = self._kf
        cx, cy = box.center
        kf.x = np.array([cx, cy, box.width, box.height, 0.0, 0.0, 0.0, 0.0], dtype=float).reshape(8, 1)
        kf.P = np.diag([self.measurement_noise_px ** 2] * 4 + [200.0 ** 2] * 4)
        self._active = True

    def _set_interval(self, dt: float) -> None:
        """Writes ``F`` and ``Q`` for a frame interval of ``dt`` seconds into the filter's arrays."""
        if dt == self._dt:
            return
        kf = self._kf
        for i in range(4):
            kf.F[i, i + 4] = dt
        # Piecewise white-acceleration noise, one block per coordinate.
        q = self.acceleration_noise_px ** 2
        block = np.array([[dt ** 4 / 4.0, dt ** 3 / 2.0], [dt ** 3 / 2.0, dt ** 2]]) * q
        for i in range(4):
            kf.Q[i, i], kf.Q[i, i + 4] = block[0, 0], block[0, 1]
            kf.Q[i + 4, i], kf.Q[i + 4, i + 4] = block[1, 0], block[1, 1]
        self._dt = dt

    def _predict_to(self, stamp: float) -> None:
        dt = stamp - self._stamp
        if dt <= 0.0:
            return
        self._set_interval(dt)
        kf = self._kf
        x, P, F = kf.x, kf.P, kf.F
        # filterpy's predict: x = F x; P = alpha^2 (F P) F^T + Q (alpha = 1).
        np.dot(F, x, out=self._x8)
        x[...] = self._x8
        np.dot(F, P, out=self._a88)
        np.dot(self._a88, F.T, out=P)
        P *= kf._alpha_sq
        P += kf.Q
        # Sizes cannot go negative whatever the rates say.
        x[2, 0] = max(x[2, 0], 1.0)
        x[3, 0] = max(x[3, 0], 1.0)
        self._stamp = stamp

    def _update(self, box: Box) -> None:
        kf = self._kf
        x, P, R = kf.x, kf.P, kf.R
        z = self._z
        cx, cy = box.center
        z[0, 0], z[1, 0], z[2, 0], z[3, 0] = cx, cy, box.width, box.height
        # filterpy's update: y = z - H x; S = H P H^T + R; K = P H^T S^-1; x += K y;
        # P = (I - K H) P (I - K H)^T + K R K^T (Joseph form). H is [I 0], so H x, P H^T and
        # H P H^T are slices of x and P, and I - K H is I with K taken off its first four
        # columns: every product by H's ones and zeros is exact, so the slices are the same
        # floats as the products, without four matrix products a frame.
        np.subtract(z, x[:4], out=self._y)
        np.copyto(self._pht, P[:, :4])  # contiguous, as the product was, for the same product below
        np.add(P[:4, :4], R, out=self._s)
        np.dot(self._pht, kf.inv(self._s), out=self._k)
        np.dot(self._k, self._y, out=self._x8)
        x += self._x8
        np.copyto(self._i_kh, kf._I)
        self._i_kh[:, :4] -= self._k
        np.dot(self._i_kh, P, out=self._a88)
        np.dot(self._a88, self._i_kh.T, out=self._b88)
        np.dot(self._k, R, out=self._kr)
        np.dot(self._kr, self._k.T, out=self._a88)
        np.add(self._b88, self._a88, out=P)

    def predicted_box(self, stamp: float) -> Optional[Box]:
        """The box predicted at ``stamp`` without changing the filter, or ``None`` when inactive."""
        if not self._active:
            return None
        dt = max(0.0, stamp - self._stamp)
        x = self._kf.x[:, 0]
        return Box.from_center(x[0] + x[4] * dt, x[1] + x[5] * dt, max(x[2] + x[6] * dt, 1.0),
                               max(x[3] + x[7] * dt, 1.0))

    def matches(self, box: Box, stamp: float, predicted: Optional[Box] = None) -> bool:
        """Whether a measurement plausibly belongs to the current track (gating).

        Args:
            box: the measurement.
            stamp: its frame's time.
            predicted: :meth:`predicted_box` at ``stamp``, when the caller has it already.
        """
        if predicted is None:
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
        if not self._active:
            if measurement is None:
                return None
            self._start(measurement)
            self._stamp = stamp
            self.last_update = stamp
            self.hits = 1
            return measurement
        self._predict_to(stamp)
        if measurement is not None:
            self._update(measurement)
            self.last_update = stamp
            self.hits += 1
        elif stamp - self.last_update > self.max_coast_s:
            self.reset()
            return None
        x = self._kf.x[:, 0]
        return Box.from_center(x[0], x[1], max(x[2], 1.0), max(x[3], 1.0))

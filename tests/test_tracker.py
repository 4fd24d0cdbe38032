"""The Kalman box tracker: smoothing, coasting through misses, losing the track, gating."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Optional

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from perception.tracker import BoxTracker
from perception.types import Box, iou


def moving_box(t: float) -> Box:
    return Box.from_center(100.0 + 50.0 * t, 120.0, 20.0, 20.0)  # 50 px/s to the right


def test_predicts_through_missed_frames():
    tracker = BoxTracker(max_coast_s=1.0)
    for i in range(10):
        tracker.step(0.1 * i, moving_box(0.1 * i))
    # Five missed frames: the track coasts along its velocity.
    for i in range(10, 15):
        box = tracker.step(0.1 * i, None)
        assert box is not None
    cx, _ = box.center
    assert cx == pytest.approx(moving_box(1.4).center[0], abs=4.0)


def test_track_lost_after_max_coast():
    tracker = BoxTracker(max_coast_s=0.5)
    tracker.step(0.0, moving_box(0.0))
    tracker.step(0.1, moving_box(0.1))
    assert tracker.step(0.5, None) is not None
    assert tracker.step(0.7, None) is None
    assert not tracker.active


def test_smooths_jitter():
    rng = np.random.default_rng(3)
    tracker = BoxTracker(measurement_noise_px=3.0)
    raw_err, filt_err = [], []
    for i in range(60):
        t = 0.1 * i
        truth = moving_box(t)
        noisy = Box.from_center(truth.center[0] + rng.normal(0, 3), truth.center[1] + rng.normal(0, 3), 20, 20)
        box = tracker.step(t, noisy)
        if i > 10:
            raw_err.append(abs(noisy.center[0] - truth.center[0]))
            filt_err.append(abs(box.center[0] - truth.center[0]))
    assert np.mean(filt_err) < np.mean(raw_err)


def test_gate_rejects_a_far_box():
    tracker = BoxTracker(gate_px=40.0)
    tracker.step(0.0, Box.from_center(50, 120, 20, 20))
    tracker.step(0.1, Box.from_center(52, 120, 20, 20))
    assert tracker.matches(Box.from_center(60, 120, 20, 20), 0.2)
    assert not tracker.matches(Box.from_center(280, 120, 20, 20), 0.2)


def test_invalid_parameters():
    with pytest.raises(ValueError, match="max_coast_s"):
        BoxTracker(max_coast_s=0.0)

# --------------------------------------------------------------------------- the old maths
# The tracker as it was when it called filterpy's KalmanFilter.predict/update every frame
# (fresh F and Q each call). The preallocated step must give the same floats: missions
# depend on them tick for tick.

class ReferenceBoxTracker:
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


def _replay(tracker, sequence, resets=()):
    outs = []
    for i, item in enumerate(sequence):
        if i in resets:
            tracker.reset()
        box = None if item["box"] is None else Box(*item["box"])
        out = tracker.step(item["t"], box)
        predicted = tracker.predicted_box(item["t"] + 0.05)
        outs.append((None if out is None else (out.x1, out.y1, out.x2, out.y2),
                     None if predicted is None else (predicted.x1, predicted.y1, predicted.x2, predicted.y2),
                     tracker.active, tracker.hits, tracker.last_update))
    return outs


def _assert_same(new, old):
    assert len(new) == len(old)
    for (box, pred, *rest), (box0, pred0, *rest0) in zip(new, old):
        assert rest == rest0
        for a, b in ((box, box0), (pred, pred0)):
            assert (a is None) == (b is None)
            if a is not None:
                np.testing.assert_allclose(a, b, rtol=0.0, atol=1e-12)


def _recorded() -> dict:
    path = Path(__file__).parent / "data" / "tracker_sequences.json"
    return json.loads(path.read_text())["sequences"]


@pytest.mark.parametrize("mission", ["ball_behind_robot", "ball_behind_obstacle", "ball_far"])
def test_matches_the_filterpy_calls_on_recorded_missions(mission):
    sequence = _recorded()[mission]
    assert any(item["box"] is None for item in sequence) or mission == "ball_far"
    _assert_same(_replay(BoxTracker(max_coast_s=2.0), sequence), _replay(ReferenceBoxTracker(max_coast_s=2.0), sequence))


def test_matches_the_filterpy_calls_through_irregular_frames_losses_and_resets():
    rng = np.random.default_rng(15)
    t, sequence, missing = 0.0, [], False
    for i in range(600):
        t += float(rng.choice([0.1, 0.1, 0.1, 0.2, 0.05, 0.0, rng.uniform(0.01, 0.7)]))
        missing = rng.random() < (0.85 if missing else 0.15)  # misses come in bursts
        if missing:
            sequence.append({"t": t, "box": None})
            continue
        cx, cy = 160 + 120 * np.sin(0.3 * t) + rng.normal(0, 3), 120 + rng.normal(0, 3)
        w, h = rng.uniform(2, 80, size=2)
        sequence.append({"t": t, "box": [cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2]})
    resets = set(rng.integers(0, 600, size=8).tolist())
    for params in ({}, {"measurement_noise_px": 5.0, "acceleration_noise_px": 50.0, "max_coast_s": 0.4}):
        new = _replay(BoxTracker(**params), sequence, resets)
        old = _replay(ReferenceBoxTracker(**params), sequence, resets)
        assert sum(out is None for out, *_ in old) > 10  # the sequence does lose its track
        _assert_same(new, old)

"""The Kalman box tracker: smoothing, coasting through misses, losing the track, gating."""

from __future__ import annotations

import numpy as np
import pytest

from perception.tracker import BoxTracker
from perception.types import Box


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

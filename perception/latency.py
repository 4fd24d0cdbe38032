"""Per-stage latency: how long each step of a tick took, as median and p95 milliseconds.

Why: "is it fast enough" is a question about stages (the render, the detector's three
steps, the tracker, the servo, the VLM), not about a whole run's wall time. A recorder keyed
by stage name, fed with ``time.perf_counter`` durations by whoever does the work, answers it
in every run's summary.

The house rule holds: these figures are *measured* for people to read and never decide
anything. No leaf reads a monitor; recording is append-only, and a run's trace is the same
with or without one.

Stages recorded by treehound (milliseconds of wall time unless the name says otherwise):
    ``render`` (a camera pass), ``detector_pre`` / ``detector_inference`` / ``detector_post``
    (an ONNX detector's letterbox, forward pass and decode), ``detector`` (a whole detect
    call), ``tracker`` (target selection and the Kalman step), ``servo`` (the servo leaf),
    ``vlm_round_trip`` (an HTTP request, wall), ``vlm_time_to_answer`` (robot-clock
    milliseconds from submitting a VLM question to its answer), ``tick`` (one tree tick).
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from typing import Callable, Iterator, Mapping, TypeVar

import numpy as np

T = TypeVar("T")

#: The stages a summary always lists, in display order (others follow, sorted).
STAGES = ("render", "detector_pre", "detector_inference", "detector_post", "detector", "tracker", "servo",
          "vlm_round_trip", "vlm_time_to_answer", "tick")


def describe(values_ms: "list[float] | np.ndarray") -> dict[str, float]:
    """``{"median": ..., "p95": ..., "n": ...}`` of a list of milliseconds (empty: n 0, no figures)."""
    values = np.asarray(values_ms, dtype=np.float64)
    if values.size == 0:
        return {"n": 0}
    return {"median": round(float(np.median(values)), 4), "p95": round(float(np.percentile(values, 95)), 4),
            "n": int(values.size)}


class LatencyMonitor:
    """Collects durations per stage.

    A stage's samples are kept whole (a run is minutes of ticks: tens of thousands of floats
    at most), so the median and p95 are exact rather than sketched.
    """

    def __init__(self) -> None:
        self._samples: dict[str, list[float]] = {}

    def record(self, stage: str, ms: float) -> None:
        """Adds one duration of ``stage``, milliseconds (negative or non-finite ones are ignored)."""
        if ms >= 0.0 and ms != float("inf"):
            self._samples.setdefault(stage, []).append(float(ms))

    @contextmanager
    def time(self, stage: str) -> Iterator[None]:
        """Times the ``with`` block as one sample of ``stage`` (wall time, ``perf_counter``)."""
        start = time.perf_counter()
        try:
            yield
        finally:
            self.record(stage, (time.perf_counter() - start) * 1e3)

    def samples(self, stage: str) -> list[float]:
        """The recorded durations of ``stage`` (a copy)."""
        return list(self._samples.get(stage, ()))

    def summary(self) -> dict[str, dict[str, float]]:
        """Median, p95 and count per stage: the known :data:`STAGES` first, then any others."""
        names = [s for s in STAGES if s in self._samples] + sorted(set(self._samples) - set(STAGES))
        return {name: describe(self._samples[name]) for name in names}


def timed(monitor: "LatencyMonitor | None", stage: str, work: Callable[[], T]) -> T:
    """``work()``, timed as one sample of ``stage`` when there is a monitor (nothing else changes)."""
    if monitor is None:
        return work()
    with monitor.time(stage):
        return work()


def fps(summary: Mapping[str, Mapping[str, float]], stage: str = "detector") -> "float | None":
    """Frames per second that ``stage``'s median allows (None when it has no samples)."""
    median = summary.get(stage, {}).get("median")
    return round(1e3 / median, 1) if median else None


def format_table(summary: Mapping[str, Mapping[str, float]]) -> str:
    """The per-stage figures as a small text table, for the command line."""
    lines = [f"    {'stage':20s} {'median ms':>10s} {'p95 ms':>10s} {'n':>7s}"]
    for name, figures in summary.items():
        if figures.get("n"):
            lines.append(f"    {name:20s} {figures['median']:10.3f} {figures['p95']:10.3f} {int(figures['n']):7d}")
    return "\n".join(lines)

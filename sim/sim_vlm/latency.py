"""When a simulated VLM answer is released: the latency model and the pending request (SIMULATION).

Why: a VLM call takes seconds and a tick must not wait for it. The simulated answer is
written at once and released after a latency in SIM seconds (uniform for the ideal profile,
heavy-tailed lognormal for the realistic one), so the same leaf that polls an HTTP future
polls this request.
"""

from __future__ import annotations

import math

import numpy as np

from sim.robot import SimRobot


class SimRequest:
    """A simulated answer, released once the robot's clock reaches ``ready_at``."""

    def __init__(self, robot: SimRobot, ready_at: float, text: str) -> None:
        self._robot = robot
        self.ready_at = ready_at
        self._text = text
        self.cancelled = False

    def done(self) -> bool:
        return not self.cancelled and self._robot.now() >= self.ready_at

    def text(self) -> str:
        return self._text

    def cancel(self) -> None:
        self.cancelled = True


def sample_latency(profile: str, latency_s: float, latency_jitter_s: float, latency_p99_ratio: float,
                   rng: np.random.Generator) -> float:
    """One request's latency in SIM seconds: uniform +- jitter (ideal) or lognormal (realistic)."""
    if not math.isfinite(latency_s):
        return math.inf
    if profile == "ideal":
        return max(0.1, latency_s + latency_jitter_s * (2.0 * float(rng.random()) - 1.0))
    sigma = math.log(latency_p99_ratio) / 2.3263
    return max(0.1, latency_s * math.exp(sigma * float(rng.standard_normal())))

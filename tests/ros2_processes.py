"""Processes and a wire observer for the ROS 2 tests: ``sim-robot`` and ``run --robot ros2``
in processes of their own, on a DDS domain of the test's own, over loopback.

Why: the end-to-end tests must go through the wire exactly as a deployment does (two
processes, DDS discovery, ROS 2 topics), and must watch that wire from a third party, the test
itself, rather than trust what either process says it did.
"""

from __future__ import annotations

import itertools
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, Optional

ROOT = Path(__file__).resolve().parent.parent
_domains = itertools.count()


def dds_env(domain: Optional[int] = None) -> dict[str, str]:
    """An environment on loopback DDS and a domain no other test (or xdist worker) uses."""
    from ros2.qos import LOOPBACK_CYCLONEDDS_URI

    if domain is None:
        domain = 1 + (os.getpid() * 7 + next(_domains)) % 200
    env = dict(os.environ, CYCLONEDDS_URI=LOOPBACK_CYCLONEDDS_URI, ROS_DOMAIN_ID=str(domain), MUJOCO_GL="egl",
               PYTHONUNBUFFERED="1")
    os.environ["CYCLONEDDS_URI"] = LOOPBACK_CYCLONEDDS_URI  # this process's observer too
    return env


def treehound(*args: str) -> list[str]:
    return [sys.executable, "-m", "treehound", *args]


class SimRobotProcess:
    """``treehound sim-robot`` in a process of its own; :meth:`stop` returns its ground truth.

    The tests serve at twice real time (a slower machine simply falls behind: the mission
    ticks on ``/clock``); the bench serves at the real-time factor it measures latency at.
    """

    def __init__(self, tmp: Path, env: dict[str, str], scenario: str, *extra: str,
                 real_time_factor: float = 2.0) -> None:
        stem = Path(scenario).stem  # a registered name, or a scenario file
        self.truth_path = tmp / f"truth-{stem}.json"
        self.calibration_path = tmp / f"calibration-{stem}.json"
        self.process = subprocess.Popen(
            treehound("sim-robot", "--scenario", scenario, "--truth-out", str(self.truth_path),
                      "--calibration-out", str(self.calibration_path),
                      "--real-time-factor", f"{real_time_factor:g}", *extra),
            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)

    def wait_ready(self, timeout_s: float = 60.0) -> dict:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.calibration_path.exists() and self.calibration_path.stat().st_size:
                return json.loads(self.calibration_path.read_text())
            if self.process.poll() is not None:
                raise AssertionError(f"sim-robot exited {self.process.returncode}: {self.process.stdout.read()}")
            time.sleep(0.05)
        raise AssertionError("sim-robot did not come up")

    def stop(self, timeout_s: float = 30.0) -> dict:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
        out, _ = self.process.communicate(timeout=timeout_s)
        assert self.process.returncode == 0, out
        return json.loads(self.truth_path.read_text())

    def kill(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
        self.process.communicate(timeout=30)


def mission(env: dict[str, str], *args: str) -> subprocess.Popen:
    """``treehound run --robot ros2 ... --quiet --json`` started (not waited for)."""
    return subprocess.Popen(treehound("run", "--robot", "ros2", "--quiet", "--json", *args), cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finish(process: subprocess.Popen, timeout_s: float = 240.0) -> tuple[int, Optional[dict], str]:
    """Waits for a mission; returns its exit status, its JSON summary (None without one), stderr."""
    out, err = process.communicate(timeout=timeout_s)
    lines = [line for line in out.splitlines() if line.startswith("{")]
    return process.returncode, (json.loads(lines[-1]) if lines else None), err


class WireObserver:
    """Records, with this process's wall time, every sample on the topics it is asked to watch."""

    def __init__(self, domain: int) -> None:
        from ros2.link import DdsLink

        self.link = DdsLink(domain)
        self.samples: dict[str, list[tuple[float, Any]]] = {}
        self._lock = threading.Lock()

    def watch(self, topic: str, message_type: type, qos: Any) -> None:
        self.samples.setdefault(topic, [])

        def record(sample: Any) -> None:
            with self._lock:
                self.samples[topic].append((time.monotonic(), sample))

        self.link.reader(topic, message_type, qos, record)

    def of(self, topic: str) -> list[tuple[float, Any]]:
        with self._lock:
            return list(self.samples.get(topic, []))

    def close(self) -> None:
        self.link.close()

"""Latency of the Ultralytics ``.pt`` backend, for environments with the ``[train]`` extra.

The main environment (no Ultralytics, no MuJoCo needed here) writes frames with
``bench_yolo.py --dump frames.npz``; this script times the ``.pt`` checkpoint on them, so the
figure can be set beside onnxruntime's. Prints figures, asserts nothing.

Run: ``python bench/bench_yolo_pt.py frames.npz perception/models/sim_yolo11n.pt``
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from perception.yolo import UltralyticsDetector  # noqa: E402


def main() -> None:
    frames = list(np.load(sys.argv[1])["frames"])
    detector = UltralyticsDetector(sys.argv[2], imgsz=320)
    for frame in frames[:5]:
        detector.detect(frame)
    times = []
    for frame in frames:
        start = time.perf_counter()
        detector.detect(frame)
        times.append((time.perf_counter() - start) * 1e3)
    times.sort()
    print(f"ultralytics .pt (torch CPU)         median {statistics.median(times):6.2f} ms   "
          f"p95 {times[int(0.95 * (len(times) - 1))]:6.2f} ms   n={len(times)}")


if __name__ == "__main__":
    main()

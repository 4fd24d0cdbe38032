"""Benchmark of the YOLO detector: prints figures, asserts nothing.

Side by side in one run, on the same frames and the same ``.onnx`` file:
    * onnxruntime (the runtime backend), per-frame latency median and p95, ms;
    * OpenCV DNN on the same model;
    * Ultralytics on the ``.pt`` checkpoint, when Ultralytics is installed and ``--pt`` is given;
then the real-time factor of whole missions with YOLO at 10 Hz beside the ground-truth detector.

Run: ``.venv/bin/python bench/bench_yolo.py [--frames N] [--pt path/to/best.pt]``
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import sim  # noqa: F401  (headless GL)
from perception.yolo import DEFAULT_MODEL, YoloOnnxDetector, decode_output, unletterbox_boxes
from sim.dataset import render_labelled
from sim.episode import run_episode


def latencies(fn, frames, warmup: int = 5) -> list[float]:
    for frame in frames[:warmup]:
        fn(frame)
    out = []
    for frame in frames:
        start = time.perf_counter()
        fn(frame)
        out.append((time.perf_counter() - start) * 1e3)
    return out


def describe(name: str, values: list[float]) -> str:
    values = sorted(values)
    return (f"{name:34s} median {statistics.median(values):6.2f} ms   p95 {values[int(0.95 * (len(values) - 1))]:6.2f} ms"
            f"   n={len(values)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--pt", default=None, help="an Ultralytics .pt checkpoint to time as well")
    parser.add_argument("--missions", default="ball_in_view,ball_behind_robot,ball_far")
    parser.add_argument("--dump", default=None, help="also write the frames to this .npz (for bench_yolo_pt.py)")
    ns = parser.parse_args()
    frames = [render_labelled(950_000 + i).rgb for i in range(ns.frames)]
    if ns.dump:
        np.savez_compressed(ns.dump, frames=np.stack(frames))

    ort_detector = YoloOnnxDetector(DEFAULT_MODEL)
    rows = [describe(f"onnxruntime {ort_detector.input_shape[1]}x{ort_detector.input_shape[0]}",
                     latencies(ort_detector.detect, frames))]

    import cv2

    net = cv2.dnn.readNetFromONNX(str(DEFAULT_MODEL))
    net.setPreferableBackend(cv2.dnn.DNN_BACKEND_OPENCV)

    def opencv_detect(frame: np.ndarray):
        tensor, scale, pad = ort_detector.preprocess(frame)
        net.setInput(tensor)
        output = net.forward()
        xyxy, scores, cls = decode_output(output, 0.25, 0.45, agnostic=ort_detector.agnostic_nms)
        return unletterbox_boxes(xyxy, scale, pad, frame.shape[:2]), scores, cls

    rows.append(describe("opencv dnn (same .onnx)", latencies(opencv_detect, frames)))
    # The two backends should agree on what they see.
    agree = sum(len(ort_detector.detect(f)) == len(opencv_detect(f)[1]) for f in frames[:20])
    if ns.pt:
        # Needs Ultralytics (the [train] extra) in this environment.
        try:
            from perception.yolo import UltralyticsDetector

            pt = UltralyticsDetector(ns.pt, imgsz=ort_detector.input_shape[1])
            rows.append(describe("ultralytics .pt", latencies(pt.detect, frames)))
        except Exception as error:  # optional backend: report, do not fail the benchmark
            rows.append(f"ultralytics .pt                    unavailable: {error}")
    else:
        rows.append("ultralytics .pt                    skipped (pass --pt; needs the [train] extra)")

    print(f"frames: {len(frames)} rendered 320x240 frames from held-out seeds; threads: 2")
    for row in rows:
        print(row)
    print(f"backends agree on the detection count in {agree}/20 frames")
    print()
    print(f"{'mission':24s} {'detector':9s} {'outcome':9s} {'sim s':>7s} {'wall s':>7s} {'RTF':>6s}")
    for name in ns.missions.split(","):
        for detector in ("yolo", "truth"):
            s = run_episode(name, detector=detector).summary
            print(f"{name:24s} {detector:9s} {s['outcome']:9s} {s['sim_time_s']:7.1f} {s['wall_s']:7.2f} "
                  f"{s['sim_time_s'] / s['wall_s']:6.1f}x")


if __name__ == "__main__":
    main()

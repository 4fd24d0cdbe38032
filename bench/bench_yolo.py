"""Benchmark of the YOLO detector: prints figures, asserts nothing.

Side by side in one run, on the same frames, interleaved round by round (so a busy machine
slows every backend alike and the ratios stay meaningful):
    * onnxruntime on the shipped fp32 model and on its int8 quantisation (forward pass alone,
      and a whole ``detect``: letterbox, forward pass, decode), median and p95, ms;
    * OpenCV DNN on the same fp32 ``.onnx``;
    * with ``--options``, the onnxruntime CPU settings that were tried (graph optimisation
      level, one thread, parallel execution mode, spinning intra-op threads, denormals as zero);
    * with ``--alt PATH``, another quantisation of the model (e.g. the other graph format), timed
      and scored beside the shipped one;
    * with ``--profile``, where each precision's forward pass goes: onnxruntime's profiler,
      node time summed by op type;
then mAP50 and ball recall of both precisions on the same held-out frames (the test
protocol: seeds 900000.., each frame rendered once and seen by both models), and the
real-time factor of whole missions with each detector at 10 Hz.

Run: ``nice -n 10 .venv/bin/python bench/bench_yolo.py [--frames N] [--rounds N] [--eval N] [--options]
[--alt other.int8.onnx] [--profile] [--pt best.pt]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

import sim  # noqa: F401  (headless GL)
from perception.yolo import DEFAULT_MODEL, INT8_MODEL, YoloOnnxDetector, decode_output, unletterbox_boxes
from sim.dataset import CLASS_NAMES, render_labelled
from sim.episode import run_episode
from sim.quantize import HELD_OUT_SEEDS


def timed(fn, inputs) -> list[float]:
    out = []
    for item in inputs:
        start = time.perf_counter()
        fn(item)
        out.append((time.perf_counter() - start) * 1e3)
    return out


def describe(name: str, values: list[float], reference: float | None = None) -> str:
    values = sorted(values)
    median = statistics.median(values)
    ratio = f"   {reference / median:5.2f}x opencv" if reference else ""
    return (f"{name:40s} median {median:6.2f} ms   p95 {values[int(0.95 * (len(values) - 1))]:6.2f} ms"
            f"   n={len(values)}{ratio}")


def session(path, level: str = "all", threads: int = 2, parallel: bool = False, **config: str):
    """An onnxruntime session with the detector's options but for the ones given (``config``:
    session config entries, e.g. ``{"session.intra_op.allow_spinning": "1"}``)."""
    import onnxruntime as ort

    from perception.yolo import session_options

    options = session_options(threads)
    for key, value in config.items():
        options.add_session_config_entry(key, value)
    options.graph_optimization_level = {"basic": ort.GraphOptimizationLevel.ORT_ENABLE_BASIC,
                                        "extended": ort.GraphOptimizationLevel.ORT_ENABLE_EXTENDED,
                                        "all": ort.GraphOptimizationLevel.ORT_ENABLE_ALL}[level]
    if parallel:
        options.execution_mode = ort.ExecutionMode.ORT_PARALLEL
    return ort.InferenceSession(str(path), sess_options=options, providers=["CPUExecutionProvider"])


def accuracy(count: int, alt=None) -> dict:
    from perception.metrics import evaluate, mean_ap

    models = {"fp32": YoloOnnxDetector(DEFAULT_MODEL, conf_threshold=0.001, agnostic_nms=False),
              "int8": YoloOnnxDetector(INT8_MODEL, conf_threshold=0.001, agnostic_nms=False)}
    if alt:
        models["alt int8"] = YoloOnnxDetector(alt, conf_threshold=0.001, agnostic_nms=False)
    detections: dict = {k: [] for k in models}
    truths = []
    for seed in list(HELD_OUT_SEEDS)[:count]:
        frame = render_labelled(seed)
        for name, model in models.items():
            detections[name].append(model.detect(frame.rgb))
        truths.append([(CLASS_NAMES[c], box) for c, box in frame.boxes])
    out = {}
    for name, dets in detections.items():
        ball = evaluate([[d for d in f if d.score >= 0.25] for f in dets], truths, iou_threshold=0.5)["sports ball"]
        out[name] = (mean_ap(evaluate(dets, truths, iou_threshold=0.5)), ball.recall, ball.ground_truth)
    return out


def op_profile(path, tensors: list[np.ndarray], top: int = 8) -> tuple[float, list[tuple[str, float, int]]]:
    """Where a forward pass goes: onnxruntime's own profiler over ``tensors``, summed by op type.

    Returns:
        ``(median ms per run as the profiler saw it, [(op type, share of node time, node count)])``
        for the ``top`` op types by time.
    """
    import json

    import onnxruntime as ort

    from perception.yolo import session_options

    options = session_options(2)
    options.enable_profiling = True
    sess = ort.InferenceSession(str(path), sess_options=options, providers=["CPUExecutionProvider"])
    name = sess.get_inputs()[0].name
    for tensor in tensors:
        sess.run(None, {name: tensor})
    profile_file = sess.end_profiling()
    with open(profile_file) as handle:
        trace = json.load(handle)
    os.remove(profile_file)
    runs = [e["dur"] / 1e3 for e in trace if e.get("cat") == "Session" and e.get("name") == "model_run"]
    per_op: dict[str, float] = {}
    nodes: dict[str, set] = {}
    for event in trace:
        if event.get("cat") == "Node" and event["name"].endswith("_kernel_time"):
            op = event.get("args", {}).get("op_name", "?")
            per_op[op] = per_op.get(op, 0.0) + event["dur"]
            nodes.setdefault(op, set()).add(event["name"])
    total = sum(per_op.values()) or 1.0
    ranked = sorted(per_op.items(), key=lambda kv: -kv[1])[:top]
    return statistics.median(runs) if runs else float("nan"), [(op, t / total, len(nodes[op])) for op, t in ranked]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=50, help="frames per round")
    parser.add_argument("--rounds", type=int, default=10, help="interleaved rounds (medians over all)")
    parser.add_argument("--eval", type=int, default=1000, help="held-out frames for mAP50 / ball recall (0: skip)")
    parser.add_argument("--options", action="store_true", help="also time the onnxruntime settings tried")
    parser.add_argument("--pt", default=None, help="an Ultralytics .pt checkpoint to time as well")
    parser.add_argument("--alt", default=None, help="another int8 .onnx to time and score beside the shipped one")
    parser.add_argument("--missions", default="ball_in_view,ball_behind_robot,ball_far")
    parser.add_argument("--dump", default=None, help="also write the frames to this .npz (for bench_yolo_pt.py)")
    parser.add_argument("--profile", action="store_true", help="also print where each precision's forward pass goes")
    ns = parser.parse_args()
    frames = [render_labelled(950_000 + i).rgb for i in range(ns.frames)]
    if ns.dump:
        np.savez_compressed(ns.dump, frames=np.stack(frames))

    fp32, int8 = YoloOnnxDetector(DEFAULT_MODEL), YoloOnnxDetector(INT8_MODEL)
    tensors = [fp32.preprocess(f)[0].copy() for f in frames]
    import cv2

    net = cv2.dnn.readNetFromONNX(str(DEFAULT_MODEL))
    net.setPreferableBackend(cv2.dnn.DNN_BACKEND_OPENCV)

    def opencv_forward(tensor: np.ndarray) -> np.ndarray:
        net.setInput(tensor)
        return net.forward()

    def opencv_detect(frame: np.ndarray):
        tensor, scale, pad = fp32.preprocess(frame)
        xyxy, scores, cls = decode_output(opencv_forward(tensor), 0.25, 0.45, agnostic=fp32.agnostic_nms)
        return unletterbox_boxes(xyxy, scale, pad, frame.shape[:2]), scores, cls

    def forward(sess):
        name = sess.get_inputs()[0].name
        return lambda tensor: sess.run(None, {name: tensor})

    forwards = {"onnxruntime fp32 forward": forward(fp32.session),
                "onnxruntime int8 forward": forward(int8.session),
                "opencv dnn fp32 forward": opencv_forward}
    if ns.options:
        for path, tag in ((DEFAULT_MODEL, "fp32"), (INT8_MODEL, "int8")):
            forwards[f"  {tag} ORT_ENABLE_EXTENDED (no NCHWc layout)"] = forward(session(path, "extended"))
            forwards[f"  {tag} ORT_ENABLE_BASIC"] = forward(session(path, "basic"))
            forwards[f"  {tag} ENABLE_ALL, 1 thread"] = forward(session(path, threads=1))
            forwards[f"  {tag} ENABLE_ALL, ORT_PARALLEL"] = forward(session(path, parallel=True))
            forwards[f"  {tag} spinning intra-op threads"] = forward(
                session(path, **{"session.intra_op.allow_spinning": "1"}))
            forwards[f"  {tag} denormals as zero"] = forward(session(path, **{"session.set_denormal_as_zero": "1"}))
    if ns.alt:
        forwards["onnxruntime alt int8 forward"] = forward(session(ns.alt))
    detects = {"onnxruntime fp32 detect (pre+fwd+post)": fp32.detect,
               "onnxruntime int8 detect (pre+fwd+post)": int8.detect,
               "opencv dnn fp32 detect (pre+fwd+post)": opencv_detect}
    results: dict[str, list[float]] = {k: [] for k in (*forwards, *detects)}
    for fn in (*forwards.values(),):
        fn(tensors[0])  # warm-up
    for _ in range(ns.rounds):
        for name, fn in forwards.items():
            results[name].extend(timed(fn, tensors))
        for name, fn in detects.items():
            results[name].extend(timed(fn, frames))
    ref_fwd = statistics.median(results["opencv dnn fp32 forward"])
    ref_det = statistics.median(results["opencv dnn fp32 detect (pre+fwd+post)"])
    h, w = fp32.input_shape
    print(f"frames: {len(frames)} rendered 320x240 frames (seeds 950000..) x {ns.rounds} interleaved rounds; "
          f"model input {w}x{h}; threads: 2; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    for name in forwards:
        print(describe(name, results[name], ref_fwd))
    for name in detects:
        print(describe(name, results[name], ref_det))
    some = frames[:20]
    agree = sum(len(fp32.detect(f)) == len(opencv_detect(f)[1]) for f in some)
    agree8 = sum(len(fp32.detect(f)) == len(int8.detect(f)) for f in some)
    print(f"detection counts agree: opencv vs fp32 {agree}/{len(some)} frames, int8 vs fp32 {agree8}/{len(some)}")
    if ns.profile:
        for path, tag in ((DEFAULT_MODEL, "fp32"), (INT8_MODEL, "int8")):
            run_ms, ops = op_profile(path, tensors)
            print(f"profile {tag}: {run_ms:.2f} ms median per run under the profiler; node time by op type: "
                  + ", ".join(f"{op} {share:.0%} ({count})" for op, share, count in ops))
    if ns.pt:
        try:  # optional backend (the [train] extra): report, do not fail the benchmark
            from perception.yolo import UltralyticsDetector

            pt = UltralyticsDetector(ns.pt, imgsz=w)
            print(describe("ultralytics .pt detect", timed(pt.detect, frames * ns.rounds)))
        except Exception as error:
            print(f"ultralytics .pt                          unavailable: {error}")
    if ns.eval:
        print()
        print(f"accuracy on {ns.eval} held-out frames (seeds {HELD_OUT_SEEDS[0]}..), both models on the same frames:")
        for name, (map50, recall, balls) in accuracy(ns.eval, ns.alt).items():
            print(f"  {name}: mAP50 {map50:.4f}   ball recall {recall:.4f} ({balls} balls, score >= 0.25)")
    missions = [m for m in ns.missions.split(",") if m]
    if missions:
        print()
        print(f"{'mission':24s} {'detector':10s} {'outcome':9s} {'sim s':>7s} {'wall s':>7s} {'RTF':>6s} "
              f"{'det ms':>7s} {'FPS':>6s}")
    for name in missions:
        for detector in ("yolo", "yolo-int8", "truth"):
            s = run_episode(name, detector=detector).summary
            det = s["latency_ms"].get("detector", {}).get("median", float("nan"))
            print(f"{name:24s} {detector:10s} {s['outcome']:9s} {s['sim_time_s']:7.1f} {s['wall_s']:7.2f} "
                  f"{s['sim_time_s'] / s['wall_s']:6.1f}x {det:7.2f} {s['detector_fps']:6.1f}")


if __name__ == "__main__":
    main()

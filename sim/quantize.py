"""Quantising the detector to int8: onnxruntime static quantisation calibrated on rendered frames.

Why: on a robot's CPU the fp32 YOLO forward pass is most of a tick's cost. Static QDQ
quantisation (int8 weights per output channel, uint8 activations whose ranges are measured
on calibration frames) lets onnxruntime run integer convolution kernels. Calibration frames
come from *training-range* seeds, never from the held-out seeds the accuracy is measured on,
so the reported accuracy is that of frames neither the model nor its calibration ever saw.

The steps are the ones onnxruntime documents: ``quant_pre_process`` (shape inference and
graph optimisation), then ``quantize_static`` with ``QuantFormat.QDQ`` and ``per_channel``.
The detection head's decode (the concatenation of the three scales, the DFL softmax and the
box arithmetic that turns distances into pixel coordinates) stays in float: its outputs are
coordinates up to the input size beside scores in [0, 1], and one 8-bit scale for both would
cost whole pixels of box accuracy for no measurable speed.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path
from typing import Callable, Iterator, Optional, Sequence

import numpy as np

from perception.metrics import evaluate, mean_ap
from perception.yolo import YoloOnnxDetector
from sim.dataset import CLASS_NAMES, SPLIT_SEEDS, render_labelled

#: Calibration seeds: the start of the training range (the held-out seeds start at 900000).
CALIBRATION_FIRST_SEED = SPLIT_SEEDS["train"] + 50_000
#: Held-out seeds of the accuracy check (the same as tests/test_yolo_model.py's).
HELD_OUT_SEEDS = range(900_000, 901_000)


def head_decode_nodes(model) -> list[str]:
    """Names of the Ultralytics head's decode nodes: the head module's own ops and its DFL.

    The head is the module that produces the graph output (``/model.23/`` in YOLO11n); its
    per-scale branches (``cv2.*``, ``cv3.*`` convolutions) are quantised like the rest.

    Args:
        model: an ``onnx.ModelProto``.
    """
    output = model.graph.output[0].name
    producer = next((n for n in model.graph.node if output in n.output), None)
    if producer is None or "/" not in producer.name.strip("/"):
        return []
    prefix = producer.name[:producer.name.rindex("/") + 1]
    names = []
    for node in model.graph.node:
        if node.name.startswith(prefix):
            rest = node.name[len(prefix):]
            if "/" not in rest or rest.startswith("dfl/"):
                names.append(node.name)
    return names


class FrameReader:
    """An onnxruntime ``CalibrationDataReader`` over rendered frames, packed like the detector packs them."""

    def __init__(self, detector: YoloOnnxDetector, frames: Sequence[np.ndarray]) -> None:
        self._inputs: Iterator[dict[str, np.ndarray]] = iter(
            [{detector.input_name: detector.preprocess(f)[0].astype(np.float32, copy=True)} for f in frames])

    def get_next(self) -> Optional[dict[str, np.ndarray]]:
        return next(self._inputs, None)

    def rewind(self) -> None:  # quantize_static reads the frames once; nothing to rewind
        pass


def render_calibration_frames(count: int, first_seed: int = CALIBRATION_FIRST_SEED) -> list[np.ndarray]:
    """``count`` rendered RGB frames from training-range seeds."""
    if first_seed + count > SPLIT_SEEDS["val"]:
        raise ValueError("calibration seeds must stay inside the training range")
    return [render_labelled(first_seed + i).rgb for i in range(count)]


def held_out_metrics(detector: YoloOnnxDetector, frames: Sequence, ball_threshold: float = 0.25) -> dict:
    """mAP50 and ball recall at ``ball_threshold`` on labelled frames (the test protocol)."""
    detections = [detector.detect(f.rgb) for f in frames]
    truths = [[(CLASS_NAMES[c], box) for c, box in f.boxes] for f in frames]
    metrics = evaluate(detections, truths, iou_threshold=0.5)
    operating = [[d for d in dets if d.score >= ball_threshold] for dets in detections]
    ball = evaluate(operating, truths, iou_threshold=0.5)["sports ball"]
    return {"mAP50": round(mean_ap(metrics), 4),
            "per_class_AP50": {k: round(v.ap, 4) for k, v in metrics.items()},
            "ball_recall": round(ball.recall, 4), "ball_precision": round(ball.precision, 4),
            "balls": ball.ground_truth}


#: Quantised graph formats: QDQ pairs that onnxruntime fuses into integer kernels when it loads
#: the model, or the integer operators (``QLinearConv`` ...) written into the file.
QUANT_FORMATS = ("qdq", "qoperator")


def quantize_detector(model: Path, out: Path, calibration_frames: int = 200, eval_frames: int = 1000,
                      progress: Callable[[str], None] = lambda text: None, quant_format: str = "qdq") -> dict:
    """Writes the int8 model and its report (``out`` with ``.report.json``) and returns the report.

    Args:
        model: the fp32 ``.onnx`` (Ultralytics export, class names in its metadata).
        out: the int8 ``.onnx`` to write.
        calibration_frames: rendered frames (training-range seeds) to calibrate on.
        eval_frames: held-out frames on which fp32 and int8 are compared (0: no comparison).
        progress: called with a line of text as the steps go.
        quant_format: one of :data:`QUANT_FORMATS`.
    """
    if quant_format not in QUANT_FORMATS:
        raise ValueError(f"quant_format must be one of {', '.join(QUANT_FORMATS)}, got {quant_format!r}")
    import onnx
    from onnxruntime.quantization import CalibrationMethod, QuantFormat, QuantType, quantize_static
    from onnxruntime.quantization.shape_inference import quant_pre_process

    start = time.perf_counter()
    fp32 = YoloOnnxDetector(model)
    progress(f"rendering {calibration_frames} calibration frames")
    frames = render_calibration_frames(calibration_frames)
    with tempfile.TemporaryDirectory() as tmp:
        pre = Path(tmp) / "pre.onnx"
        quant_pre_process(str(model), str(pre), skip_symbolic_shape=True)
        graph = onnx.load(str(pre))
        # Per-channel DequantizeLinear takes an axis from opset 13 on; the export is opset 12.
        if max(o.version for o in graph.opset_import if o.domain in ("", "ai.onnx")) < 13:
            from onnx import version_converter

            graph = version_converter.convert_version(graph, 13)
            onnx.save(graph, str(pre))
        excluded = head_decode_nodes(graph)
        fmt = {"qdq": QuantFormat.QDQ, "qoperator": QuantFormat.QOperator}[quant_format]
        progress(f"quantising ({fmt.name}, per-channel int8 weights, uint8 activations; {len(excluded)} head "
                 "decode nodes stay float)")
        quantize_static(str(pre), str(out), FrameReader(fp32, frames), quant_format=fmt,
                        per_channel=True, activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8,
                        calibrate_method=CalibrationMethod.MinMax, nodes_to_exclude=excluded)
    # The class names (and the rest of the export's metadata) travel with the model.
    quantised = onnx.load(str(out))
    source = onnx.load(str(model), load_external_data=False)
    present = {p.key for p in quantised.metadata_props}
    for prop in source.metadata_props:
        if prop.key not in present:
            quantised.metadata_props.add(key=prop.key, value=prop.value)
    onnx.save(quantised, str(out))
    report = {
        "model": out.name,
        "source": model.name,
        "method": f"onnxruntime quantize_static: {fmt.name}, per-channel int8 weights, uint8 activations, MinMax "
                  "calibration; the head's decode nodes (final concatenations, DFL, box arithmetic) stay float",
        "calibration": {"frames": calibration_frames,
                        "seeds": [CALIBRATION_FIRST_SEED, CALIBRATION_FIRST_SEED + calibration_frames - 1],
                        "renderer": "sim.dataset.render_labelled (training-range seeds)"},
        "excluded_nodes": len(excluded),
        "size_bytes": out.stat().st_size,
        "onnxruntime": __import__("onnxruntime").__version__,
    }
    if eval_frames:
        progress(f"comparing fp32 and int8 on {eval_frames} held-out frames")
        held = [render_labelled(s) for s in list(HELD_OUT_SEEDS)[:eval_frames]]
        low = dict(conf_threshold=0.001, agnostic_nms=False)  # the mAP protocol (see tests/test_yolo_model.py)
        report["held_out"] = {
            "frames": len(held), "seeds": [HELD_OUT_SEEDS[0], HELD_OUT_SEEDS[0] + len(held) - 1],
            "fp32": held_out_metrics(YoloOnnxDetector(model, **low), held),
            "int8": held_out_metrics(YoloOnnxDetector(out, **low), held),
        }
    report["seconds"] = round(time.perf_counter() - start, 1)
    out.with_suffix(".report.json").write_text(json.dumps(report, indent=2) + "\n")
    return report

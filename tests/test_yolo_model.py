"""The shipped YOLO models (fp32 and int8) on frames rendered from seeds they never saw (not in any split)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from perception.metrics import evaluate, mean_ap
from perception.yolo import DEFAULT_MODEL, INT8_MODEL, YoloOnnxDetector
from sim.dataset import CLASS_NAMES, SPLIT_SEEDS, render_labelled
from tests.conftest import HELD_OUT_SEEDS

assert all(not (start <= seed < start + 100_000) for start in SPLIT_SEEDS.values()
           for seed in (HELD_OUT_SEEDS[0], HELD_OUT_SEEDS[-1]))


@pytest.fixture(scope="module")
def held_out(held_out_detections):
    """The fp32 model's held-out detections and the ground truth (see ``tests/conftest.py``)."""
    return held_out_detections["fp32"], held_out_detections["truths"]


@pytest.fixture(scope="module")
def held_out_int8(held_out_detections):
    return held_out_detections["int8"], held_out_detections["truths"]


def test_model_metadata_names_the_classes():
    detector = YoloOnnxDetector(DEFAULT_MODEL)
    assert detector.class_names == list(CLASS_NAMES)
    report = json.loads(DEFAULT_MODEL.with_suffix(".report.json").read_text())
    assert report["classes"] == list(CLASS_NAMES)


def test_map50_on_held_out_frames(held_out):
    metrics = evaluate(*held_out, iou_threshold=0.5)
    assert set(metrics) == set(CLASS_NAMES)
    assert mean_ap(metrics) >= 0.9, {k: round(v.ap, 3) for k, v in metrics.items()}


def _ball_recall(held_out, threshold: float = 0.25):
    detections, truths = held_out
    operating = [[d for d in dets if d.score >= threshold] for dets in detections]
    return evaluate(operating, truths, iou_threshold=0.5)["sports ball"]


def test_sports_ball_recall_target(held_out):
    ball = _ball_recall(held_out)
    assert ball.ground_truth >= 700
    assert ball.recall >= 0.9, ball


def test_int8_model_keeps_the_fp32_accuracy(held_out, held_out_int8):
    fp32 = mean_ap(evaluate(*held_out, iou_threshold=0.5))
    int8 = mean_ap(evaluate(*held_out_int8, iou_threshold=0.5))
    assert int8 >= fp32 - 0.01, (int8, fp32)
    ball = _ball_recall(held_out_int8)
    assert ball.recall >= 0.9, ball


def test_int8_model_is_int8_and_names_the_classes():
    import onnx

    detector = YoloOnnxDetector(INT8_MODEL)
    assert detector.class_names == list(CLASS_NAMES)
    assert detector.input_shape == YoloOnnxDetector(DEFAULT_MODEL).input_shape
    ops = {n.op_type for n in onnx.load(str(INT8_MODEL)).graph.node}
    assert {"QuantizeLinear", "DequantizeLinear"} <= ops
    report = json.loads(INT8_MODEL.with_suffix(".report.json").read_text())
    assert report["held_out"]["seeds"] == [HELD_OUT_SEEDS[0], HELD_OUT_SEEDS[-1]]
    calibration = report["calibration"]["seeds"]
    assert not (calibration[0] <= HELD_OUT_SEEDS[-1] and HELD_OUT_SEEDS[0] <= calibration[1])


def test_detector_is_deterministic():
    detector = YoloOnnxDetector(DEFAULT_MODEL)
    frame = render_labelled(HELD_OUT_SEEDS[0]).rgb
    assert detector.detect(frame) == detector.detect(frame)


def test_class_filter_and_unknown_class():
    detector = YoloOnnxDetector(DEFAULT_MODEL, classes=["sports ball"])
    frames = [render_labelled(s).rgb for s in HELD_OUT_SEEDS[:10]]
    labels = {d.label for f in frames for d in detector.detect(f)}
    assert labels <= {"sports ball"}
    with pytest.raises(ValueError, match="unknown class"):
        YoloOnnxDetector(DEFAULT_MODEL, classes=["unicorn"])


def test_any_frame_size_maps_back_into_the_frame():
    detector = YoloOnnxDetector(DEFAULT_MODEL, conf_threshold=0.05)
    frame = render_labelled(HELD_OUT_SEEDS[1]).rgb
    import cv2

    big = cv2.resize(frame, (640, 480))
    for det in detector.detect(big):
        assert 0 <= det.box.x1 < det.box.x2 <= 640 and 0 <= det.box.y1 < det.box.y2 <= 480
    with pytest.raises(ValueError, match="uint8"):
        detector.detect(frame.astype(np.float32))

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


#: Box heights (px) the held-out figures are split by: what the detector misses is mostly small.
HEIGHT_BUCKETS = (0.0, 16.0, 32.0, 64.0, float("inf"))


def _bucket(box) -> int:
    height = box.y2 - box.y1
    return next(i for i in range(len(HEIGHT_BUCKETS) - 1) if height < HEIGHT_BUCKETS[i + 1])


def held_out_ball_rates(detections, truths, min_score: float = 0.25) -> tuple[list[float], float]:
    """The fp32 model's ball recall per box-height bucket on the held-out frames, and its false
    ball detections per frame (most land on other objects), at the missions' score threshold."""
    from perception.types import iou

    found, missed, false = [0] * (len(HEIGHT_BUCKETS) - 1), [0] * (len(HEIGHT_BUCKETS) - 1), 0
    for dets, frame_truths in zip(detections, truths):
        balls = [box for label, box in frame_truths if label == "sports ball"]
        used = [False] * len(balls)
        for det in sorted((d for d in dets if d.label == "sports ball" and d.score >= min_score), key=lambda d: -d.score):
            best, j = max(((iou(det.box, box), j) for j, box in enumerate(balls) if not used[j]), default=(0.0, -1))
            if best >= 0.5:  # greedy, highest score first, as perception.metrics matches
                used[j] = True
                found[_bucket(balls[j])] += 1
            else:
                false += 1
        for j, box in enumerate(balls):
            if not used[j]:
                missed[_bucket(box)] += 1
    return [f / (f + m) if f + m else 1.0 for f, m in zip(found, missed)], false / len(truths)


def test_perceive_over_a_sim_bag_scores_what_the_held_out_figures_predict(held_out, tmp_path):
    """``perceive`` over a bag the sim wrote (``run --bag``): its ball precision and recall against
    the bag's truth are the held-out rates of the box sizes the bag holds, within 0.05."""
    from ros2.bag import open_bag
    from ros2.convert import detections_from_message
    from ros2 import messages as msg
    from tests.bagged_run import cli

    bag = tmp_path / "distractors.mcap"
    # The vantage search: its frames span the box sizes the held-out figures are made of (the
    # exploring search's views see the distant balls from where they are alike frame after frame,
    # so frames stop being the independent samples the held-out rates are rates of).
    status, _ = cli(["run", "--scenario", "red_among_distractors", "--detector", "truth", "--quiet", "--json",
                     "--arg", "search=vantage", "--bag", str(bag)])
    assert status == 0
    out = tmp_path / "perceived"
    assert cli(["perceive", str(bag), "--query", "red ball", "--out", str(out)])[0] == 0
    summary = json.loads((out / "summary.json").read_text())
    ball = summary["detector_scores"]["per_class"]["sports ball"]
    opened = open_bag(bag)
    size = (opened.intrinsics.width, opened.intrinsics.height)
    heights = [0] * (len(HEIGHT_BUCKETS) - 1)
    # The mission may end before the bag does: the frames it ran on are the first ones.
    for _, raw in opened.truth[:summary["detector_scores"]["frames"]]:
        for d in detections_from_message(msg.Detection2DArray.deserialize(raw), size).detections:
            if d.label == "sports ball":
                heights[_bucket(d.box)] += 1
    recall_by_height, false_per_frame = held_out_ball_rates(*held_out)
    n, frames = sum(heights), summary["detector_scores"]["frames"]
    assert n == ball["ground_truth"] and n >= 50
    # The prediction: the held-out recall of the sizes this bag holds, and the held-out rate of
    # false ball detections per frame over this bag's frames.
    predicted_recall = sum(h * r for h, r in zip(heights, recall_by_height)) / n
    found = predicted_recall * n
    predicted_precision = found / (found + false_per_frame * frames)
    assert abs(ball["recall"] - predicted_recall) <= 0.05, (ball, predicted_recall, heights, recall_by_height)
    assert abs(ball["precision"] - predicted_precision) <= 0.05, (ball, predicted_precision, false_per_frame, frames)

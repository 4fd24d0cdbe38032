"""The YOLO pipeline's pure parts on hand-made tensors, and every bad model file."""

from __future__ import annotations

import numpy as np
import pytest

from perception.yolo import (ModelError, YoloOnnxDetector, check_image, decode_output, letterbox, nms, parse_names,
                             unletterbox_boxes)


def head(anchors: list[tuple[float, float, float, float, int, float]], nc: int = 3, n: int = 50) -> np.ndarray:
    """A [1, 4+nc, n] head: the given anchors (cx, cy, w, h, class, score), the rest empty."""
    out = np.zeros((1, 4 + nc, n), dtype=np.float32)
    for i, (cx, cy, w, h, cls, score) in enumerate(anchors):
        out[0, :4, i] = (cx, cy, w, h)
        out[0, 4 + cls, i] = score
    return out


def test_known_boxes_in_known_boxes_out():
    out = head([(100, 50, 20, 10, 0, 0.9), (200, 150, 40, 40, 2, 0.6)])
    xyxy, scores, cls = decode_output(out, 0.25, 0.45)
    assert xyxy.tolist() == [[90, 45, 110, 55], [180, 130, 220, 170]]
    assert scores == pytest.approx([0.9, 0.6])
    assert cls.tolist() == [0, 2]


def test_confidence_threshold():
    out = head([(100, 50, 20, 10, 0, 0.2), (200, 150, 40, 40, 1, 0.3)])
    _, scores, cls = decode_output(out, 0.25, 0.45)
    assert cls.tolist() == [1]


def test_nms_suppresses_duplicates_per_class():
    out = head([(100, 100, 40, 40, 0, 0.9), (102, 101, 40, 40, 0, 0.8),  # duplicate of the first
                (101, 100, 40, 40, 1, 0.7),                               # same place, other class: kept
                (300, 100, 40, 40, 0, 0.5)])                              # elsewhere: kept
    xyxy, scores, cls = decode_output(out, 0.25, 0.45)
    assert scores == pytest.approx([0.9, 0.7, 0.5])
    assert cls.tolist() == [0, 1, 0]
    # Class-agnostic: the other class at the same place goes too (one object, one label).
    _, scores, cls = decode_output(out, 0.25, 0.45, agnostic=True)
    assert scores == pytest.approx([0.9, 0.5]) and cls.tolist() == [0, 0]


def test_class_filter():
    out = head([(100, 100, 40, 40, 0, 0.9), (300, 100, 40, 40, 1, 0.8)])
    _, _, cls = decode_output(out, 0.25, 0.45, class_filter=[1])
    assert cls.tolist() == [1]


def test_nms_orders_by_score():
    boxes = np.array([[0, 0, 10, 10], [1, 1, 11, 11], [50, 50, 60, 60]], dtype=float)
    assert nms(boxes, np.array([0.5, 0.9, 0.7]), 0.5).tolist() == [1, 2]


def test_letterbox_non_square_frame():
    image = np.full((240, 320, 3), 7, dtype=np.uint8)
    padded, scale, (left, top) = letterbox(image, (320, 320))
    assert padded.shape == (320, 320, 3)
    assert scale == 1.0 and left == 0.0 and top == 40.0
    assert (padded[:40] == 114).all() and (padded[40:280] == 7).all() and (padded[280:] == 114).all()


def test_letterbox_downscale_and_back():
    image = np.zeros((480, 640, 3), dtype=np.uint8)
    padded, scale, pad = letterbox(image, (256, 320))
    assert padded.shape == (256, 320, 3)
    assert scale == 0.5 and pad == (0.0, 8.0)
    # A box in the original frame goes in and comes back out unchanged.
    original = np.array([[100.0, 200.0, 300.0, 400.0]])
    model_space = original * scale + np.array([pad[0], pad[1], pad[0], pad[1]])
    assert unletterbox_boxes(model_space, scale, pad, (480, 640)) == pytest.approx(original)


def test_unletterbox_clips_to_the_frame():
    out = unletterbox_boxes(np.array([[-10.0, 30.0, 400.0, 300.0]]), 1.0, (0.0, 40.0), (240, 320))
    assert out.tolist() == [[0.0, 0.0, 320.0, 240.0]]


def test_wrong_head_shape():
    with pytest.raises(ModelError, match="detection head"):
        decode_output(np.zeros((1, 1000)), 0.25, 0.45)


def test_parse_names_from_ultralytics_metadata():
    assert parse_names("{0: 'sports ball', 1: 'bottle'}") == ["sports ball", "bottle"]
    assert parse_names("not a dict {") is None


@pytest.mark.parametrize("image, message", [
    (np.zeros((240, 320), dtype=np.uint8), "RGB image"),
    (np.zeros((240, 320, 4), dtype=np.uint8), "RGB image"),
    (np.zeros((240, 320, 3), dtype=np.float32), "uint8"),
    ([[0, 0, 0]], "numpy array"),
])
def test_bad_images(image, message):
    with pytest.raises(ValueError, match=message):
        check_image(image)


# --------------------------------------------------------------------------- bad model files

def test_missing_model_file(tmp_path):
    with pytest.raises(ModelError, match="model file not found"):
        YoloOnnxDetector(tmp_path / "absent.onnx")


def test_file_that_is_not_a_model(tmp_path):
    path = tmp_path / "garbage.onnx"
    path.write_bytes(b"this is not a protobuf" * 10)
    with pytest.raises(ModelError, match="not a loadable ONNX model"):
        YoloOnnxDetector(path)


def test_truncated_model(tmp_path):
    from perception.yolo import DEFAULT_MODEL

    path = tmp_path / "truncated.onnx"
    path.write_bytes(DEFAULT_MODEL.read_bytes()[:5000])
    with pytest.raises(ModelError, match="not a loadable ONNX model"):
        YoloOnnxDetector(path)


def _tiny_onnx(path, output_shape, names=None):
    """A real ONNX graph (built with onnx's helpers) whose output is not a YOLO head."""
    onnx = pytest.importorskip("onnx")
    from onnx import TensorProto, helper

    x = helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, 32, 32])
    y = helper.make_tensor_value_info("out", TensorProto.FLOAT, output_shape)
    shape = helper.make_tensor("shape", TensorProto.INT64, [len(output_shape)], output_shape)
    node = helper.make_node("Reshape", ["images", "shape"], ["out"])
    graph = helper.make_graph([node], "tiny", [x], [y], initializer=[shape])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    if names is not None:
        entry = model.metadata_props.add()
        entry.key, entry.value = "names", names
    onnx.save(model, str(path))


def test_model_whose_output_is_not_a_detection_head(tmp_path):
    path = tmp_path / "classifier.onnx"
    _tiny_onnx(path, [1, 3072], names="{0: 'a'}")
    with pytest.raises(ModelError, match="not a YOLO detection head"):
        YoloOnnxDetector(path)


def test_model_without_names(tmp_path):
    path = tmp_path / "nameless.onnx"
    _tiny_onnx(path, [1, 6, 512])
    with pytest.raises(ModelError, match="no class names"):
        YoloOnnxDetector(path)


def test_names_count_must_match_head(tmp_path):
    path = tmp_path / "mismatch.onnx"
    _tiny_onnx(path, [1, 6, 512], names="{0: 'a', 1: 'b', 2: 'c'}")
    with pytest.raises(ModelError, match="2 classes but 3 names"):
        YoloOnnxDetector(path)

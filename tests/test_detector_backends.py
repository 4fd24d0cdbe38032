"""The detector's forward-pass backends: each sees what fp32 onnxruntime sees, loaded models are
reused within a process (bit for bit) but never a rewritten file, and a runtime that is not
installed is refused in one sentence naming its extra."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from perception import yolo_backends
from perception.detector_choice import frame_agrees
from perception.yolo import DEFAULT_MODEL, INT8_MODEL, NAMED_DETECTORS, YoloOnnxDetector, named_detector
from perception.yolo_backends import BackendUnavailableError, ModelError
from sim.detector_choice import build_candidates, held_out_frames
from sim.episode import check_detector, make_detector


def _installed(backend: str) -> bool:
    try:
        yolo_backends.check_backend(backend)
    except ModelError:
        return False
    return True


@pytest.fixture(scope="module")
def frames():
    return [f.rgb for f in held_out_frames(6)]


@pytest.fixture(scope="module")
def reference(frames):
    fp32 = named_detector("yolo")
    return [fp32.detect(f) for f in frames]


@pytest.mark.parametrize("kind", list(NAMED_DETECTORS))
def test_every_installed_backend_sees_what_fp32_sees(kind, frames, reference):
    backend, model = NAMED_DETECTORS[kind]
    if not _installed(backend):
        pytest.skip(f"{backend} is not installed")
    detector = named_detector(kind)
    precision = "int8" if model == INT8_MODEL else "fp32"
    assert detector.backend_name == f"{backend}-{precision}"
    found = [detector.detect(f) for f in frames]
    assert sum(map(len, reference)) > 0
    assert all(frame_agrees(c, r, detector.conf_threshold) for c, r in zip(found, reference)), kind


def test_a_second_detector_of_the_same_model_loads_nothing_and_computes_the_same_bits(frames):
    yolo_backends.clear_cache()
    before = dict(yolo_backends.loads)
    first = YoloOnnxDetector(DEFAULT_MODEL)
    assert yolo_backends.loads["onnxruntime"] == before["onnxruntime"] + 1
    second = YoloOnnxDetector(DEFAULT_MODEL)
    assert yolo_backends.loads["onnxruntime"] == before["onnxruntime"] + 1  # served from the cache
    assert second.session is first.session
    assert second._tensor is not first._tensor  # the input buffer is the detector's own
    reused_out = [second.forward(second.preprocess(f)[0]).copy() for f in frames]
    reused_det = [second.detect(f) for f in frames]
    yolo_backends.clear_cache()
    fresh = YoloOnnxDetector(DEFAULT_MODEL)
    assert fresh.session is not first.session
    fresh_out = [fresh.forward(fresh.preprocess(f)[0]).copy() for f in frames]
    assert all(np.array_equal(a, b) for a, b in zip(reused_out, fresh_out))
    assert [fresh.detect(f) for f in frames] == reused_det


def test_a_rewritten_model_file_is_loaded_afresh_and_a_corrupt_one_refused(tmp_path):
    path = tmp_path / "model.onnx"
    path.write_bytes(DEFAULT_MODEL.read_bytes())
    assert YoloOnnxDetector(path).backend_name == "onnxruntime-fp32"
    path.write_bytes(INT8_MODEL.read_bytes())
    assert YoloOnnxDetector(path).backend_name == "onnxruntime-int8"
    path.write_bytes(DEFAULT_MODEL.read_bytes()[:5000])
    with pytest.raises(ModelError, match="not a loadable ONNX model"):
        YoloOnnxDetector(path)
    with pytest.raises(ModelError, match="not a loadable ONNX model"):  # and not cached by the failure
        YoloOnnxDetector(path)


def test_threads_reach_the_backend():
    detector = make_detector("yolo", None, 0, threads=1)  # type: ignore[arg-type]
    assert detector.threads == 1
    assert detector.session.get_session_options().intra_op_num_threads == 1
    assert make_detector("yolo", None, 0).threads == 2  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="threads"):
        YoloOnnxDetector(DEFAULT_MODEL, threads=0)


def test_opencv_puts_the_process_thread_count_back(frames):
    import cv2

    before = cv2.getNumThreads()
    detector = YoloOnnxDetector(DEFAULT_MODEL, backend="opencv", threads=1)
    detector.detect(frames[0])
    assert cv2.getNumThreads() == before


def test_openvino_absent_is_one_sentence_and_a_skipped_candidate(monkeypatch):
    monkeypatch.setitem(sys.modules, "openvino", None)  # what an environment without the extra gives
    with pytest.raises(BackendUnavailableError, match=r"pip install 'treehound\[openvino\]'"):
        named_detector("yolo-openvino")
    with pytest.raises(ValueError, match="openvino"):
        check_detector("yolo-openvino-int8")
    built, skipped = build_candidates(2, ("yolo", "yolo-openvino"))
    assert list(built) == ["yolo"]
    assert "treehound[openvino]" in skipped["yolo-openvino"]
    assert yolo_backends.backend_versions()["openvino"] is None


def test_unknown_backend_and_detector_names_are_refused():
    with pytest.raises(ValueError, match="unknown detector backend"):
        YoloOnnxDetector(DEFAULT_MODEL, backend="tensorrt")
    with pytest.raises(ValueError, match="unknown detector"):
        check_detector("yolo-tensorrt")
    for kind in ("yolo", "yolo-int8", "yolo-opencv", "yolo-auto", "truth"):
        check_detector(kind)

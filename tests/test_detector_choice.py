"""yolo-auto: the fastest backend that agrees with fp32 wins, one that does not is refused, and
the choice is measured once per machine (cached, a corrupt cache measured again)."""

from __future__ import annotations

import dataclasses
import json
import time

import numpy as np
import pytest

from perception.detector_choice import (MAX_MAP_DROP, REFERENCE, Choice, cache_path, choose, frame_agrees, measure,
                                        read_cached)
from perception.types import Box, Detection
from perception.yolo import DEFAULT_MODEL, YoloOnnxDetector, named_detector
from sim import detector_choice
from sim.dataset import CLASS_NAMES
from sim.episode import make_detector


@pytest.fixture(autouse=True)
def cache_in_tmp(tmp_path, monkeypatch):
    monkeypatch.setenv("TREEHOUND_CACHE_DIR", str(tmp_path / "cache"))


@pytest.fixture(scope="module")
def labelled():
    frames = detector_choice.held_out_frames(8)
    return [f.rgb for f in frames], [[(CLASS_NAMES[c], box) for c, box in f.boxes] for f in frames]


def broken_quantisation(out, bits: int = 5):
    """The fp32 model with every convolution's weights rounded to ``bits`` bits, one scale per
    tensor: a naive weight quantisation, close to the model (mAP50 about 0.9 here) but not close enough."""
    onnx = pytest.importorskip("onnx")
    from onnx import numpy_helper

    model = onnx.load(str(DEFAULT_MODEL))
    weights = {n.input[1] for n in model.graph.node if n.op_type == "Conv"}
    levels = 2 ** (bits - 1) - 1
    for init in model.graph.initializer:
        if init.name in weights:
            w = numpy_helper.to_array(init)
            scale = np.abs(w).max() / levels
            rounded = (np.round(w / scale).clip(-levels, levels) * scale).astype(w.dtype)
            init.CopyFrom(numpy_helper.from_array(rounded, init.name))
    onnx.save(model, str(out))
    return out


@pytest.fixture(scope="module")
def measured(labelled, tmp_path_factory):
    broken = broken_quantisation(tmp_path_factory.mktemp("broken") / "broken.onnx")
    candidates = {"yolo": named_detector("yolo"), "yolo-int8": named_detector("yolo-int8"),
                  "broken": YoloOnnxDetector(broken)}
    return measure(candidates, *labelled, rounds=1, clock=time.perf_counter, threads=2)


def _det(label, x, score):
    return Detection(box=Box(x, 10.0, x + 20.0, 30.0), label=label, score=score, source="yolo")


def test_frame_agreement_rule():
    ref = [_det("cup", 0.0, 0.9), _det("bottle", 100.0, 0.3)]
    assert frame_agrees([_det("cup", 1.0, 0.8)], ref, 0.25)  # the borderline bottle may go
    assert not frame_agrees([_det("bottle", 1.0, 0.8)], ref, 0.25)  # the clear cup may not, nor change class
    assert not frame_agrees([_det("cup", 1.0, 0.8), _det("cup", 200.0, 0.7)], ref, 0.25)  # nor a clear extra
    assert not frame_agrees([_det("cup", 15.0, 0.9)], ref, 0.25)  # IoU below 0.5


def test_a_disagreeing_model_is_refused_and_the_fastest_agreeing_one_wins(measured):
    by_kind = {m.kind: m for m in measured.measurements}
    assert by_kind[REFERENCE].agrees and by_kind["yolo-int8"].agrees
    broken = by_kind["broken"]
    assert not broken.agrees and broken.reason
    assert broken.map50 < by_kind[REFERENCE].map50 - MAX_MAP_DROP or broken.agreement < 0.95
    # Whatever the timings, the broken model never wins; the fastest of the others does.
    timed = {"broken": 1.0, "yolo-int8": 5.0, REFERENCE: 9.0}
    table = [dataclasses.replace(m, median_ms=timed[m.kind]) for m in measured.measurements]
    assert choose(table).kind == "yolo-int8"
    timed = {"broken": 1.0, "yolo-int8": 9.5, REFERENCE: 9.0}
    assert choose([dataclasses.replace(m, median_ms=timed[m.kind]) for m in table]).kind == REFERENCE
    assert measured.kind != "broken"


def test_yolo_auto_resolves_caches_and_reuses_the_cache(capsys, monkeypatch):
    monkeypatch.setattr(detector_choice, "_announced", False)
    before = detector_choice.measurements
    choice = detector_choice.resolve_auto(2, frames=6, rounds=1)
    assert detector_choice.measurements == before + 1
    assert capsys.readouterr().err.count("choosing the detector backend") == 1
    chosen = next(m for m in choice.measurements if m.kind == choice.kind)
    assert chosen.agrees and chosen.backend_name == choice.backend_name
    path = cache_path(choice.key)
    written = path.read_text()
    assert read_cached(choice.key) == choice
    again = detector_choice.resolve_auto(2, frames=6, rounds=1)
    detector = make_detector("yolo-auto", None, 0)  # type: ignore[arg-type]
    assert detector_choice.measurements == before + 1  # no second measurement
    assert path.read_text() == written and again == choice
    assert detector.choice == choice and detector.backend_name == choice.backend_name
    assert detector.threads == 2


def test_a_corrupt_cache_is_measured_again_and_rewritten(capsys):
    key = detector_choice.current_key(1)
    path = cache_path(key)
    path.parent.mkdir(parents=True, exist_ok=True)
    for garbage in ("{not json", json.dumps({"kind": "yolo"}), "\xff"):
        path.write_text(garbage)
        before = detector_choice.measurements
        choice = detector_choice.resolve_auto(1, frames=4, rounds=1)
        assert detector_choice.measurements == before + 1
        assert Choice.from_dict(json.loads(path.read_text())) == choice
    capsys.readouterr()


def test_bench_detector_prints_the_measurement_and_refuses_bad_options(capsys):
    from treehound.cli import main

    assert main(["bench-detector", "--frames", "3", "--rounds", "1", "--json"]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert report["kind"] in {m["kind"] for m in report["measurements"]}
    assert json.loads(open(report["cache"]).read())["kind"] == report["kind"]
    for bad in (["--frames", "0"], ["--rounds", "0"], ["--threads", "0"], ["--frames", "1001"]):
        assert main(["bench-detector", *bad]) == 2
        err = capsys.readouterr().err
        assert err.startswith("treehound: error: ") and err.count("\n") == 1
    with pytest.raises(SystemExit) as exit_info:
        main(["bench-detector", "--frames", "many"])
    assert exit_info.value.code == 2

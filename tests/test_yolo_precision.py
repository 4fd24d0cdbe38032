"""The ONNX detector with models of other precisions and class lists, and detector errors in a run.

fp16 and "wrong classes" models are made here from the shipped model with the ``onnx``
package, so nothing but the shipped files is needed.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import onnx
from onnx import TensorProto, helper

from perception.yolo import DEFAULT_MODEL, YoloOnnxDetector
from sim.dataset import render_labelled
from sim.episode import run_episode

SEEDS = range(900_000, 900_008)


def corners(box) -> tuple[float, float, float, float]:
    return (box.x1, box.y1, box.x2, box.y2)


def fp16_model(path: Path) -> Path:
    """The shipped model behind a float16 input and a float16 output (Cast nodes at both ends)."""
    model = onnx.load(str(DEFAULT_MODEL))
    graph = model.graph
    (image,), (head,) = graph.input, graph.output
    shape = [d.dim_value for d in image.type.tensor_type.shape.dim]
    out_shape = [d.dim_value for d in head.type.tensor_type.shape.dim]
    graph.node.insert(0, helper.make_node("Cast", [image.name + "_fp16"], [image.name], to=TensorProto.FLOAT,
                                          name="input_to_fp32"))
    graph.node.append(helper.make_node("Cast", [head.name], [head.name + "_fp16"], to=TensorProto.FLOAT16,
                                       name="output_to_fp16"))
    del graph.input[:]
    del graph.output[:]
    graph.input.append(helper.make_tensor_value_info(image.name + "_fp16", TensorProto.FLOAT16, shape))
    graph.output.append(helper.make_tensor_value_info(head.name + "_fp16", TensorProto.FLOAT16, out_shape))
    onnx.save(model, str(path))
    return path


def renamed_model(path: Path, names: list[str]) -> Path:
    """The shipped model whose metadata names other classes."""
    model = onnx.load(str(DEFAULT_MODEL))
    for prop in model.metadata_props:
        if prop.key == "names":
            prop.value = repr(dict(enumerate(names)))
    onnx.save(model, str(path))
    return path


def test_fp16_model_finds_the_same_boxes(tmp_path):
    fp32 = YoloOnnxDetector(DEFAULT_MODEL)
    fp16 = YoloOnnxDetector(fp16_model(tmp_path / "fp16.onnx"))
    assert fp16.input_dtype == np.float16 and fp32.input_dtype == np.float32
    found = 0
    for seed in SEEDS:
        frame = render_labelled(seed).rgb
        want, got = fp32.detect(frame), fp16.detect(frame)
        # fp16 rounding may move a score across the threshold; every confident box must be there.
        for det in (d for d in want if d.score >= 0.4):
            match = [g for g in got if g.label == det.label
                     and max(abs(a - b) for a, b in zip(corners(g.box), corners(det.box))) <= 2.0]
            assert match, (seed, det, got)
            found += 1
    assert found >= 5  # the frames do hold objects


def test_model_without_the_missions_class_is_refused(tmp_path):
    model = renamed_model(tmp_path / "animals.onnx", ["cat", "dog", "horse", "sheep"])
    assert YoloOnnxDetector(model).class_names == ["cat", "dog", "horse", "sheep"]
    proc = subprocess.run([sys.executable, "-m", "treehound", "run", "--scenario", "ball_in_view", "--detector", str(model),
                           "--quiet", "--json"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "no class 'sports ball'" in lines[0] and "cat, dog" in lines[0], proc.stderr
    assert proc.stdout.strip() == ""  # the mission never ran


def test_detector_failing_every_frame_ends_the_run_with_an_error():
    proc = subprocess.run([sys.executable, "-m", "treehound", "run", "tests.detector_trees:always_raising",
                           "--scenario", "ball_in_view", "--quiet", "--json"], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "raised on 5 frames in a row" in lines[0] and "sensor unplugged" in lines[0]


def test_detector_errors_are_counted_in_the_summary():
    episode = run_episode("ball_in_view", tree="tests.detector_trees:sometimes_raising", detector="truth")
    summary = episode.summary
    assert summary["outcome"] != "error" and summary["error"] is None
    assert summary["detector_errors"] == summary["ticks"] // 2
    assert summary["detector_error"] == "RuntimeError: sensor unplugged"
    json.dumps(summary)

"""The treehound command line: JSON summary, listing, and one-line errors with exit status 2."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest


def treehound(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "treehound", *args], capture_output=True, text=True, timeout=300)


def test_run_json_summary():
    proc = treehound("run", "--scenario", "ball_in_view", "--quiet", "--json")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    for key in ("outcome", "sim_time_s", "ticks", "final_distance_m", "final_bearing_deg", "detector_calls",
                "trace_sha256"):
        assert key in summary
    assert summary["outcome"] == "success"
    assert summary["detector_calls"] > 0
    # The default detector is chosen by measurement here, and the summary says which it ran.
    assert summary["detector"] == "yolo-auto"
    assert summary["detector_resolved"] in ("yolo", "yolo-int8", "yolo-openvino", "yolo-openvino-int8", "yolo-opencv")
    assert summary["detector_backend"].split("-")[0] in ("onnxruntime", "openvino", "opencv")


def test_run_prints_the_tree():
    proc = treehound("run", "--scenario", "ball_in_view", "--detector", "truth")
    assert proc.returncode == 0, proc.stderr
    assert "phase: Search" in proc.stdout and "phase: Approach" in proc.stdout
    assert "ServoToTarget" in proc.stdout and "/target_track" in proc.stdout
    assert "SUCCESS in ball_in_view" in proc.stdout


def test_scenarios_lists_names():
    proc = treehound("scenarios")
    assert proc.returncode == 0
    assert "ball_behind_obstacle" in proc.stdout


@pytest.mark.parametrize("args, message", [
    (["run", "--scenario", "atlantis"], "unknown scenario 'atlantis'"),
    (["run", "no.such.module:tree"], "no module named 'no.such.module'"),
    (["run", "--arg", "budget_s=-3"], "budget_s must be in [1, 86400] s, got -3"),
    (["run", "--arg", "colour=red"], "has no parameter 'colour'"),
    (["run", "--detector", "sonar"], "unknown detector 'sonar'"),
    (["run", "--detector", "/nowhere/model.onnx"], "model file not found"),
    (["run", "--query", "red ball", "--pattern", "telepathy"], "unknown pattern 'telepathy'"),
    (["run", "--vlm", "openai", "--query", "red ball"], "no VLM URL"),
    (["run", "--vlm-url", "http://127.0.0.1:1/v1"], "need --vlm openai"),
])
def test_bad_input_is_one_clear_line(args, message):
    proc = treehound(*args)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], proc.stderr


def test_vlm_mission_summary_has_vlm_fields():
    proc = treehound("run", "--scenario", "red_among_distractors", "--detector", "truth", "--quiet", "--json")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary["pattern"] == "sequential" and summary["outcome"] == "success"
    # The counts are the client's own, not a constant: the same episode run in-process agrees.
    from sim.episode import run_episode

    stats = run_episode("red_among_distractors", detector="truth").vlm.stats
    assert summary["vlm_calls"] == stats.calls >= 2
    assert summary["vlm_rejections"] == stats.rejections and isinstance(summary["vlm_rejections"], int)


def test_vlm_server_down_stops_safely():
    import socket

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    proc = treehound("run", "--scenario", "red_among_distractors", "--detector", "truth", "--vlm", "openai",
                     "--vlm-url", f"http://127.0.0.1:{port}/v1", "--vlm-model", "gpt-4o", "--arg", "budget_s=40",
                     "--quiet", "--json")
    # A server that refuses every request is down: the run ends with that reason (tests/test_vlm_errors.py).
    assert proc.returncode == 2, proc.stderr
    assert "the VLM failed on 5 requests in a row" in proc.stderr and "Connection refused" in proc.stderr
    assert "SUCCESS" not in proc.stdout


def test_malformed_scenario_file_names_the_field(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("name: bad\nobjects:\n  - {name: b, class: sports ball, x: 1, y: nope}\n")
    proc = treehound("run", "--scenario", str(path))
    assert proc.returncode == 2
    assert "objects[0].y" in proc.stderr


def test_train_detector_without_the_extra_says_how_to_get_it(tmp_path):
    import importlib.util

    if importlib.util.find_spec("ultralytics") is not None:
        pytest.skip("Ultralytics is installed here; this checks the message shown without it")
    data = tmp_path / "data.yaml"
    data.write_text("path: .\ntrain: images/train\nval: images/val\nnames: {0: ball}\n")
    proc = treehound("train-detector", "--data", str(data))
    assert proc.returncode != 0
    assert "[train] extra" in proc.stderr and "AGPL-3.0" in proc.stderr


def test_make_dataset_writes_a_small_dataset(tmp_path):
    proc = treehound("make-dataset", str(tmp_path / "ds"), "--train", "2", "--val", "1", "--test", "1")
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "ds" / "data.yaml").is_file()
    assert len(list((tmp_path / "ds" / "images" / "train").glob("*.png"))) == 2


@pytest.mark.parametrize("flag", ["--train", "--far-balls"])
def test_make_dataset_refuses_a_negative_count(tmp_path, flag):
    proc = treehound("make-dataset", str(tmp_path / "ds"), flag, "-1")
    assert proc.returncode == 2
    assert f"{flag} must be >= 0" in proc.stderr
    assert not (tmp_path / "ds").exists()


def test_memory_run_remembers_then_recalls(tmp_path):
    path = tmp_path / "memory.db"
    first = treehound("run", "--scenario", "red_among_distractors", "--detector", "truth", "--memory", str(path),
                      "--quiet", "--json")
    assert first.returncode == 0, first.stderr
    summary = json.loads(first.stdout.strip().splitlines()[-1])
    assert summary["outcome"] == "success" and len(summary["memory_remembered"]) == 1
    second = treehound("run", "--scenario", "red_among_distractors_revisit", "--detector", "truth",
                       "--memory", str(path))
    assert second.returncode == 0, second.stderr
    assert "memory: recalled 'red ball'" in second.stdout and "GoToPoint" in second.stdout


@pytest.mark.parametrize("content", [b"not a database at all", b"SQLite format 3\x00" + b"\x00" * 84 + b"junk"])
def test_bad_memory_file_is_a_one_line_error_and_is_left_alone(tmp_path, content):
    path = tmp_path / "memory.db"
    path.write_bytes(content)
    proc = treehound("run", "--scenario", "red_among_distractors", "--memory", str(path), "--quiet")
    assert proc.returncode == 2
    assert proc.stderr.startswith("treehound: error:") and str(path) in proc.stderr
    assert "Traceback" not in proc.stderr
    assert path.read_bytes() == content


def test_memory_without_a_query_is_refused(tmp_path):
    proc = treehound("run", "--scenario", "ball_in_view", "--memory", str(tmp_path / "m.db"), "--quiet")
    assert proc.returncode == 2 and "needs a query" in proc.stderr
    assert not (tmp_path / "m.db").exists()


def test_save_and_record_a_successful_mission_in_the_default_world(tmp_path):
    """The README's ``run --save out/``: both pictures written, the path drawn from the trace,
    and a recording taken at the same time keeps the run's summary."""
    import cv2
    import numpy as np

    from treehound.recording.reader import Recording

    out, record = tmp_path / "out", tmp_path / "run.mcap"
    proc = treehound("run", "--save", str(out), "--record", str(record), "--quiet", "--json")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary["outcome"] == "success"
    assert sorted(summary["pictures"]) == sorted([str(out / "path.png"), str(out / "last_frame.png")])
    path = cv2.imread(str(out / "path.png"))
    frame = cv2.imread(str(out / "last_frame.png"))
    assert path is not None and frame is not None and frame.shape[:2] == (240, 320)
    # The path is drawn in (200, 60, 30) BGR, segment by segment from the trace's poses.
    assert np.count_nonzero(np.all(path == (200, 60, 30), axis=2)) > 50
    stored = Recording.open(record).first("/summary")
    assert stored is not None and stored.data["outcome"] == "success"

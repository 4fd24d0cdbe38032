"""A recorded run read back with the ``mcap`` reader: channels, schemas, counts, stamps, the tree.

One short run is recorded once (``tests/recorded_run.py``) and every test reads that file.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader

from tests.recorded_run import cli, recorded_run
from treehound.recording import topics
from treehound.recording.command import episode_filename
from treehound.recording.reader import Recording, trace_from
from treehound.recording.replay import recorded_trace_sha256

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def run():
    return recorded_run()


@pytest.fixture(scope="module")
def recording(run):
    return Recording.open(run.path)


def test_recording_changes_nothing_in_the_run(run):
    for key in ("trace_sha256", "outcome", "ticks", "frames_rendered", "detector_calls", "vlm_calls"):
        assert run.summary[key] == run.plain_summary[key], key


def test_channels_have_their_schemas(run):
    with run.path.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None, "a finished recording has a summary section"
    found = {ch.topic: (summary.schemas[ch.schema_id].name, summary.schemas[ch.schema_id].encoding,
                        ch.message_encoding) for ch in summary.channels.values()}
    assert set(found) == set(topics.SCHEMAS) - {topics.LLM}  # a channel appears with its first message
    for topic, (name, encoding, message_encoding) in found.items():
        assert name == topics.SCHEMAS[topic], topic
        if name.startswith("foxglove."):
            assert (encoding, message_encoding) == ("protobuf", "protobuf"), topic
        else:
            assert (encoding, message_encoding) == ("jsonschema", "json"), topic


def test_message_counts_match_ticks_and_frames(run, recording):
    ticks = run.summary["ticks"]
    for topic in (topics.TREE, topics.CMD_VEL, topics.MUX, topics.TF):
        assert len(recording.topic(topic)) == ticks, topic
    # The ground-truth detector renders one frame per detection; each is on the camera channel.
    frames = run.summary["detector_calls"]
    assert frames > 0
    for topic in (topics.CAMERA, topics.CAMERA_INFO, topics.ANNOTATIONS):
        assert len(recording.topic(topic)) == frames, topic
    assert len(recording.topic(topics.TREE_STRUCTURE)) == 1
    assert len(recording.topic(topics.SUMMARY)) == 1
    assert len(recording.topic(topics.SCENE)) == 2  # the world at the start and at the end
    requests = [r for r in recording.topic(topics.VLM) if r.data["event"] == "request"]
    answers = [r for r in recording.topic(topics.VLM) if r.data["event"] == "answer"]
    assert len(requests) == run.summary["vlm_calls"] > 0
    assert {r.data["id"] for r in answers} <= {r.data["id"] for r in requests}
    assert all("text" in r.data["verdict"] and "accepted" in r.data["verdict"] for r in answers)


def test_stamps_are_robot_time_and_increase(run, recording):
    ticks = recording.topic(topics.TREE)
    assert [r.data["tick"] for r in ticks] == list(range(1, len(ticks) + 1))
    for record in ticks:  # 10 Hz of sim time, from a clock that starts at 0
        assert record.log_time == topics.to_ns(record.data["tick"] / 10.0)
    for topic, records in recording.messages.items():
        stamps = [r.log_time for r in records]
        assert stamps == sorted(stamps), topic
    assert len({r.log_time for r in ticks}) == len(ticks)
    # The summary comes after the runner let the robot settle (0.5 s of robot time).
    assert recording.topic(topics.SUMMARY)[0].t == pytest.approx(run.summary["sim_time_s"] + 0.5)
    camera = recording.topic(topics.CAMERA)[0].data
    assert camera.format == "jpeg" and camera.data[:2] == b"\xff\xd8"
    assert topics.to_ns(camera.timestamp.seconds + camera.timestamp.nanos / 1e9) == recording.topic(topics.CAMERA)[0].log_time


def test_tree_channel_replays_the_trace(run, recording):
    trace = trace_from(recording)
    assert recorded_trace_sha256(recording) == run.summary["trace_sha256"]  # the run's trace, line for line
    assert len(trace) == run.summary["ticks"] + 1
    for line, record in zip(trace[1:], recording.topic(topics.TREE)):
        assert line.split()[2] == record.data["statuses"]
        assert len(record.data["feedback"]) == len(record.data["statuses"])


def test_detections_and_vlm_answers_become_annotations(recording):
    sources = set()
    for record in recording.topic(topics.ANNOTATIONS):
        for points in record.data.points:
            meta = {kv.key: kv.value for kv in points.metadata}
            assert set(meta) == {"label", "score", "source"}
            assert 0.0 <= float(meta["score"]) <= 1.0
            sources.add(meta["source"])
    assert sources == {"truth", "vlm"}


def test_world_scene_holds_walls_crates_and_objects(recording):
    entities = recording.topic(topics.SCENE)[0].data.entities
    names = {e.id.split(":")[0] for e in entities}
    assert {"wall", "obj", "robot"} <= names


def test_replay_prints_what_run_printed(run):
    printed = run.printed.splitlines()
    tree_view = "\n".join(printed[:next(i for i, line in enumerate(printed) if line.startswith("=== "))])
    status, replayed = cli(["replay", str(run.path)])
    assert status == 0
    assert replayed.rstrip("\n") == tree_view


def test_replay_at_a_time_matches_that_tick(run):
    blocks = ["--- tick" + b for b in run.printed.split("--- tick")[1:]]
    block = blocks[len(blocks) // 2].split("\n=== ")[0].rstrip("\n")
    tick = int(block.split()[2])
    status, replayed = cli(["replay", str(run.path), "--at", f"{tick / 10.0:.3f}"])
    assert status == 0
    assert replayed.rstrip("\n") == block


def test_replay_every_n_ticks_and_summary(run):
    status, replayed = cli(["replay", str(run.path), "--every", "50"])
    assert status == 0
    assert [line.split()[2] for line in replayed.splitlines() if line.startswith("--- tick")] == \
        [str(t) for t in range(50, run.summary["ticks"] + 1, 50)]
    status, text = cli(["replay", str(run.path), "--summary"])
    assert status == 0
    assert json.loads(text) == run.summary


def test_a_killed_run_is_readable_up_to_its_last_chunk(tmp_path):
    path = tmp_path / "killed.mcap"
    script = ("import os, signal, sys\n"
              "from sim.episode import run_episode\n"
              "from treehound.recording.recorder import Recorder\n"
              "def on_tick(tick, root):\n"
              "    if tick == 50:\n"
              "        os.kill(os.getpid(), signal.SIGKILL)\n"
              "run_episode('ball_behind_robot', detector='truth', recorder=Recorder(sys.argv[1]), on_tick=on_tick)\n")
    done = subprocess.run([sys.executable, "-c", script, str(path)], cwd=ROOT, capture_output=True,
                          env={**os.environ, "MUJOCO_GL": "egl"}, timeout=300)
    assert done.returncode == -signal.SIGKILL, done.stderr.decode()[-500:]
    recording = Recording.open(path)
    assert recording.truncated  # no summary section: the reader says where it stopped
    ticks = [r.data["tick"] for r in recording.topic(topics.TREE)]
    # Chunks end every 2 s of robot time: ticks 1..40 were written before the kill at tick 50.
    assert ticks == list(range(1, len(ticks) + 1)) and 20 <= len(ticks) < 50
    assert len(recording.topic(topics.CAMERA)) >= 20
    assert not recording.topic(topics.SUMMARY)
    status, text = cli(["replay", str(path), "--every", "10"])
    assert status == 0 and "--- tick 20 " in text


def test_ask_records_the_llm_request_raw_answer_and_verdict(tmp_path):
    path = tmp_path / "ask.mcap"
    status, _ = cli(["ask", "Follow the ghost in the room.", "--quiet", "--record", str(path)])
    assert status == 0
    recording = Recording.open(path)
    assert recording.schemas[topics.LLM] == topics.SCHEMAS[topics.LLM]
    (record,) = recording.topic(topics.LLM)
    assert record.data["sentence"] == "Follow the ghost in the room."
    assert record.data["verdict"]["accepted"] is False  # a ghost is not in the whitelist's enum
    (exchange,) = record.data["exchanges"]
    assert "tools" in exchange["request"] and "ghost" in exchange["raw_answer"]
    assert any("LLM verdict" in r.data.message for r in recording.topic(topics.LOG))


@pytest.mark.parametrize("args, message", [
    (["replay", "/nonexistent/run.mcap"], "recording not found"),
    (["movie", "/nonexistent/run.mcap"], "recording not found"),
    (["run", "--scenario", "ball_in_view", "--record", "/nonexistent/folder/run.mcap"], "does not exist"),
    (["ask", "--table", "--record", "x.mcap"], "--record records one run"),
])
def test_bad_input_is_one_line(args, message, capsys):
    from treehound.cli import main

    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


def test_a_file_that_is_not_mcap_is_refused(tmp_path, capsys):
    from treehound.cli import main

    bogus = tmp_path / "bogus.mcap"
    bogus.write_text("not a recording")
    assert main(["replay", str(bogus)]) == 2
    assert "not a readable MCAP recording" in capsys.readouterr().err


def test_episode_keys_become_safe_file_names():
    assert episode_filename("smoke/ball_in_view#s3 p=sequential") == "smoke_ball_in_view_s3_p_sequential.mcap"
    assert episode_filename("../..") == "episode.mcap"
    assert "/" not in episode_filename("a/b\\c:d")

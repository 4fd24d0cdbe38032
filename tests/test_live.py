"""``--live``: the recording's channels served over Foxglove's WebSocket protocol while the run goes.

One run is recorded to MCAP and served live at once, to a viewer that reads everything and to
one that subscribes and then stops reading; what the reading viewer got must be the file's
messages byte for byte with the same robot-time stamps, and the run's trace must be that of a
run without either. Tick speed with and without a viewer is a figure for the bench
(``bench/bench_record.py --live``); here only a generous bound is checked.
"""

from __future__ import annotations

import socket
import time

import pytest

import sim  # noqa: F401  (headless GL)
from sim.episode import run_episode
from tests.live_viewer import Viewer
from treehound.recording import topics
from treehound.recording.live import DEFAULT_HOST, DEFAULT_PORT, STOP_WAIT_S, LiveAddressError, parse_live_address
from treehound.recording.reader import Recording
from treehound.recording.recorder import Recorder

SCENARIO, DETECTOR, ARGS = "ball_in_view", "truth", {"query": "red ball"}
COMPARED = (topics.CAMERA, topics.ANNOTATIONS, topics.TREE, topics.CAMERA_INFO, topics.TF, topics.CMD_VEL)


def _file_messages(path) -> dict[str, list[tuple[int, bytes]]]:
    from mcap.reader import make_reader

    found: dict[str, list[tuple[int, bytes]]] = {}
    with open(path, "rb") as stream:
        for _, channel, message in make_reader(stream).iter_messages(log_time_order=False):
            found.setdefault(channel.topic, []).append((message.log_time, message.data))
    return found


@pytest.fixture(scope="module")
def live_run(tmp_path_factory):
    path = tmp_path_factory.mktemp("live") / "run.mcap"
    plain = run_episode(SCENARIO, detector=DETECTOR, args=dict(ARGS)).summary
    recorder = Recorder(path, live=("127.0.0.1", 0))
    url = recorder.writer.url
    reader, stalled = Viewer(url), Viewer(url, stalled=True)
    wanted = set(topics.SCHEMAS) - {topics.LLM}
    for viewer in (reader, stalled):
        viewer.subscribe_all(wanted)
    deadline_subs = 2 * len(reader.channels)
    for _ in range(200):  # the server has taken both viewers' subscriptions before the first tick
        if recorder.writer.viewers.subscriptions >= deadline_subs:
            break
        time.sleep(0.05)
    assert recorder.writer.viewers.subscriptions >= deadline_subs
    episode = run_episode(SCENARIO, detector=DETECTOR, args=dict(ARGS), recorder=recorder)
    reader.wait_for(topics.TREE, episode.summary["ticks"])
    reader.wait_for(topics.CAMERA, recorder.frames)
    started = time.monotonic()
    recorder.finish(episode.summary)  # with the stalled viewer still connected
    finish_s = time.monotonic() - started
    reader.close()
    stalled.close()
    return {"path": path, "url": url, "summary": episode.summary, "plain": plain, "reader": reader,
            "stalled": stalled, "recorder": recorder, "finish_s": finish_s}


def test_the_viewer_speaks_the_sdk_protocol(live_run):
    assert live_run["url"].startswith("ws://127.0.0.1:")
    assert live_run["reader"].server_info["op"] == "serverInfo"
    advertised = {c["topic"]: c for c in live_run["reader"].channels.values()}
    for topic in (topics.CAMERA, topics.ANNOTATIONS, topics.TREE):
        assert advertised[topic]["schemaName"] == topics.SCHEMAS[topic]


@pytest.mark.parametrize("topic", COMPARED)
def test_live_messages_are_the_recordings_byte_for_byte(live_run, topic):
    recorded = _file_messages(live_run["path"])[topic]
    received = live_run["reader"].messages[topic]
    assert len(recorded) > 0
    assert received == recorded, (topic, len(received), len(recorded))


def test_frames_and_boxes_came_live(live_run):
    received = live_run["reader"].messages
    assert len(received[topics.CAMERA]) == live_run["recorder"].frames > 10
    recording = Recording.open(live_run["path"])
    boxes = sum(len(r.data.points) for r in recording.topic(topics.ANNOTATIONS))
    assert boxes > 0, "the run's detector boxes are in the annotations the viewer got"


def test_a_stalled_viewer_changes_nothing_in_the_run(live_run):
    summary, plain = live_run["summary"], live_run["plain"]
    for key in ("trace_sha256", "outcome", "ticks", "frames_rendered", "detector_calls", "vlm_calls"):
        assert summary[key] == plain[key], key
    assert len(live_run["stalled"].messages[topics.CAMERA]) == 0  # it read nothing after subscribing
    assert live_run["finish_s"] < STOP_WAIT_S + 3.0, "the end of the run waited on the stalled viewer"
    # A generous bound only (the figures are the bench's): a blocked tick would be seconds.
    live_tick, plain_tick = summary["latency_ms"]["tick"]["median"], plain["latency_ms"]["tick"]["median"]
    assert live_tick < 5 * plain_tick + 20.0, (live_tick, plain_tick)
    assert summary["wall_s"] / summary["ticks"] < 5 * plain["wall_s"] / plain["ticks"] + 0.05


def test_live_without_a_file(capsys):
    from treehound.recording.command import open_recorder

    recorder = open_recorder(None, "127.0.0.1:0")
    try:
        assert recorder.path is None and recorder.writer.writer is None
        viewer = Viewer(recorder.writer.url)
        assert viewer.server_info["op"] == "serverInfo"
        viewer.close()
    finally:
        recorder.close()
    err = capsys.readouterr().err
    assert f"live on {recorder.writer.url}" in err and "Foxglove WebSocket" in err


@pytest.mark.parametrize("text, expected", [
    (None, (DEFAULT_HOST, DEFAULT_PORT)), ("", (DEFAULT_HOST, DEFAULT_PORT)), ("9000", (DEFAULT_HOST, 9000)),
    ("0.0.0.0:9001", ("0.0.0.0", 9001)), ("[::1]:9002", ("::1", 9002)), ("localhost:0", ("localhost", 0)),
])
def test_addresses(text, expected):
    assert parse_live_address(text) == expected


@pytest.mark.parametrize("text", ["70000", "-1", "abc", "host:port", "::1:80", ":80", "no-such-host.invalid:80"])
def test_bad_addresses_are_value_errors(text):
    with pytest.raises(LiveAddressError):
        parse_live_address(text)


def _in_process(capsys, *args: str) -> str:
    from treehound.cli import main

    assert main(list(args)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("treehound: error: --live"), err
    return err[0]


@pytest.mark.parametrize("value", ["65536", "not an address", "999999:1", "[::1]x"])
def test_bad_live_values_are_one_line_exit_2(capsys, monkeypatch, value):
    import sim.episode

    monkeypatch.setattr(sim.episode, "run_episode", lambda *a, **k: pytest.fail("the world was built"))
    _in_process(capsys, "run", "--quiet", f"--live={value}")


def test_a_port_in_use_is_one_line_exit_2(capsys, monkeypatch):
    import sim.episode

    monkeypatch.setattr(sim.episode, "run_episode", lambda *a, **k: pytest.fail("the world was built"))
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        line = _in_process(capsys, "run", "--quiet", "--live", str(taken.getsockname()[1]))
    assert "in use" in line


def test_ask_refuses_live_with_a_table(capsys):
    from treehound.cli import main

    assert main(["ask", "--table", "--live"]) == 2
    assert "--live" in capsys.readouterr().err

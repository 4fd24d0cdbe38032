"""A VLM server that fails every request is said to be down: counted, warned about once, the run ended.

Every test talks to a real server on loopback (``tests/loopback_chat.py``) through the real
HTTP client, or to a port nothing listens on. A failure is a request that got no answer from
the model (an HTTP error, a reply that is no chat completion, a cut or refused connection,
no answer in time); a malformed or negative answer from the model is not one.
"""

from __future__ import annotations

import json
import logging
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from perception.types import Box
from perception.vlm.client import Vlm
from perception.vlm.openai_backend import OpenAIVlmBackend, OpenAIVlmSettings
from perception.vlm.trust import TrustPolicy
from tests.loopback_chat import LoopbackChatServer, wait

#: The documented thresholds (perception.vlm.health): a streak said once, a run ended, a message's length.
WARN_AFTER, FAIL_AFTER, MAX_MESSAGE_CHARS = 3, 5, 200
FRAME = np.full((240, 320, 3), 90, dtype=np.uint8)
NOT_FOUND = '{"found": false, "box": null}'

#: How each server fails: its reply to every request ((status, body); status None cuts the
#: connection), and what the first error's message must say. "refused" has no server at all.
FAILURES = {
    "http_500": ((500, '{"error": {"message": "CUDA error: device-side assert triggered"}}'),
                 "HTTP 500 from the VLM server"),
    "garbage": ((200, b"\x89PNG\r\n\x1a\n\x00\xff\xfe not a reply at all"), "not a chat completion"),
    "cut": ((None, ""), "cannot reach"),
    "refused": (None, "Connection refused"),
}


def chat(content: str) -> tuple[int, str]:
    return 200, json.dumps({"choices": [{"message": {"role": "assistant", "content": content}}]})


def closed_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]  # closed again before use: nothing listens there


@pytest.fixture
def failing(request):
    """``(base URL, what the first error says)`` of a VLM server that fails every request as named."""
    reply, says = FAILURES[request.param]
    if reply is None:
        yield f"http://127.0.0.1:{closed_port()}/v1", says
        return
    server = LoopbackChatServer(lambda body: reply)
    yield server.url, says
    server.close()


class Scripted(LoopbackChatServer):
    """Answers from ``script`` in order: ``(status, body)`` steps, or a ``threading.Event`` to wait for."""

    def __init__(self, *script) -> None:
        super().__init__(self._step)
        self.script = list(script)

    def _step(self, body: dict) -> tuple:
        step = self.next_step((500, "script exhausted"))
        if isinstance(step, threading.Event):
            step.wait(timeout=10.0)
            return chat(NOT_FOUND)
        return step


def client(url: str, **settings) -> tuple[Vlm, list[float]]:
    backend = OpenAIVlmBackend(OpenAIVlmSettings(base_url=url, model="gpt-4o", timeout_s=5.0,
                                                 **{"retries": 0, **settings}))
    clock = [0.0]
    # One request per question: a control question would take a scripted step meant for the next.
    return Vlm(backend, lambda: clock[0], timeout_s=30.0, trust=TrustPolicy(enabled=False)), clock


def ask(vlm: Vlm, limit_s: float = 10.0):
    """One locate question, polled like a tree would until it ends."""
    return wait(vlm.locate(FRAME, "red ball"), limit_s)


# --------------------------------------------------------------------------- a mission against a dead server

@pytest.mark.parametrize("failing", list(FAILURES), indirect=True)
def test_a_mission_whose_vlm_fails_every_request_ends_as_an_error_stopped(failing):
    from sim.episode import run_episode

    url, says = failing
    episode = run_episode("red_among_distractors", detector="truth", vlm="openai", args={"budget_s": 60.0},
                          vlm_options={"base_url": url, "model": "gpt-4o", "timeout_s": 5.0})
    summary = episode.summary
    assert summary["outcome"] == "error", summary  # never success, never false_success
    assert f"the VLM failed on {FAIL_AFTER} requests in a row" in summary["error"] and says in summary["error"]
    assert summary["vlm_errors"] >= FAIL_AFTER and says in summary["vlm_error"]
    assert len(summary["vlm_error"]) <= MAX_MESSAGE_CHARS and "\n" not in summary["vlm_error"]
    assert summary["vlm_errors"] == episode.vlm.health.errors  # the client's own count, not a constant
    # It ended as soon as the VLM was known to be down, not when the budget ran out, and stopped.
    assert summary["sim_time_s"] < 60.0 - 5.0, summary
    assert summary["stopped"] and episode.robot.last_command.is_zero()
    json.dumps(summary)


def test_a_mission_whose_vlm_answers_reports_no_vlm_errors():
    from sim.episode import run_episode

    summary = run_episode("red_among_distractors", detector="truth").summary
    assert summary["outcome"] == "success" and summary["vlm_errors"] == 0 and summary["vlm_error"] is None


# --------------------------------------------------------------------------- what the command line says

def treehound(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "treehound", *args], capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("failing", ["http_500", "cut"], indirect=True)
def test_run_says_once_that_the_vlm_keeps_failing_then_ends_with_an_error(failing, tmp_path):
    from treehound.recording import topics
    from treehound.recording.reader import Recording

    url, says = failing
    proc = treehound("run", "--scenario", "red_among_distractors", "--detector", "truth", "--vlm", "openai",
                     "--vlm-url", url, "--vlm-model", "gpt-4o", "--arg", "budget_s=60", "--quiet", "--json",
                     "--record", str(tmp_path / "down.mcap"))
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    # One warning for the streak (not one per failed request), then the reason the run ended.
    assert len(lines) == 2, proc.stderr
    assert lines[0].startswith("treehound: warning: ") and f"failed on {WARN_AFTER} requests in a row" in lines[0]
    assert says in lines[0]
    assert lines[1].startswith("treehound: error: ") and f"failed on {FAIL_AFTER} requests in a row" in lines[1]
    assert says in lines[1]
    assert "SUCCESS" not in proc.stdout
    # The recording of a run that could not go on is finished, summary and warning included.
    recording = Recording.open(tmp_path / "down.mcap")
    summary = recording.topic(topics.SUMMARY)[0].data
    assert summary["outcome"] == "error" and summary["vlm_errors"] >= FAIL_AFTER and summary["stopped"]
    assert any(f"failed on {WARN_AFTER} requests in a row" in r.data.message for r in recording.topic(topics.LOG))


@pytest.mark.parametrize("failing", ["http_500"], indirect=True)
def test_ask_says_the_vlm_is_down_and_its_summary_counts_the_failures(failing):
    url, says = failing
    proc = treehound("ask", "Find the red ball.", "--scenario", "red_among_distractors", "--detector", "truth",
                     "--vlm", "openai", "--vlm-url", url, "--vlm-model", "gpt-4o", "--quiet", "--json")
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert "treehound: warning: " in lines[0] and f"failed on {FAIL_AFTER} requests in a row" in lines[-1], lines
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary["command"] == "find_object" and summary["outcome"] == "error"
    assert summary["vlm_errors"] >= FAIL_AFTER and says in summary["vlm_error"] and summary["stopped"]


# --------------------------------------------------------------------------- what counts, and how a streak is said

def test_a_streak_is_warned_about_once_and_an_answer_ends_it(caplog):
    fail = (500, "busy")
    server = Scripted(fail, fail, chat(NOT_FOUND), *[fail] * FAIL_AFTER)
    vlm, _ = client(server.url)
    try:
        with caplog.at_level(logging.WARNING, logger="perception.vlm"):
            for _ in range(3):
                ask(vlm)
            # Two failures, then an answer: counted, but no streak to warn about.
            assert (vlm.health.errors, vlm.health.consecutive, vlm.health.failed) == (2, 0, False)
            assert not caplog.records and vlm.health.first_error == "VLM unavailable: HTTP 500 from the VLM server"
            for n in range(1, FAIL_AFTER + 1):
                ask(vlm)
                assert vlm.health.consecutive == n and vlm.health.failed == (n >= FAIL_AFTER)
        warnings = [r.getMessage() for r in caplog.records]
        assert len(warnings) == 1 and f"failed on {WARN_AFTER} requests in a row" in warnings[0], warnings
        assert vlm.health.errors == 2 + FAIL_AFTER and vlm.health.streaks == 1
    finally:
        vlm.backend.close()
        server.close()


@pytest.mark.parametrize("content", ["banana", "No, I cannot see one.", NOT_FOUND, '{"found": true, "box": [9, 9]}'])
def test_a_model_answer_however_bad_is_not_a_vlm_error(content):
    server = Scripted((500, "down"), chat(content))
    vlm, _ = client(server.url)
    try:
        ask(vlm)
        answer = ask(vlm)
        assert answer.rejected or not answer.found  # it may well be rejected, but the server answered
        assert (vlm.health.errors, vlm.health.consecutive) == (1, 0)
    finally:
        vlm.backend.close()
        server.close()


def test_a_robot_clock_timeout_counts_and_a_cancelled_request_does_not():
    release = threading.Event()
    server = Scripted(release, chat(NOT_FOUND))
    vlm, clock = client(server.url)
    try:
        pending = vlm.locate(FRAME, "red ball")
        clock[0] = 31.0  # past the client's 30 s of robot time
        assert "timed out" in pending.poll().rejected
        assert vlm.health.errors == 1 and vlm.health.first_error == "timed out waiting for the VLM (30 s of robot time)"
        vlm.locate(FRAME, "red ball").cancel()
        assert vlm.health.errors == 1 and vlm.health.consecutive == 1
    finally:
        release.set()
        vlm.backend.close()
        server.close()


def test_the_first_error_is_one_bounded_line_whatever_the_server_sends():
    body = "Traceback (most recent call last):\n" + "  File \"server.py\"\x1b[31m\n" * 500
    server = Scripted((400, body))
    vlm, _ = client(server.url)
    try:
        ask(vlm)
        message = vlm.health.first_error
        assert message.startswith("VLM unavailable: HTTP 400 from the VLM server: Traceback")
        assert len(message) <= MAX_MESSAGE_CHARS and message.isprintable() and message.endswith("...")
    finally:
        vlm.backend.close()
        server.close()


def test_the_threshold_is_a_count():
    with pytest.raises(ValueError, match="fail_after must be an integer >= 1"):
        Vlm(OpenAIVlmBackend(OpenAIVlmSettings(base_url="http://127.0.0.1:9/v1", model="m")), lambda: 0.0,
            max_consecutive_errors=0)


def test_verify_its_open_question_and_its_control_question_count_as_three_requests():
    server = Scripted((500, "down"), (500, "down"), (500, "down"))
    backend = OpenAIVlmBackend(OpenAIVlmSettings(base_url=server.url, model="gpt-4o", timeout_s=5.0, retries=0))
    vlm = Vlm(backend, lambda: 0.0)  # the first verify question carries a control question
    try:
        pending = vlm.verify(FRAME, Box(100, 100, 140, 140), "red ball")
        deadline = time.monotonic() + 10.0
        while pending.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)
        assert vlm.trust.controls == 1 and vlm.health.errors == 3 and vlm.health.consecutive == 3
    finally:
        backend.close()
        server.close()


# --------------------------------------------------------------------------- an evaluation's records

def test_an_eval_record_of_a_run_whose_vlm_never_answers_says_why(tmp_path):
    from treehound.evaluation.backends import RESULTS_FILE, read_records, run_suite
    from treehound.evaluation.report import markdown_report
    from treehound.evaluation.suite import suite_from_dict

    # The simulated VLM with a latency far past the client's 20 s: every question times out.
    suite = suite_from_dict({"name": "deaf", "worlds": [{"scenario": "red_among_distractors"}], "seeds": [0],
                             "trees": ["trees.missions:find_object"], "patterns": ["vlm_only"],
                             "detectors": ["truth"], "vlm_profiles": ["default"],
                             "vlm_options": {"latency_s": 100.0}})
    run_suite(suite, tmp_path, workers=1, progress=False)
    [record] = read_records(tmp_path / RESULTS_FILE)
    assert record["outcome"] == "error" and f"failed on {FAIL_AFTER} requests in a row" in record["error"]
    assert record["summary"]["vlm_errors"] == FAIL_AFTER and "timed out" in record["summary"]["vlm_error"]
    errors = markdown_report([record], "deaf").split("## Errors", 1)[1]
    assert f"failed on {FAIL_AFTER} requests in a row" in errors

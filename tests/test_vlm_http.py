"""The OpenAI-compatible backend against a real HTTP server on loopback with scripted answers.

The servers here also play the refusals real ones send (OpenAI's unsupported_parameter 400,
llama.cpp's 500 for json_schema, pydantic's 422, a server with no response_format at all):
the backend must adapt once and keep working.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from perception.chat.refusals import error_fields, refuses_response_format, refuses_token_param
from perception.types import Box
from perception.vlm.client import Vlm
from perception.vlm.openai_backend import LOCATE_SCHEMA, OpenAIVlmBackend, OpenAIVlmSettings, VERIFY_SCHEMA
from perception.vlm.prompts import describe_prompt, locate_prompt
from perception.vlm.trust import TrustPolicy
from tests.loopback_chat import LoopbackChatServer, wait

FRAME = np.full((240, 320, 3), 90, dtype=np.uint8)


def is_open_question(body: dict) -> bool:
    """Whether a request is the open question every verify question goes with (``perception.vlm.evidence``)."""
    text = body["messages"][-1]["content"][0]["text"]
    return text == describe_prompt("paligemma") or text.startswith(describe_prompt("canonical")[:30])


class ScriptedServer(LoopbackChatServer):
    """Answers POST /v1/chat/completions from a script of (status, content or raw body, hold event).

    ``refuse(body)`` plays a server's capabilities: it returns ``(status, error body)`` for a
    request the server does not take (without using up a script step), or ``None``. Open
    questions are answered with ``describes`` (the crop shows the red ball), recorded in
    ``aside_requests``, and use up no script step: they run beside the verify question
    they go with, in either order.
    """

    def __init__(self) -> None:
        self.refuse = None
        self.describes = '{"object": "ball", "colour": "red"}'
        super().__init__(self._answer, aside=is_open_question)

    def _answer(self, body: dict) -> tuple[int, str]:
        refusal = self.refuse(body) if self.refuse else None
        if refusal:
            return refusal[0], json.dumps(refusal[1])
        if is_open_question(body):
            return 200, json.dumps({"choices": [{"message": {"role": "assistant", "content": self.describes}}]})
        step = self.next_step({"status": 500, "raw": "script exhausted"})
        if "hold" in step:
            step["hold"].wait(timeout=step.get("hold_s", 10.0))
        if "sleep" in step:
            time.sleep(step["sleep"])
        if "raw" in step:
            return step["status"], step["raw"]
        return step.get("status", 200), json.dumps({"choices": [{"message": {"role": "assistant",
                                                                             "content": step["content"]}}]})


@pytest.fixture
def server():
    s = ScriptedServer()
    yield s
    s.close()


def client(url: str, model: str = "gpt-4o", timeout_s: float = 5.0, retries: int = 1, api_key: str = "",
           **settings):
    backend = OpenAIVlmBackend(OpenAIVlmSettings(base_url=url, model=model, api_key=api_key, timeout_s=timeout_s,
                                                 retries=retries, **settings))
    clock = [0.0]
    # One scripted answer per question: the control questions that some verify questions carry
    # (perception.vlm.trust) would take answers meant for the wire; they are tested in test_vlm_trust.
    return Vlm(backend, lambda: clock[0], timeout_s=30.0, trust=TrustPolicy(enabled=False)), backend, clock


@pytest.mark.parametrize("model, box", [
    ("gpt-4o", [0.25, 0.5, 0.5, 0.75]),
    ("Qwen/Qwen2-VL-7B", [250, 500, 500, 750]),
    ("google/gemma-3-12b-it", [500, 250, 750, 500]),
    ("Qwen/Qwen2.5-VL-7B-Instruct", [80, 120, 160, 180]),
])
def test_good_json_in_each_convention(server, model, box):
    server.script.append({"content": json.dumps({"found": True, "box": box})})
    vlm, backend, _ = client(server.url, model=model, family="canonical")  # the JSON we ask for, not the native one
    answer = wait(vlm.locate(FRAME, "red ball"))
    assert answer.ok and answer.found
    assert (answer.box.x1, answer.box.y1, answer.box.x2, answer.box.y2) == pytest.approx((80, 120, 160, 180), abs=0.5)
    request = server.requests[0]
    assert request["path"] == "/v1/chat/completions"
    body = request["body"]
    assert body["model"] == model and body["temperature"] == 0
    assert body["response_format"] == {"type": "json_schema", "json_schema": {
        "name": "treehound_locate", "schema": LOCATE_SCHEMA, "strict": True}}
    assert body["max_tokens"] == 200 and "max_completion_tokens" not in body
    image = body["messages"][-1]["content"][1]["image_url"]["url"]
    assert image.startswith("data:image/jpeg;base64,")
    backend.close()


def test_api_key_is_sent(server):
    server.script.append({"content": '{"found": false, "box": null}'})
    vlm, backend, _ = client(server.url, api_key="sk-test")
    assert wait(vlm.locate(FRAME, "red ball")).found is False
    assert server.requests[0]["auth"] == "Bearer sk-test"
    backend.close()


@pytest.mark.parametrize("content, reason", [
    ("There is a red ball near the centre of the picture.", "prose"),
    ('{"found": true, "box": [0.1, 0.2, 0.3', "truncated"),
    ('{"found": true, "box": [1.1, 0.2, 1.4, 0.5]}', "outside"),
])
def test_bad_answers_are_rejections(server, content, reason):
    server.script.append({"content": content})
    vlm, backend, _ = client(server.url)
    answer = wait(vlm.locate(FRAME, "red ball"))
    assert not answer.ok and not answer.found and reason in answer.rejected
    assert vlm.stats.rejections == 1
    backend.close()


def test_verify_crop_is_sent_and_parsed(server):
    server.script.append({"content": '{"match": true, "confidence": 0.88, "reason": "red and round"}'})
    vlm, backend, _ = client(server.url)
    answer = wait(vlm.verify(FRAME, Box(100, 100, 140, 140), "red ball"))
    # The reason also says what the open question beside it was told (perception.vlm.evidence).
    assert answer.ok and answer.match and answer.reason.startswith("red and round")
    assert "Is the main object in this image red ball?" in server.requests[0]["body"]["messages"][-1]["content"][0]["text"]
    backend.close()


def test_http_500_is_retried_then_unavailable(server):
    server.script += [{"status": 500, "raw": "boom"}, {"status": 500, "raw": "boom again"}]
    vlm, backend, _ = client(server.url, retries=1)
    answer = wait(vlm.locate(FRAME, "red ball"))
    assert not answer.ok and "VLM unavailable" in answer.rejected and "HTTP 500" in answer.rejected
    assert len(server.requests) == 2  # one try and one bounded retry
    assert vlm.stats.unavailable == 1
    backend.close()


def test_http_500_then_success(server):
    server.script += [{"status": 503, "raw": "busy"}, {"content": '{"found": false, "box": null}'}]
    vlm, backend, _ = client(server.url, retries=1)
    answer = wait(vlm.locate(FRAME, "red ball"))
    assert answer.ok and not answer.found
    backend.close()


def test_refused_connection():
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]  # closed again before use: nothing listens there
    vlm, backend, _ = client(f"http://127.0.0.1:{port}/v1", retries=1)
    answer = wait(vlm.locate(FRAME, "red ball"))
    assert not answer.ok and "cannot reach" in answer.rejected
    backend.close()


def test_answer_slower_than_the_network_timeout(server):
    server.script.append({"sleep": 1.0, "content": '{"found": false, "box": null}'})
    vlm, backend, _ = client(server.url, timeout_s=0.2, retries=0)
    answer = wait(vlm.locate(FRAME, "red ball"))
    assert not answer.ok and "VLM unavailable" in answer.rejected
    backend.close()


def test_a_tick_never_waits_on_the_network(server):
    release = threading.Event()
    server.script.append({"hold": release, "content": '{"found": false, "box": null}'})
    vlm, backend, clock = client(server.url)
    pending = vlm.locate(FRAME, "red ball")  # returns while the server still holds the answer
    for tick in range(5):
        clock[0] = 0.1 * tick
        assert pending.poll() is None
    release.set()
    assert wait(pending).ok
    backend.close()


def test_robot_clock_timeout_and_cancel(server):
    release = threading.Event()
    server.script.append({"hold": release, "content": '{"found": false, "box": null}'})
    vlm, backend, clock = client(server.url)
    pending = vlm.locate(FRAME, "red ball")
    clock[0] = 31.0  # past the client's 30 s of robot time
    answer = pending.poll()
    assert answer is not None and "timed out" in answer.rejected and vlm.stats.timeouts == 1
    release.set()
    other = vlm.locate(FRAME, "red ball")
    other.cancel()
    assert vlm.stats.cancelled == 1 and other.poll() is None
    backend.close()


def test_settings_come_from_the_environment(monkeypatch):
    monkeypatch.setenv("TREEHOUND_VLM_URL", "http://127.0.0.1:9/v1")
    monkeypatch.setenv("TREEHOUND_VLM_MODEL", "gemma-3")
    settings = OpenAIVlmSettings.from_env()
    assert settings.base_url == "http://127.0.0.1:9/v1" and settings.model == "gemma-3"
    assert OpenAIVlmBackend(settings).box_format == "yxyx_1000"
    monkeypatch.delenv("TREEHOUND_VLM_URL")
    monkeypatch.delenv("OPENAI_BASE_URL", raising=False)
    with pytest.raises(ValueError, match="no VLM URL"):
        OpenAIVlmSettings.from_env()
    with pytest.raises(ValueError, match="http"):
        OpenAIVlmSettings(base_url="ftp://x", model="m")


# --------------------------------------------------------------------------- the wire adapts to the server

OPENAI_MAX_TOKENS_REFUSAL = {"error": {
    "message": "Unsupported parameter: 'max_tokens' is not supported with this model. "
               "Use 'max_completion_tokens' instead.",
    "type": "invalid_request_error", "param": "max_tokens", "code": "unsupported_parameter"}}
NOT_FOUND = '{"found": false, "box": null}'


def test_refusal_detection():
    assert refuses_token_param(400, json.dumps(OPENAI_MAX_TOKENS_REFUSAL), "max_tokens")
    assert not refuses_token_param(400, json.dumps(OPENAI_MAX_TOKENS_REFUSAL), "max_completion_tokens")
    assert not refuses_token_param(200, json.dumps(OPENAI_MAX_TOKENS_REFUSAL), "max_tokens")
    assert refuses_response_format(400, '{"error": "response_format is not supported"}', "json_object")
    assert refuses_response_format(400, '{"error": {"message": "Invalid schema for response_format \'x\'"}}',
                                   "json_schema")
    assert not refuses_response_format(500, '{"error": {"message": "CUDA out of memory (response_format)"}}',
                                       "json_object")
    # pydantic echoes the request under "input": that is not the server naming the field.
    echo = {"detail": [{"loc": ["body", "messages", 1, "content"], "msg": "Input should be a valid string",
                        "input": {"response_format": {"type": "json_schema"}, "max_tokens": 200}}]}
    assert not refuses_response_format(422, json.dumps(echo), "json_schema")
    assert not refuses_token_param(422, json.dumps(echo), "max_tokens")
    assert error_fields("plain text: max_tokens unsupported")[0] == "plain text: max_tokens unsupported"


# --------------------------------------------------------------------------- native families end to end

RED = Box(80, 120, 160, 180)


@pytest.mark.parametrize("model, family, content", [
    ("Qwen/Qwen2.5-VL-7B-Instruct", "qwen2.5-vl",
     '```json\n[\n  {"bbox_2d": [77, 126, 154, 189], "label": "red ball"}\n]\n```'),
    ("Qwen/Qwen2-VL-7B-Instruct", "qwen2-vl",
     "<|object_ref_start|>red ball<|object_ref_end|><|box_start|>(250,500),(500,750)<|box_end|>"),
    ("Qwen/Qwen3-VL-8B-Instruct", "qwen3-vl",
     '<think>\nThe red ball is left of centre.\n</think>\n[{"bbox_2d": [250, 500, 500, 750], "label": "red ball"}]'),
    ("google/gemma-3-12b-it", "gemini",
     '```json\n[{"box_2d": [100, 600, 300, 800], "label": "cup"}, {"box_2d": [500, 250, 750, 500], '
     '"label": "red ball"}]\n```'),
    ("google/paligemma2-3b-mix-448", "paligemma", "<loc0512><loc0256><loc0768><loc0512> red ball"),
])
def test_native_answers_end_to_end(server, model, family, content):
    server.script.append({"content": content})
    vlm, backend, _ = client(server.url, model=model)
    assert backend.family == family and vlm.family == family
    answer = wait(vlm.locate(FRAME, "red ball"))
    assert answer.ok and answer.found, answer.rejected
    assert (answer.box.x1, answer.box.y1, answer.box.x2, answer.box.y2) == pytest.approx(
        (RED.x1, RED.y1, RED.x2, RED.y2), abs=1.0)
    body = server.requests[0]["body"]
    assert body["messages"][-1]["content"][0]["text"] == locate_prompt("red ball", family, backend.box_format)
    assert "response_format" not in body  # a native answer is not constrained into our JSON
    assert (body["messages"][0]["role"] == "system") is (family != "paligemma")
    backend.close()


def test_native_family_verify_still_uses_the_schema(server):
    server.script.append({"content": '{"match": true, "confidence": 0.9, "reason": "red"}'})
    vlm, backend, _ = client(server.url, model="Qwen/Qwen2.5-VL-7B-Instruct")
    assert wait(vlm.verify(FRAME, RED, "red ball")).match
    assert server.requests[0]["body"]["response_format"]["json_schema"]["schema"] == VERIFY_SCHEMA
    backend.close()


def test_paligemma_verify_reads_a_short_answer(server):
    server.script.append({"content": "yes"})
    vlm, backend, _ = client(server.url, model="google/paligemma2-3b-mix-448")
    answer = wait(vlm.verify(FRAME, RED, "red ball"))
    assert answer.ok and answer.match
    body = server.requests[0]["body"]
    assert "response_format" not in body and body["messages"][0]["content"][0]["text"].startswith("answer en ")
    backend.close()


def test_family_setting(monkeypatch):
    assert OpenAIVlmSettings(base_url="http://x/v1", model="gpt-4o").family == ""
    monkeypatch.setenv("TREEHOUND_VLM_URL", "http://127.0.0.1:9/v1")
    monkeypatch.setenv("TREEHOUND_VLM_MODEL", "Qwen/Qwen2.5-VL-7B-Instruct")
    assert OpenAIVlmBackend(OpenAIVlmSettings.from_env()).family == "qwen2.5-vl"
    monkeypatch.setenv("TREEHOUND_VLM_FAMILY", "canonical")
    backend = OpenAIVlmBackend(OpenAIVlmSettings.from_env())
    assert backend.family == "canonical" and backend.box_format == "xyxy_pixels"
    backend.close()
    monkeypatch.setenv("TREEHOUND_VLM_FAMILY", "llava")
    with pytest.raises(ValueError, match="unknown VLM family 'llava'"):
        OpenAIVlmSettings.from_env()
    with pytest.raises(ValueError, match="token_param"):
        OpenAIVlmSettings(base_url="http://x/v1", model="m", token_param="max_new_tokens")


# --------------------------------------------------------------------------- close() never waits for the server

def test_close_does_not_wait_for_a_request_on_the_wire(server):
    release = threading.Event()
    server.script += [{"hold": release, "hold_s": 60.0, "content": NOT_FOUND}]
    backend = OpenAIVlmBackend(OpenAIVlmSettings(base_url=server.url, model="gpt-4o", timeout_s=60.0), workers=1)
    vlm = Vlm(backend, lambda: 0.0)
    on_wire = vlm.locate(FRAME, "red ball")
    queued = vlm.locate(FRAME, "red ball")
    assert server.received.wait(10.0)
    backend.close()  # returns although the server still holds the first request
    assert not release.is_set()
    assert all(thread.daemon for thread in backend._workers.threads)  # none can keep the process alive
    answer = wait(queued)
    assert not answer.ok and "cancelled" in answer.rejected
    late = vlm.locate(FRAME, "red ball")
    assert "closed" in wait(late).rejected
    on_wire.cancel()
    release.set()
    assert len(server.requests) == 1


def test_the_process_exits_while_a_slow_server_still_holds_a_request(server):
    release = threading.Event()
    server.script.append({"hold": release, "hold_s": 60.0, "content": NOT_FOUND})
    script = textwrap.dedent(f"""
        import sys
        import numpy as np
        from perception.vlm.client import Vlm
        from perception.vlm.openai_backend import OpenAIVlmBackend, OpenAIVlmSettings
        backend = OpenAIVlmBackend(OpenAIVlmSettings(base_url={server.url!r}, model="gpt-4o", timeout_s=60.0))
        Vlm(backend, lambda: 0.0).locate(np.zeros((48, 64, 3), np.uint8), "red ball")
        sys.stdin.readline()  # the parent says when the request is on the wire
        backend.close()
    """)
    root = Path(__file__).resolve().parents[1]
    proc = subprocess.Popen([sys.executable, "-c", script], cwd=root, stdin=subprocess.PIPE, text=True)
    try:
        assert server.received.wait(60.0), "the child never sent its request"
        proc.stdin.write("go\n")
        proc.stdin.flush()
        # The server holds the answer for 60 s; a process that waits for its workers is still here.
        assert proc.wait(timeout=30.0) == 0
        assert not release.is_set()
    finally:
        release.set()
        if proc.poll() is None:
            proc.kill()
            proc.wait()

"""The OpenAI-compatible backend against a real HTTP server on loopback with scripted answers."""

from __future__ import annotations

import json
import socket
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np
import pytest

from perception.types import Box
from perception.vlm import Vlm
from perception.vlm_openai import OpenAIVlmBackend, OpenAIVlmSettings

FRAME = np.full((240, 320, 3), 90, dtype=np.uint8)


class ScriptedServer:
    """Answers POST /v1/chat/completions from a script of (status, content or raw body, hold event)."""

    def __init__(self) -> None:
        self.script: list[dict] = []
        self.requests: list[dict] = []
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args) -> None:  # keep test output clean
                pass

            def do_POST(self) -> None:
                body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
                outer.requests.append({"path": self.path, "body": body, "auth": self.headers.get("Authorization")})
                step = outer.script.pop(0) if outer.script else {"status": 500, "raw": "script exhausted"}
                if "hold" in step:
                    step["hold"].wait(timeout=10.0)
                if "sleep" in step:
                    time.sleep(step["sleep"])
                if step.get("reject_json_mode") and "response_format" in body:
                    payload, status = json.dumps({"error": "response_format is not supported"}), 400
                elif "raw" in step:
                    payload, status = step["raw"], step["status"]
                else:
                    payload = json.dumps({"choices": [{"message": {"role": "assistant", "content": step["content"]}}]})
                    status = step.get("status", 200)
                data = payload.encode()
                try:
                    self.send_response(status)
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(data)))
                    self.end_headers()
                    self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError):
                    pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/v1"
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self.thread.start()

    def close(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()


@pytest.fixture
def server():
    s = ScriptedServer()
    yield s
    s.close()


def client(url: str, model: str = "gpt-4o", timeout_s: float = 5.0, retries: int = 1, api_key: str = ""):
    backend = OpenAIVlmBackend(OpenAIVlmSettings(base_url=url, model=model, api_key=api_key, timeout_s=timeout_s,
                                                 retries=retries))
    clock = [0.0]
    return Vlm(backend, lambda: clock[0], timeout_s=30.0), backend, clock


def wait(pending, limit_s: float = 10.0):
    """Polls like a tree would, tick after tick, until the answer is there."""
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline:
        answer = pending.poll()
        if answer is not None:
            return answer
        time.sleep(0.01)
    raise AssertionError("no answer")


@pytest.mark.parametrize("model, box", [
    ("gpt-4o", [0.25, 0.5, 0.5, 0.75]),
    ("Qwen/Qwen2-VL-7B", [250, 500, 500, 750]),
    ("google/gemma-3-12b-it", [500, 250, 750, 500]),
    ("Qwen/Qwen2.5-VL-7B-Instruct", [80, 120, 160, 180]),
])
def test_good_json_in_each_convention(server, model, box):
    server.script.append({"content": json.dumps({"found": True, "box": box})})
    vlm, backend, _ = client(server.url, model=model)
    answer = wait(vlm.locate(FRAME, "red ball"))
    assert answer.ok and answer.found
    assert (answer.box.x1, answer.box.y1, answer.box.x2, answer.box.y2) == pytest.approx((80, 120, 160, 180), abs=0.5)
    request = server.requests[0]
    assert request["path"] == "/v1/chat/completions"
    body = request["body"]
    assert body["model"] == model and body["temperature"] == 0
    assert body["response_format"] == {"type": "json_object"}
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
    assert answer.ok and answer.match and answer.reason == "red and round"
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


def test_server_without_json_mode(server):
    server.script.append({"reject_json_mode": True, "content": '{"found": false, "box": null}'})
    server.script.append({"content": '{"found": false, "box": null}'})
    vlm, backend, _ = client(server.url)
    assert wait(vlm.locate(FRAME, "red ball")).ok
    assert "response_format" not in server.requests[-1]["body"]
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

"""The OpenAI-compatible VLM backend against servers that refuse a field, as real ones do.

OpenAI's unsupported_parameter 400 for a token cap it does not take, llama.cpp's 500 for
json_schema, pydantic's 422, a server with no response_format at all: the backend must adapt
once, keep working, and never loop. The loopback server and the client helper are the HTTP
tests' own (``tests.test_vlm_http``).
"""

from __future__ import annotations

import pytest

from perception.types import Box
from perception.vlm.openai_backend import LOCATE_SCHEMA, VERIFY_SCHEMA
from tests.test_vlm_http import FRAME, NOT_FOUND, OPENAI_MAX_TOKENS_REFUSAL, ScriptedServer, client, wait


@pytest.fixture
def server():
    s = ScriptedServer()
    yield s
    s.close()


def test_server_refusing_max_tokens_switches_once(server):
    server.refuse = lambda body: (400, OPENAI_MAX_TOKENS_REFUSAL) if "max_tokens" in body else None
    server.script += [{"content": NOT_FOUND}, {"content": NOT_FOUND}, {"content": NOT_FOUND}]
    vlm, backend, _ = client(server.url, model="gpt-5-mini")
    for _ in range(3):
        answer = wait(vlm.locate(FRAME, "red ball"))
        assert answer.ok and not answer.found
    assert len(server.requests) == 4  # one refusal, then every request goes through at once
    assert [("max_tokens" in r["body"], r["body"].get("max_completion_tokens")) for r in server.requests] == [
        (True, None), (False, 200), (False, 200), (False, 200)]
    assert backend.adaptations == ["max_tokens -> max_completion_tokens"]
    assert backend.token_param == "max_completion_tokens" and vlm.stats.rejections == 0
    backend.close()


def test_concurrent_refusals_adapt_once(server):
    server.refuse = lambda body: (400, OPENAI_MAX_TOKENS_REFUSAL) if "max_tokens" in body else None
    server.script += [{"content": NOT_FOUND} for _ in range(4)]
    vlm, backend, _ = client(server.url, model="o4-mini")  # two workers: both may meet the refusal
    pending = [vlm.locate(FRAME, "red ball") for _ in range(4)]
    assert all(wait(p).ok for p in pending)
    assert backend.adaptations == ["max_tokens -> max_completion_tokens"]
    assert 5 <= len(server.requests) <= 6  # at most one refusal per worker in flight
    backend.close()


def test_server_refusing_max_completion_tokens_switches_back(server):
    refusal = {"detail": [{"type": "extra_forbidden", "loc": ["body", "max_completion_tokens"],
                           "msg": "Extra inputs are not permitted", "input": 200}]}
    server.refuse = lambda body: (422, refusal) if "max_completion_tokens" in body else None
    server.script += [{"content": NOT_FOUND}, {"content": NOT_FOUND}]
    vlm, backend, _ = client(server.url, token_param="max_completion_tokens")
    assert wait(vlm.locate(FRAME, "red ball")).ok and wait(vlm.locate(FRAME, "red ball")).ok
    assert len(server.requests) == 3 and server.requests[-1]["body"]["max_tokens"] == 200
    assert backend.adaptations == ["max_completion_tokens -> max_tokens"]
    backend.close()


def test_a_server_refusing_both_names_is_an_error_not_a_loop(server):
    server.refuse = lambda body: (400, OPENAI_MAX_TOKENS_REFUSAL if "max_tokens" in body else {"error": {
        "message": "Unsupported parameter: 'max_completion_tokens'", "param": "max_completion_tokens",
        "code": "unsupported_parameter"}})
    vlm, backend, _ = client(server.url)
    answer = wait(vlm.locate(FRAME, "red ball"))
    assert not answer.ok and "HTTP 400" in answer.rejected and len(server.requests) == 2
    backend.close()


def test_server_with_json_schema_gets_the_schema(server):
    server.script += [{"content": '{"found": true, "box": [0.25, 0.5, 0.5, 0.75]}'},
                      {"content": '{"match": true, "confidence": 0.9, "reason": "red"}'}]
    vlm, backend, _ = client(server.url)
    assert wait(vlm.locate(FRAME, "red ball")).found
    assert wait(vlm.verify(FRAME, Box(80, 120, 160, 180), "red ball")).match
    locate, verify = (r["body"]["response_format"] for r in server.requests)
    assert locate["type"] == "json_schema" and locate["json_schema"]["schema"] == LOCATE_SCHEMA
    assert locate["json_schema"]["strict"] is True
    assert verify["json_schema"] == {"name": "treehound_verify", "schema": VERIFY_SCHEMA, "strict": True}
    assert len(server.requests) == 2 and backend.adaptations == []
    backend.close()


def test_server_with_json_object_only_steps_down_once(server):
    # llama.cpp's answer to json_schema: a 500 naming the formats it does take.
    refusal = {"error": {"code": 500, "type": "server_error",
                         "message": 'response_format type must be one of "text" or "json_object", but got: json_schema'}}
    server.refuse = lambda body: (500, refusal) if body.get("response_format", {}).get("type") == "json_schema" else None
    server.script += [{"content": NOT_FOUND}, {"content": NOT_FOUND}]
    vlm, backend, _ = client(server.url, retries=0)
    assert wait(vlm.locate(FRAME, "red ball")).ok and wait(vlm.locate(FRAME, "red ball")).ok
    assert [r["body"]["response_format"]["type"] for r in server.requests] == ["json_schema", "json_object",
                                                                                "json_object"]
    assert backend.adaptations == ["response_format json_schema -> json_object"]
    backend.close()


def test_server_without_any_response_format_steps_down_to_none(server):
    server.refuse = lambda body: (400, {"error": "response_format is not supported"}) if "response_format" in body \
        else None
    server.script += [{"content": NOT_FOUND}, {"content": '{"match": false, "confidence": 0.8, "reason": "blue"}'}]
    vlm, backend, _ = client(server.url)
    assert wait(vlm.locate(FRAME, "red ball")).ok
    assert wait(vlm.verify(FRAME, Box(80, 120, 160, 180), "red ball")).ok
    assert len(server.requests) == 4  # json_schema, json_object refused once each; never again
    assert "response_format" not in server.requests[-1]["body"] and backend.response_format == "none"
    assert backend.adaptations == ["response_format json_schema -> json_object", "response_format json_object -> none"]
    backend.close()


def test_json_mode_off_sends_no_response_format(server):
    server.script.append({"content": NOT_FOUND})
    vlm, backend, _ = client(server.url, json_mode=False)
    assert wait(vlm.locate(FRAME, "red ball")).ok
    assert "response_format" not in server.requests[0]["body"]
    backend.close()


def test_other_client_errors_are_not_mistaken_for_refusals(server):
    too_long = {"object": "error", "type": "BadRequestError", "param": None, "code": 400,
                "message": "'max_tokens' or 'max_completion_tokens' is too large: 200. This model's maximum context "
                           "length is 128 tokens and your request has 100 input tokens."}
    server.refuse = lambda body: (400, too_long)
    vlm, backend, _ = client(server.url)
    answer = wait(vlm.locate(FRAME, "red ball"))
    assert not answer.ok and "HTTP 400" in answer.rejected
    assert len(server.requests) == 1 and backend.adaptations == []
    backend.close()

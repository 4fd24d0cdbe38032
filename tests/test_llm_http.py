"""The tool-call client against a real HTTP server on loopback speaking the tools protocol.

The server answers the way OpenAI/vLLM do (``arguments`` a JSON string) and the way Ollama
and llama.cpp do (``arguments`` an object), fails the ways servers fail (5xx, 4xx, a token
cap it refuses, silence), and records what it was sent.
"""

from __future__ import annotations

import json
import time

import pytest

from perception.llm.client import ToolCallClient
from perception.llm.openai_backend import OpenAILlmSettings, OpenAIToolsBackend
from perception.llm.whitelist import ToolWhitelist
from tests.loopback_chat import LoopbackChatServer
from trees.commander import commander_tools

WHITELIST = ToolWhitelist(commander_tools(["sports ball", "bottle", "cup", "suitcase"], memory_available=False))


class ToolsServer(LoopbackChatServer):
    """POST /v1/chat/completions answered from a script of steps: ``{"status", "body"}`` or
    ``{"call": (name, arguments)}`` (a tool call whose arguments go as given: str or dict),
    ``{"sleep": s}`` first when the server should be slow."""

    def __init__(self) -> None:
        super().__init__(self._answer)

    def _answer(self, body: dict) -> tuple[int, str]:
        step = self.next_step({"status": 500, "body": "script exhausted"})
        if "sleep" in step:
            time.sleep(step["sleep"])
        if "call" not in step:
            return step["status"], step["body"]
        name, arguments = step["call"]
        return 200, json.dumps({"id": "chatcmpl-1", "object": "chat.completion", "model": body["model"],
                                "choices": [{"index": 0, "finish_reason": "tool_calls", "message": {
                                    "role": "assistant", "content": None, "tool_calls": [{
                                        "id": "call_1", "type": "function",
                                        "function": {"name": name, "arguments": arguments}}]}}]})


@pytest.fixture
def server():
    s = ToolsServer()
    yield s
    s.close()


def client(url: str, **settings) -> tuple[ToolCallClient, OpenAIToolsBackend]:
    settings.setdefault("timeout_s", 5.0)
    backend = OpenAIToolsBackend(OpenAILlmSettings(base_url=url, model="Qwen/Qwen2.5-7B-Instruct", **settings))
    return ToolCallClient(backend), backend


@pytest.mark.parametrize("arguments", ['{"object_class": "sports ball"}', {"object_class": "sports ball"}],
                         ids=["arguments-string (OpenAI, vLLM)", "arguments-object (Ollama, llama.cpp)"])
def test_both_argument_shapes_over_http(server, arguments):
    server.script.append({"call": ("follow_object", arguments)})
    commander, backend = client(server.url, api_key="secret")
    verdict = commander.ask("follow the ball", WHITELIST)
    assert verdict.accepted, verdict.reason
    assert verdict.call.arguments == {"object_class": "sports ball"} and verdict.call.id == "call_1"
    request = server.requests[0]
    assert request["path"] == "/v1/chat/completions" and request["auth"] == "Bearer secret"
    body = request["body"]
    assert body["model"] == "Qwen/Qwen2.5-7B-Instruct" and body["temperature"] == 0
    assert body["tool_choice"] == "auto" and body["max_tokens"] == 256
    names = [t["function"]["name"] for t in body["tools"]]
    assert names == ["find_object", "follow_object", "stop"]
    follow = body["tools"][1]["function"]["parameters"]["properties"]["object_class"]
    assert follow["enum"] == ["bottle", "cup", "sports ball", "suitcase"]
    assert backend.http_calls == 1


def test_a_refused_call_over_http_is_a_verdict(server):
    server.script.append({"call": ("follow_object", '{"object_class": "ghost"}')})
    verdict = client(server.url)[0].ask("follow the ghost", WHITELIST)
    assert not verdict.accepted and "'ghost' is not one of" in verdict.reason and not verdict.unavailable


def test_a_5xx_is_retried_then_answered(server):
    server.script += [{"status": 503, "body": "busy"}, {"call": ("stop", "{}")}]
    commander, backend = client(server.url, retries=1)
    assert commander.ask("stop", WHITELIST).accepted
    assert backend.http_calls == 2


def test_retries_are_bounded(server):
    server.script += [{"status": 500, "body": "down"}] * 5
    commander, backend = client(server.url, retries=2)
    verdict = commander.ask("stop", WHITELIST)
    assert not verdict.accepted and verdict.unavailable and "HTTP 500" in verdict.reason
    assert backend.http_calls == 3


def test_a_4xx_is_not_retried_and_says_why(server):
    server.script.append({"status": 400, "body": json.dumps({"error": {"message": "tools are not supported"}})})
    commander, backend = client(server.url, retries=3)
    verdict = commander.ask("stop", WHITELIST)
    assert verdict.unavailable and "HTTP 400" in verdict.reason and "not supported" in verdict.reason
    assert backend.http_calls == 1


def test_a_refused_token_cap_switches_name_once(server):
    refusal = {"error": {"message": "Unsupported parameter: 'max_tokens' is not supported with this model. "
                                    "Use 'max_completion_tokens' instead.", "param": "max_tokens",
                         "code": "unsupported_parameter"}}
    server.script += [{"status": 400, "body": json.dumps(refusal)}, {"call": ("stop", "{}")}, {"call": ("stop", "{}")}]
    commander, backend = client(server.url)
    assert commander.ask("stop", WHITELIST).accepted
    assert commander.ask("stop", WHITELIST).accepted
    assert "max_completion_tokens" in server.requests[1]["body"] and "max_tokens" not in server.requests[1]["body"]
    assert "max_completion_tokens" in server.requests[2]["body"]
    assert backend.http_calls == 3


def test_a_silent_server_times_out_on_the_wall_clock(server):
    server.script.append({"sleep": 2.0, "call": ("stop", "{}")})
    commander, backend = client(server.url, timeout_s=0.3, retries=0)
    verdict = commander.ask("stop", WHITELIST)
    assert verdict.unavailable and "cannot reach" in verdict.reason


def test_an_unreachable_server_is_unavailable_not_an_exception():
    commander, _ = client("http://127.0.0.1:1/v1", retries=0)
    verdict = commander.ask("follow the ball", WHITELIST)
    assert not verdict.accepted and verdict.unavailable and "cannot reach" in verdict.reason


def test_a_200_that_is_not_a_chat_completion_is_refused(server):
    server.script.append({"status": 200, "body": "<html>proxy login</html>"})
    verdict = client(server.url)[0].ask("stop", WHITELIST)
    assert not verdict.accepted and not verdict.unavailable and "not JSON" in verdict.reason

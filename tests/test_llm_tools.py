"""Tool-call parsing and validation: every server shape accepted, every bad call refused with a reason.

The bodies here are written the way each server sends them (OpenAI, vLLM, Ollama's native
/api/chat, llama.cpp), plus the ways models get calls wrong.
"""

from __future__ import annotations

import json

import pytest

from perception.llm.backend import LlmUnavailable
from perception.llm.client import ToolCallClient
from perception.llm.openai_backend import OpenAILlmSettings
from perception.llm.reply import ToolCall, decode_arguments, parse_reply
from perception.llm.whitelist import ToolSpec, ToolVerdict, ToolWhitelist
from trees.commander import commander_tools

SIM_CLASSES = ["sports ball", "bottle", "cup", "suitcase"]
COCO_SOME = ["person", "bicycle", "car", "dog", "cat", "backpack", "sports ball", "bottle", "cup", "chair",
             "suitcase"]


def openai_body(name, arguments, call_id="call_abc123", content=None, extra_calls=()):
    calls = [{"id": call_id, "type": "function", "function": {"name": name, "arguments": arguments}}]
    calls += list(extra_calls)
    return json.dumps({"id": "chatcmpl-1", "object": "chat.completion", "choices": [
        {"index": 0, "message": {"role": "assistant", "content": content, "tool_calls": calls},
         "finish_reason": "tool_calls"}]})


def content_body(content, tool_calls=None):
    message = {"role": "assistant", "content": content}
    if tool_calls is not None:
        message["tool_calls"] = tool_calls
    return json.dumps({"choices": [{"index": 0, "message": message, "finish_reason": "stop"}]})


def ollama_body(name, arguments, content=""):
    return json.dumps({"model": "llama3.1", "created_at": "2024-07-25T00:00:00Z",
                       "message": {"role": "assistant", "content": content,
                                   "tool_calls": [{"function": {"name": name, "arguments": arguments}}]},
                       "done": True})


@pytest.fixture
def whitelist():
    return ToolWhitelist(commander_tools(SIM_CLASSES, memory_available=True))


def judge(whitelist, body) -> ToolVerdict:
    return whitelist.judge(parse_reply(body))


# --------------------------------------------------------------------------- shapes that are accepted

ACCEPTED_SHAPES = {
    "openai: arguments a JSON string": openai_body("follow_object", '{"object_class": "sports ball"}'),
    "vllm: chatcmpl-tool id, content null": openai_body("follow_object", '{"object_class":"sports ball"}',
                                                        call_id="chatcmpl-tool-3a25abfa70e041c8"),
    "llama.cpp: arguments an object": openai_body("follow_object", {"object_class": "sports ball"}),
    "ollama native: top-level message, no id/type, object": ollama_body("follow_object",
                                                                        {"object_class": "sports ball"}),
    "missing id and type": json.dumps({"choices": [{"message": {"tool_calls": [
        {"function": {"name": "follow_object", "arguments": '{"object_class": "sports ball"}'}}]}}]}),
    "call in content: name/arguments": content_body('{"name": "follow_object", "arguments": '
                                                    '{"object_class": "sports ball"}}'),
    "call in content: Llama 3.1 name/parameters": content_body('{"name": "follow_object", "parameters": '
                                                               '{"object_class": "sports ball"}}'),
    "call in content: function/parameters": content_body('{"function": "follow_object", "parameters": '
                                                         '{"object_class": "sports ball"}}'),
    "call in content: fenced after a think block": content_body(
        '<think>They want me to {follow} it.</think>\nSure!\n```json\n{"name": "follow_object", '
        '"arguments": {"object_class": "sports ball"}}\n```'),
    "call in content: Hermes tags, vLLM's empty tool_calls": content_body(
        '<tool_call>\n{"name": "follow_object", "arguments": {"object_class": "sports ball"}}\n</tool_call>',
        tool_calls=[]),
    "call in content: a list of calls": content_body(
        '[{"name": "follow_object", "arguments": {"object_class": "sports ball"}}]'),
    "content parts": content_body([{"type": "text", "text": '{"name": "follow_object", "arguments": '
                                                           '{"object_class": "sports ball"}}'}]),
    "arguments string with surrounding whitespace":
        openai_body("follow_object", ' {"object_class": "sports ball"} '),
    "deprecated function_call": json.dumps({"choices": [{"message": {"content": None, "function_call": {
        "name": "follow_object", "arguments": '{"object_class": "sports ball"}'}}}]}),
}


@pytest.mark.parametrize("shape", list(ACCEPTED_SHAPES))
def test_every_server_shape_gives_the_same_accepted_call(whitelist, shape):
    verdict = judge(whitelist, ACCEPTED_SHAPES[shape])
    assert verdict.accepted, verdict.reason
    assert verdict.call.name == "follow_object"
    assert verdict.call.arguments == {"object_class": "sports ball"}


def test_where_the_call_came_from_is_kept(whitelist):
    structured = judge(whitelist, openai_body("stop", "{}"))
    assert structured.call.source == "tool_calls" and structured.call.id == "call_abc123"
    in_content = judge(whitelist, content_body('{"name": "stop", "arguments": {}}'))
    assert in_content.accepted and in_content.call.source == "content" and in_content.call.id == ""
    assert any("content" in n for n in in_content.notes)
    no_id = judge(whitelist, ollama_body("stop", {}))
    assert no_id.accepted and no_id.call.id == ""


@pytest.mark.parametrize("arguments", ["{}", "", None, {}])
def test_stop_without_arguments_in_every_spelling(whitelist, arguments):
    verdict = judge(whitelist, openai_body("stop", arguments))
    assert verdict.accepted, verdict.reason
    assert verdict.call.arguments == {}


def test_several_calls_take_the_first_and_say_so(whitelist):
    body = openai_body("stop", "{}", extra_calls=[
        {"id": "call_2", "type": "function", "function": {"name": "find_object",
                                                          "arguments": '{"description": "red ball"}'}}])
    verdict = judge(whitelist, body)
    assert verdict.accepted and verdict.call.name == "stop"
    assert any("2 calls" in n and "first (stop)" in n for n in verdict.notes)


def test_several_calls_the_first_refused_is_not_rescued_by_the_second(whitelist):
    body = openai_body("launch_rocket", "{}", extra_calls=[
        {"id": "call_2", "type": "function", "function": {"name": "stop", "arguments": "{}"}}])
    verdict = judge(whitelist, body)
    assert not verdict.accepted and "unknown function 'launch_rocket'" in verdict.reason


def test_no_call_at_all_returns_the_text_and_moves_nothing(whitelist):
    verdict = judge(whitelist, content_body("I'm sorry, I can't fetch drinks."))
    assert not verdict.accepted and verdict.call is None
    assert verdict.text == "I'm sorry, I can't fetch drinks."
    assert "no tool call" in verdict.reason


def test_json_in_content_that_is_not_a_call_is_text(whitelist):
    verdict = judge(whitelist, content_body('Here: {"answer": "no", "confidence": 0.9}'))
    assert not verdict.accepted and verdict.call is None and "no tool call" in verdict.reason


# --------------------------------------------------------------------------- rejections, each with a reason

REJECTIONS = {
    "unknown function": (openai_body("fetch_item", '{"item": "beer"}'), "unknown function 'fetch_item'"),
    "empty function name": (openai_body("", "{}"), "unknown function ''"),
    "function name not a string": (openai_body(42, "{}"), "not a string"),
    "extra argument": (openai_body("find_object", '{"description": "red ball", "speed": 3}'),
                       "Additional properties are not allowed ('speed' was unexpected)"),
    "extra argument on stop": (openai_body("stop", '{"force": true}'), "'force' was unexpected"),
    "missing argument": (openai_body("find_object", "{}"), "'description' is a required property"),
    "outside the enum": (openai_body("follow_object", '{"object_class": "ghost"}'), "'ghost' is not one of"),
    "wrong type": (openai_body("find_object", '{"description": 7}'), "7 is not of type 'string'"),
    "wrong type: null": (openai_body("follow_object", '{"object_class": null}'), "None is not of type 'string'"),
    "arguments not an object": (openai_body("find_object", '["red ball"]'), "is not of type 'object'"),
    "empty description": (openai_body("find_object", '{"description": ""}'), "description"),
    "blank description": (openai_body("find_object", '{"description": "   "}'), "does not match"),
    "too long description": (openai_body("find_object", json.dumps({"description": "x" * 201})), "is too long"),
    "malformed JSON arguments": (openai_body("find_object", '{"description": "red ball"'), "malformed JSON"),
    "arguments that are prose": (openai_body("stop", "now please"), "malformed JSON"),
    "deeply nested arguments": (openai_body("stop", "[" * 50 + "]" * 50), "nested deeper"),
    "malformed call in content": (content_body('<tool_call>{"name": "stop", "arguments": {</tool_call>'),
                                  "could not be read"),
    "body not JSON": ("<html>502 Bad Gateway</html>", "not JSON"),
    "body not a chat completion": (json.dumps({"object": "list", "data": []}), "not a chat completion"),
    "body a list": ("[]", "not a chat completion"),
    "unavailable tool (go_back_to without memory)": (
        openai_body("go_back_to", '{"description": "red ball"}'), "no spatial memory is configured"),
}


@pytest.mark.parametrize("case", list(REJECTIONS))
def test_every_bad_call_is_refused_with_a_reason_never_raised(case, caplog):
    body, expected = REJECTIONS[case]
    memory = case != "unavailable tool (go_back_to without memory)"
    whitelist = ToolWhitelist(commander_tools(SIM_CLASSES, memory_available=memory))
    with caplog.at_level("WARNING", logger="perception.llm"):
        verdict = judge(whitelist, body)
    assert isinstance(verdict, ToolVerdict)
    assert not verdict.accepted
    assert expected in verdict.reason, verdict.reason
    assert any("refused" in r.message for r in caplog.records)  # logged


def test_the_enum_is_the_loaded_detectors_classes():
    dog = openai_body("follow_object", '{"object_class": "dog"}')
    with_sim_model = judge(ToolWhitelist(commander_tools(SIM_CLASSES, False)), dog)
    with_coco_model = judge(ToolWhitelist(commander_tools(COCO_SOME, False)), dog)
    assert not with_sim_model.accepted and "'dog' is not one of" in with_sim_model.reason
    assert with_coco_model.accepted


def test_a_detector_without_classes_can_follow_nothing():
    verdict = judge(ToolWhitelist(commander_tools([], False)), openai_body("follow_object",
                                                                           '{"object_class": "sports ball"}'))
    assert not verdict.accepted


def test_unavailable_tools_are_not_offered():
    offered = [d["function"]["name"] for d in ToolWhitelist(commander_tools(SIM_CLASSES, False)).definitions()]
    assert offered == ["find_object", "follow_object", "stop"]
    with_memory = ToolWhitelist(commander_tools(SIM_CLASSES, True)).definitions()
    assert [d["function"]["name"] for d in with_memory] == ["find_object", "follow_object", "go_back_to", "stop"]
    for definition in with_memory:
        assert definition["type"] == "function"
        assert definition["function"]["parameters"]["additionalProperties"] is False


def test_bad_tool_definitions_fail_at_construction():
    with pytest.raises(Exception):
        ToolSpec("x", "bad schema", {"type": "no-such-type"})
    with pytest.raises(ValueError):
        ToolSpec("two words", "bad name", {"type": "object"})
    spec = ToolSpec("stop", "stop", {"type": "object"})
    with pytest.raises(ValueError, match="duplicate"):
        ToolWhitelist([spec, spec])


@pytest.mark.parametrize("raw, expected, bad", [
    ('{"a": 1}', {"a": 1}, False), ({"a": 1}, {"a": 1}, False), ("", {}, False), (None, {}, False),
    ('{"a": ', None, True), ("x" * 20000, None, True), ('{"n": ' + "9" * 5000 + "}", None, True),
])
def test_decode_arguments_is_bounded(raw, expected, bad):
    value, problem = decode_arguments(raw)
    assert bool(problem) == bad
    if not bad:
        assert value == expected


def test_huge_or_deep_bodies_are_refused_without_an_exception(whitelist):
    assert not judge(whitelist, "x" * (2 * 1024 * 1024)).accepted
    deep = content_body("[" * 5000 + "]" * 5000)
    verdict = judge(whitelist, deep)
    assert not verdict.accepted and verdict.call is None


def test_signature_and_dicts_are_printable():
    call = ToolCall("find_object", {"description": "red ball"}, id="c1")
    assert call.signature() == 'find_object({"description": "red ball"})'
    assert json.dumps(call.to_dict()) and json.dumps(ToolVerdict(True, call, "ok").to_dict())


# --------------------------------------------------------------------------- the client

class ScriptedBackend:
    name = "scripted"

    def __init__(self, body=None, error=None):
        self.body, self.error, self.payloads = body, error, []

    def complete(self, payload):
        self.payloads.append(payload)
        if self.error:
            raise LlmUnavailable(self.error)
        return self.body


def test_the_request_carries_tools_auto_and_temperature_zero(whitelist):
    backend = ScriptedBackend(openai_body("stop", "{}"))
    verdict = ToolCallClient(backend).ask("stop right there", whitelist)
    assert verdict.accepted
    payload = backend.payloads[0]
    assert payload["tool_choice"] == "auto" and payload["temperature"] == 0
    assert payload["messages"][-1] == {"role": "user", "content": "stop right there"}
    assert [t["function"]["name"] for t in payload["tools"]] == ["find_object", "follow_object", "go_back_to", "stop"]


def test_an_unreachable_model_is_a_refusal_not_an_exception(whitelist):
    verdict = ToolCallClient(ScriptedBackend(error="cannot reach http://x")).ask("follow the ball", whitelist)
    assert not verdict.accepted and verdict.unavailable and "cannot reach" in verdict.reason


def test_an_empty_request_is_not_sent(whitelist):
    backend = ScriptedBackend(openai_body("stop", "{}"))
    assert not ToolCallClient(backend).ask("   ", whitelist).accepted
    assert backend.payloads == []


def test_settings_from_the_environment(monkeypatch):
    monkeypatch.delenv("TREEHOUND_LLM_URL", raising=False)
    monkeypatch.delenv("OPENAI_BASE_URL", raising=False)
    with pytest.raises(ValueError, match="no LLM URL"):
        OpenAILlmSettings.from_env()
    monkeypatch.setenv("OPENAI_BASE_URL", "http://fallback:1/v1")
    monkeypatch.setenv("TREEHOUND_LLM_URL", "http://llm:8000/v1")
    monkeypatch.setenv("TREEHOUND_LLM_MODEL", "Qwen/Qwen2.5-7B-Instruct")
    monkeypatch.setenv("OPENAI_API_KEY", "k")
    settings = OpenAILlmSettings.from_env()
    assert (settings.base_url, settings.model, settings.api_key) == ("http://llm:8000/v1",
                                                                     "Qwen/Qwen2.5-7B-Instruct", "k")
    with pytest.raises(ValueError, match="model name is empty"):
        OpenAILlmSettings(base_url="http://x/v1", model="")
    with pytest.raises(ValueError, match="http"):
        OpenAILlmSettings(base_url="ftp://x", model="m")

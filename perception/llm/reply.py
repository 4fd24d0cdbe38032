"""A chat-completion reply read into the tool calls it holds, whatever the server's shape.

Why: the reply is untrusted input from a network peer, and servers that call themselves
compatible disagree on where a call goes and how its arguments are spelled. Reading it is
one bounded, never-raising step, kept apart from judging it (``perception.llm.whitelist``).

"Compatible" servers answer a tool call in different shapes, all accepted:

* OpenAI and vLLM: ``choices[0].message.tool_calls[i] = {"id", "type": "function",
  "function": {"name", "arguments": "<JSON string>"}}``, ``content`` null or ``""``.
* Ollama's native ``/api/chat``: a top-level ``message`` (no ``choices``) whose tool calls
  have no ``id`` or ``type`` and ``arguments`` as a JSON *object*; llama.cpp's server
  returns objects too in some versions (ggml-org/llama.cpp#20198).
* A call written as JSON in ``content`` instead (a server started without a tool-call
  parser, or a model that ignored its template): ``{"name": ..., "arguments": ...}``,
  Llama 3.1's ``{"name": ..., "parameters": ...}``, ``{"function": ..., "parameters": ...}``,
  Hermes/Qwen ``<tool_call>{...}</tool_call>``, fenced, or after a ``<think>`` block. It is
  found with the bounded extractor of ``perception.vlm.extract``.
* Several calls: the first is taken, and the verdict's notes say so.
* No call at all: the text answer is returned to show; nothing moves.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any, Mapping, Optional

from perception.vlm.extract import bracket_structure, extract, no_json_reason, value_depth

#: Bytes of a server reply read at most.
MAX_REPLY_BYTES = 1024 * 1024
#: A call's ``arguments`` longer than this is refused unread (ours are tens of characters).
MAX_ARGUMENT_CHARS = 16 * 1024
#: Nesting depth allowed inside ``arguments`` (ours are flat objects).
MAX_ARGUMENT_DEPTH = 8
#: Characters of the model's text answer kept in a verdict.
MAX_TEXT_CHARS = 2000


@dataclass(frozen=True)
class ToolCall:
    """A function call as the server returned it (not yet validated).

    Args:
        name: the function name (whatever the model wrote).
        arguments: the decoded arguments (a dict when well-formed), or the raw value.
        id: the call id, ``""`` when the server sent none (Ollama).
        source: ``"tool_calls"`` (the structured field) or ``"content"`` (JSON in the text).
        problem: why the arguments could not be decoded (``""`` when they could).
    """

    name: str
    arguments: Any
    id: str = ""
    source: str = "tool_calls"
    problem: str = ""

    def signature(self) -> str:
        """``name({"key": value})`` for people and logs."""
        try:
            args = json.dumps(self.arguments, sort_keys=True, ensure_ascii=False)
        except (TypeError, ValueError):
            args = repr(self.arguments)
        return f"{self.name}({args})"

    def to_dict(self) -> dict:
        return {"name": self.name, "arguments": self.arguments, "id": self.id, "source": self.source}


@dataclass(frozen=True)
class ParsedReply:
    """What a chat-completion body contained: the calls found, the text, notes.

    Args:
        calls: every call found, in order.
        text: the model's text answer (reasoning blocks removed), bounded.
        notes: how the calls were found (e.g. ``"tool call read from content"``).
        problem: why the body could not be read at all (``""`` when it could).
    """

    calls: tuple[ToolCall, ...] = ()
    text: str = ""
    notes: tuple[str, ...] = ()
    problem: str = ""


def decode_arguments(raw: Any) -> tuple[Any, str]:
    """``(arguments, problem)`` of a call's ``arguments`` field, as any server sends it.

    A JSON string (OpenAI, vLLM) is decoded; an object (Ollama, llama.cpp) is taken as is;
    missing, ``null`` or ``""`` is ``{}`` (servers send these for functions without
    arguments). Anything else, or a string that is not one JSON object, is a problem.
    Bounded: a long or deep value is refused, never decoded into a ``RecursionError``.
    """
    if raw is None or (isinstance(raw, str) and not raw.strip()):
        return {}, ""
    if isinstance(raw, str):
        text = raw.strip()
        if len(text) > MAX_ARGUMENT_CHARS:
            return raw[:200], f"malformed JSON arguments (longer than {MAX_ARGUMENT_CHARS} characters)"
        deepest, _ = bracket_structure(text, MAX_ARGUMENT_DEPTH)
        if deepest > MAX_ARGUMENT_DEPTH:
            return raw[:200], f"malformed JSON arguments (nested deeper than {MAX_ARGUMENT_DEPTH} levels)"
        try:
            raw = json.loads(text)
        except (ValueError, RecursionError):  # JSONDecodeError, and int() refusing thousands of digits
            return raw[:200], f"malformed JSON arguments (not parseable: {text[:60]!r})"
    if isinstance(raw, (dict, list)) and value_depth(raw, MAX_ARGUMENT_DEPTH) > MAX_ARGUMENT_DEPTH:
        return {}, f"malformed JSON arguments (nested deeper than {MAX_ARGUMENT_DEPTH} levels)"
    return raw, ""


#: The keys of a call written as JSON in content (anything else there is not a call).
_CALL_KEYS = frozenset({"name", "arguments", "parameters", "id", "type"})


def _call_from_entry(entry: Any, source: str) -> Optional[ToolCall]:
    """A call from one ``tool_calls`` entry or one JSON object found in content, else ``None``.

    Reads ``{"function": {"name", "arguments"}}`` (OpenAI, Ollama), ``{"name", "arguments"}``,
    ``{"name", "parameters"}`` (Llama 3.1) and ``{"function": "<name>", "parameters"|"arguments"}``.
    Other spellings are not guessed at: an object in content with other keys is not a call.
    """
    if not isinstance(entry, dict):
        return None
    call_id = entry.get("id") if isinstance(entry.get("id"), str) else ""
    function = entry.get("function")
    if isinstance(function, dict):
        name, raw = function.get("name"), function.get("arguments", function.get("parameters"))
    elif isinstance(function, str):
        name, raw = function, entry.get("parameters", entry.get("arguments"))
    elif "name" in entry and (source == "tool_calls" or set(entry) <= _CALL_KEYS):
        name, raw = entry.get("name"), entry.get("arguments", entry.get("parameters"))
    else:
        return None
    if not isinstance(name, str):
        return ToolCall(name=repr(name)[:80], arguments=raw, id=call_id, source=source,
                        problem="the call's function name is not a string")
    arguments, problem = decode_arguments(raw)
    return ToolCall(name=name.strip(), arguments=arguments, id=call_id, source=source, problem=problem)


def _content_text(content: Any) -> str:
    if isinstance(content, str):
        return content
    if isinstance(content, list):  # content parts
        return "".join(p.get("text", "") for p in content if isinstance(p, dict) and isinstance(p.get("text"), str))
    return ""


def parse_reply(body: "str | bytes | Mapping[str, Any]") -> ParsedReply:
    """Reads a chat-completion body into the calls it contains. Never raises.

    Args:
        body: the HTTP body as text (or bytes), or already decoded.

    Returns:
        A :class:`ParsedReply`; ``problem`` is set when the body is not a chat completion.
    """
    if isinstance(body, bytes):
        body = body.decode("utf-8", errors="replace")
    if isinstance(body, str):
        if len(body) > MAX_REPLY_BYTES:
            return ParsedReply(problem=f"the reply is larger than {MAX_REPLY_BYTES} bytes")
        try:
            body = json.loads(body)
        except (ValueError, RecursionError):
            return ParsedReply(problem="the reply is not JSON (not a chat completion)")
    if not isinstance(body, Mapping):
        return ParsedReply(problem="the reply is not a chat completion (not a JSON object)")
    message: Any = None
    choices = body.get("choices")
    if isinstance(choices, list) and choices and isinstance(choices[0], Mapping):
        message = choices[0].get("message")
    elif isinstance(body.get("message"), Mapping):  # Ollama's native /api/chat
        message = body["message"]
    if not isinstance(message, Mapping):
        return ParsedReply(problem="the reply is not a chat completion (no choices[0].message)")
    notes: list[str] = []
    calls: list[ToolCall] = []
    raw_calls = message.get("tool_calls")
    if isinstance(raw_calls, list):
        for entry in raw_calls[:16]:
            call = _call_from_entry(entry, "tool_calls")
            if call is None:
                notes.append("a tool_calls entry without a function was ignored")
            else:
                calls.append(call)
    if not calls and isinstance(message.get("function_call"), Mapping):  # the deprecated single call
        call = _call_from_entry({"function": message["function_call"]}, "tool_calls")
        if call is not None:
            calls.append(call)
            notes.append("tool call read from the deprecated function_call field")
    found = extract(_content_text(message.get("content")))
    text = found.text.strip()
    if not calls:
        for value in found.values:
            entries = value if isinstance(value, list) else value.get("tool_calls", [value]) \
                if isinstance(value, dict) else []
            for entry in entries if isinstance(entries, list) else []:
                call = _call_from_entry(entry, "content")
                if call is not None:
                    calls.append(call)
        if calls:
            notes.append("tool call read from the message content (the server returned no tool_calls)")
        elif text and (found.problem or found.truncated or found.malformed) and '"name"' in text:
            return ParsedReply(text=text[:MAX_TEXT_CHARS], notes=tuple(notes),
                               problem=f"a tool call in the content could not be read: {no_json_reason(found)}")
    if len(calls) > 1:
        notes.append(f"the model made {len(calls)} calls; only the first ({calls[0].name}) is considered")
    return ParsedReply(calls=tuple(calls), text=text[:MAX_TEXT_CHARS], notes=tuple(notes))

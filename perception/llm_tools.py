"""A language model that may only *select* a whitelisted function: the tool-call client.

Why: a person says "follow the ball", not ``find_object(query=..., base_class=...)``. A chat
model with *tools* turns the sentence into a function call, but its reply is untrusted input
from a network peer, and a robot moves on it. So the safety chain is: the model selects
among whitelisted functions; this module parses what the server returned and validates the
name and every argument against the tool's JSON Schema (``jsonschema``:
``additionalProperties: false``, enums, types, required); only an accepted
:class:`ToolVerdict` is ever turned into a mission tree (``trees.commander``), and the tree
is what drives. The model never reaches an actuator. Nothing here raises on a bad reply: a
malformed or unexpected answer is a rejected verdict with a reason, logged.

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
  found with the bounded extractor of ``perception.vlm_extract``.
* Several calls: the first is taken, and the verdict's notes say so.
* No call at all: the text answer is returned to show; nothing moves.

Settings come from the environment, like the VLM's: ``TREEHOUND_LLM_URL`` (or
``OPENAI_BASE_URL``), ``TREEHOUND_LLM_MODEL`` (or ``OPENAI_MODEL``), ``OPENAI_API_KEY``
(optional). The wall-clock timeout here is the HTTP client's network timeout (the one
wall-clock exception of the house rules).

The call is synchronous: it is made once, before the mission tree exists (``treehound
ask``), so no tick waits on it. A commander that listens during a mission would submit it
on a worker thread and poll, as the VLM client does.
"""

from __future__ import annotations

import http.client
import json
import logging
import os
import urllib.error
import urllib.request
from dataclasses import dataclass
from typing import Any, Mapping, Optional, Protocol, Sequence

import jsonschema

from perception.chat_server import check_chat_server
from perception.vlm_extract import bracket_structure, extract, no_json_reason, value_depth
from perception.vlm_openai import TOKEN_PARAMS, refuses_token_param

log = logging.getLogger(__name__)

#: Bytes of a server reply read at most.
MAX_REPLY_BYTES = 1024 * 1024
#: A call's ``arguments`` longer than this is refused unread (ours are tens of characters).
MAX_ARGUMENT_CHARS = 16 * 1024
#: Nesting depth allowed inside ``arguments`` (ours are flat objects).
MAX_ARGUMENT_DEPTH = 8
#: Characters of the model's text answer kept in a verdict.
MAX_TEXT_CHARS = 2000

SYSTEM_PROMPT = ("You command a mobile robot. Answer each request by calling exactly one of the tools. "
                 "If no tool fits, call stop or answer in one short sentence.")


class LlmUnavailable(RuntimeError):
    """The language model could not be asked (unreachable, refused, HTTP error, closed)."""


# --------------------------------------------------------------------------- value types

@dataclass(frozen=True)
class ToolSpec:
    """One whitelisted function: its name, what it does, the JSON Schema of its arguments.

    Args:
        name: the function name the model must use.
        description: what the function does, for the model.
        parameters: JSON Schema of the arguments object (checked against the meta-schema).
        unavailable: when non-empty, the tool is known but refused with this reason (and
            not offered to the model), e.g. ``go_back_to`` without a spatial memory.
    """

    name: str
    description: str
    parameters: Mapping[str, Any]
    unavailable: str = ""

    def __post_init__(self) -> None:
        if not self.name or not self.name.replace("_", "").isalnum():
            raise ValueError(f"tool name must be a non-empty identifier, got {self.name!r}")
        jsonschema.Draft202012Validator.check_schema(dict(self.parameters))

    def definition(self) -> dict:
        """The OpenAI ``tools`` entry: ``{"type": "function", "function": {...}}``."""
        return {"type": "function", "function": {"name": self.name, "description": self.description,
                                                 "parameters": dict(self.parameters)}}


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


@dataclass(frozen=True)
class ToolVerdict:
    """The validator's decision on a reply. Only ``accepted`` verdicts ever become motion.

    Args:
        accepted: the call is whitelisted and its arguments match the tool's schema.
        call: the call considered (the first one), or ``None`` when there was none.
        reason: why it was accepted or rejected, in words.
        notes: what else is worth knowing (several calls, call read from content, ...).
        text: the model's text answer, to show a person (never acted on).
        unavailable: the model could not be asked at all (server down, HTTP error).
    """

    accepted: bool
    call: Optional[ToolCall]
    reason: str
    notes: tuple[str, ...] = ()
    text: str = ""
    unavailable: bool = False

    def to_dict(self) -> dict:
        return {"accepted": self.accepted, "reason": self.reason, "notes": list(self.notes), "text": self.text,
                "unavailable": self.unavailable}


# --------------------------------------------------------------------------- parsing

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


# --------------------------------------------------------------------------- validation

def _schema_reason(error: jsonschema.ValidationError) -> str:
    where = "/".join(str(p) for p in error.absolute_path)
    message = error.message if len(error.message) <= 240 else error.message[:237] + "..."
    return f"{where}: {message}" if where else message


class ToolWhitelist:
    """The functions a model may select, each with the JSON Schema of its arguments.

    Args:
        tools: the whitelisted tools (names unique).
    """

    def __init__(self, tools: Sequence[ToolSpec]) -> None:
        names = [t.name for t in tools]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"duplicate tool name(s): {', '.join(duplicates)}")
        self.tools = {t.name: t for t in tools}
        self._validators = {t.name: jsonschema.Draft202012Validator(dict(t.parameters)) for t in tools}

    @property
    def offered(self) -> list[ToolSpec]:
        """The tools offered to the model (the unavailable ones are not)."""
        return [t for t in self.tools.values() if not t.unavailable]

    def definitions(self) -> list[dict]:
        """The request's ``tools`` list."""
        return [t.definition() for t in self.offered]

    def check(self, call: ToolCall) -> str:
        """Why ``call`` is refused, or ``""`` when it is whitelisted and well-formed."""
        if call.problem:
            return f"{call.name}: {call.problem}"
        tool = self.tools.get(call.name)
        if tool is None:
            return (f"unknown function {call.name[:80]!r} (allowed: {', '.join(t.name for t in self.offered)})")
        if tool.unavailable:
            return f"{call.name} is not available: {tool.unavailable}"
        errors = sorted(self._validators[call.name].iter_errors(call.arguments),
                        key=lambda e: (list(e.absolute_path), e.validator != "additionalProperties"))
        if errors:
            best = jsonschema.exceptions.best_match(errors)
            return f"{call.name}: bad arguments: {_schema_reason(best)}"
        return ""

    def judge(self, reply: ParsedReply) -> ToolVerdict:
        """The verdict on a parsed reply: the first call, validated. Logged when refused."""
        if reply.problem:
            verdict = ToolVerdict(False, None, reply.problem, reply.notes, reply.text)
        elif not reply.calls:
            verdict = ToolVerdict(False, None, "no tool call: the model answered in text (nothing moves)",
                                  reply.notes, reply.text)
        else:
            call = reply.calls[0]
            refusal = self.check(call)
            if refusal:
                verdict = ToolVerdict(False, call, refusal, reply.notes, reply.text)
            else:
                verdict = ToolVerdict(True, call, f"{call.name} is whitelisted and its arguments "
                                                  "match its schema", reply.notes, reply.text)
        if not verdict.accepted:
            log.warning("tool call refused: %s%s", verdict.reason,
                        f" (call {verdict.call.signature()})" if verdict.call else "")
        return verdict


# --------------------------------------------------------------------------- backends

class ToolsBackend(Protocol):
    """Where a chat-completions request goes: an HTTP server, or the simulated LLM.

    ``complete`` returns the raw response body, so the same parser reads every backend.
    """

    name: str

    def complete(self, payload: Mapping[str, Any]) -> str:
        """Sends one request body; returns the response body text. Raises :class:`LlmUnavailable`."""
        ...


@dataclass(frozen=True)
class OpenAILlmSettings:
    """Where and how to reach an OpenAI-compatible chat server with tools.

    Args:
        base_url: e.g. ``http://localhost:8000/v1`` (``/chat/completions`` is appended).
        model: the served model's name.
        api_key: bearer token, if the server wants one.
        timeout_s: wall-clock network timeout of one HTTP attempt.
        retries: extra attempts after a connection error or a 5xx answer.
        max_tokens: cap on the answer length.
    """

    base_url: str
    model: str
    api_key: str = ""
    timeout_s: float = 30.0
    retries: int = 1
    max_tokens: int = 256

    def __post_init__(self) -> None:
        check_chat_server("LLM", self.base_url, self.model, self.timeout_s, self.retries, self.max_tokens)

    @staticmethod
    def from_env(base_url: Optional[str] = None, model: Optional[str] = None, **overrides) -> "OpenAILlmSettings":
        """Settings from arguments, else the environment."""
        env = os.environ
        url = base_url or env.get("TREEHOUND_LLM_URL") or env.get("OPENAI_BASE_URL") or ""
        name = model or env.get("TREEHOUND_LLM_MODEL") or env.get("OPENAI_MODEL") or ""
        if not url:
            raise ValueError("no LLM URL: set TREEHOUND_LLM_URL (or OPENAI_BASE_URL) or pass --llm-url")
        return OpenAILlmSettings(base_url=url, model=name, api_key=env.get("OPENAI_API_KEY", ""), **overrides)


class OpenAIToolsBackend:
    """``POST {base_url}/chat/completions`` with urllib; bounded retries, a network timeout.

    The token cap goes as ``max_tokens``; a refusal that names it (OpenAI's newer models)
    switches to ``max_completion_tokens`` once and resends.

    Args:
        settings: server, model and limits.

    Attributes:
        http_calls: HTTP requests made.
        token_param: the name the token cap is sent under now.
    """

    name = "openai"

    def __init__(self, settings: OpenAILlmSettings) -> None:
        self.settings = settings
        self.http_calls = 0
        self.token_param = TOKEN_PARAMS[0]
        self._switched = False

    @property
    def model(self) -> str:
        return self.settings.model

    def _post(self, payload: bytes) -> tuple[int, str]:
        url = self.settings.base_url.rstrip("/") + "/chat/completions"
        headers = {"Content-Type": "application/json"}
        if self.settings.api_key:
            headers["Authorization"] = f"Bearer {self.settings.api_key}"
        request = urllib.request.Request(url, data=payload, headers=headers, method="POST")
        self.http_calls += 1
        try:
            with urllib.request.urlopen(request, timeout=self.settings.timeout_s) as response:
                data = response.read(MAX_REPLY_BYTES + 1)
                if len(data) > MAX_REPLY_BYTES:
                    raise LlmUnavailable(f"the server's reply is larger than {MAX_REPLY_BYTES} bytes")
                return response.status, data.decode("utf-8", errors="replace")
        except urllib.error.HTTPError as error:
            return error.code, error.read(65536).decode("utf-8", errors="replace")

    def complete(self, payload: Mapping[str, Any]) -> str:
        tries = 1 + self.settings.retries
        last_error = "no attempt made"
        while tries > 0:
            body = dict(payload)
            body["model"] = self.settings.model
            cap = body.pop("max_tokens", self.settings.max_tokens)
            body[self.token_param] = cap
            try:
                status, text = self._post(json.dumps(body).encode("utf-8"))
            except (urllib.error.URLError, OSError, TimeoutError, http.client.HTTPException) as error:
                last_error = f"cannot reach {self.settings.base_url}: {getattr(error, 'reason', error)}"
                tries -= 1
                continue
            if status != 200 and not self._switched and refuses_token_param(status, text, self.token_param):
                self.token_param = TOKEN_PARAMS[1 - TOKEN_PARAMS.index(self.token_param)]
                self._switched = True
                continue
            if status >= 500:
                last_error = f"HTTP {status} from the LLM server"
                tries -= 1
                continue
            if status != 200:
                raise LlmUnavailable(f"HTTP {status} from the LLM server: {text[:200]}")
            return text
        raise LlmUnavailable(last_error)


# --------------------------------------------------------------------------- the client

class ToolCallClient:
    """Asks a model to turn a sentence into one whitelisted call, and judges the answer.

    Args:
        backend: where requests go (:class:`OpenAIToolsBackend`, or ``sim.sim_llm.SimulatedLlm``).
        system_prompt: the system message.
        max_tokens: cap on the answer length.
    """

    def __init__(self, backend: ToolsBackend, system_prompt: str = SYSTEM_PROMPT, max_tokens: int = 256) -> None:
        self.backend = backend
        self.system_prompt = system_prompt
        self.max_tokens = max_tokens
        self.calls = 0

    def payload(self, sentence: str, whitelist: ToolWhitelist) -> dict:
        """The chat-completions request body for ``sentence`` (``model`` is the backend's to set)."""
        return {
            "messages": [{"role": "system", "content": self.system_prompt},
                         {"role": "user", "content": sentence}],
            "tools": whitelist.definitions(),
            "tool_choice": "auto",
            "temperature": 0,
            "max_tokens": self.max_tokens,
        }

    def ask(self, sentence: str, whitelist: ToolWhitelist) -> ToolVerdict:
        """The verdict on what the model makes of ``sentence``. Never raises.

        A backend that cannot be reached gives a rejected verdict with ``unavailable`` set
        (the robot stays stopped either way).
        """
        self.calls += 1
        if not isinstance(sentence, str) or not sentence.strip():
            return ToolVerdict(False, None, "empty request")
        try:
            body = self.backend.complete(self.payload(sentence, whitelist))
        except LlmUnavailable as error:
            log.warning("LLM unavailable: %s", error)
            return ToolVerdict(False, None, f"LLM unavailable: {error}", unavailable=True)
        return whitelist.judge(parse_reply(body))


__all__ = ["LlmUnavailable", "ToolSpec", "ToolCall", "ParsedReply", "ToolVerdict", "ToolWhitelist",
           "decode_arguments", "parse_reply", "ToolsBackend", "OpenAILlmSettings", "OpenAIToolsBackend",
           "ToolCallClient", "SYSTEM_PROMPT"]

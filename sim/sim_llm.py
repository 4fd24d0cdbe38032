"""The simulated LLM: plain requests to tool calls, in real servers' wire shapes (SIMULATION).

Why: the commander's safety chain (parse, whitelist, schema, dispatch) must be testable
deterministically, including the ways real servers and models get tool calls wrong. This is
not a model: a few documented phrase rules map a request to a call, and the answer is
written as the raw HTTP body a real server would send, so the same parser
(``perception.llm.reply.parse_reply``) reads it in every test.

The rules, first match wins (case and punctuation ignored):

* "stop", "halt", "freeze", "stand still", "don't move", ... -> ``stop()``
* "go back to X", "return to X" -> ``go_back_to(description=X)``
* "follow X", "chase X", "track X", "go after X" -> ``follow_object(object_class=C)``, where C
  is the COCO class X names by ``perception.vocabulary`` ("the ball" -> ``sports ball``), else
  X's head noun ("the ghost in the room" -> ``ghost``), which the enum will refuse, as a real
  model that ignored the enum would be refused.
* "go to X", "find X", "look for X", "where is X", ... -> ``find_object(description=X)``
* "bring", "fetch", "grab", "get me", ... -> ``fetch_item(item=..., place=...)``: a tool that
  does not exist (small models invent them); the whitelist refuses it.
* anything else -> a text answer and no call.

Wire shapes (``server``): ``openai`` (``arguments`` a JSON string, ``call_...`` ids), ``vllm``
(string, ``chatcmpl-tool-...`` ids, ``content: null``), ``ollama`` (native ``/api/chat``: a
top-level ``message``, ``arguments`` an object, no ``id``/``type``), ``llamacpp``
(``arguments`` an object). With probability ``quirk_rate`` per answer (seeded) a call comes
in one of the :data:`QUIRKS` instead: JSON in ``content`` (three spellings, fenced after a
``<think>`` block, Hermes ``<tool_call>`` tags), several calls, no ids, the argument shape
flipped, or malformed JSON arguments (the only quirk the validator must refuse).
"""

from __future__ import annotations

import json
import re
from typing import Any, Mapping, Optional

import numpy as np

from perception.params import require_fraction
from perception.vocabulary import SYNONYMS, detector_class_for

SERVERS = ("openai", "vllm", "ollama", "llamacpp")
QUIRKS = ("content_json", "content_llama", "content_function", "content_fenced_think", "hermes", "several",
          "no_id", "args_flipped", "malformed")
#: What the simulated LLM says when no tool fits.
TEXT_ANSWER = "Sorry, I can't do that. I can find, follow or go back to an object, or stop."

_STOP = re.compile(r"\b(stop|halt|freeze|stand still|don ?t move|do not move|hold still|stay there|stay put)\b")
_BACK = re.compile(r"\b(?:go back to|come back to|return to|head back to|get back to)\s+(.+)")
_FOLLOW = re.compile(r"\b(?:follow|chase|track|go after|run after|come after)\s+(.+)")
_FIND = re.compile(r"\b(?:go to|drive to|walk to|head to|move to|get to|find|look for|search for|locate|"
                   r"approach|where is|where s)\s+(.+)")
_FETCH = re.compile(r"\b(?:bring|fetch|grab|carry|get me|pick up)\b\s*(?:me\s+)?(.*)")
_DETERMINERS = {"the", "a", "an", "my", "your", "our", "his", "her", "their", "that", "this", "some", "any"}
_POLITE = {"please", "now", "thanks", "quickly"}
_CUT = re.compile(r"\b(?:in|on|at|from|near|by|under|behind|with|inside|over|please|for me|now|again)\b")


def _words(text: str) -> str:
    return " ".join(re.findall(r"[a-z0-9]+", text.lower().replace("'", "")))


def noun_phrase(text: str) -> str:
    """The object a request names: leading determiners dropped ("the red ball" -> "red ball")."""
    words = _words(text).split()
    while words and words[0] in _DETERMINERS:
        words.pop(0)
    while words and words[-1] in _POLITE:
        words.pop()
    return " ".join(words)


def head_noun(text: str) -> str:
    """The phrase cut before its first preposition ("the ghost in the room" -> "ghost")."""
    phrase = noun_phrase(_CUT.split(_words(text))[0]) or noun_phrase(text)
    return phrase


def interpret(sentence: str) -> tuple[str, Optional[dict]]:
    """``(tool name, arguments)`` for a request, or ``("", None)`` for a text answer (see the module rules)."""
    text = _words(sentence)
    if _STOP.search(text):
        return "stop", {}
    m = _BACK.search(text)
    if m:
        return "go_back_to", {"description": head_noun(m.group(1))}
    m = _FOLLOW.search(text)
    if m:
        phrase = head_noun(m.group(1))
        return "follow_object", {"object_class": detector_class_for(phrase, list(SYNONYMS)) or phrase}
    m = _FIND.search(text)
    if m:
        return "find_object", {"description": noun_phrase(m.group(1))}
    m = _FETCH.search(text)
    if m:
        parts = re.split(r"\b(?:from|in|out of)\b", m.group(1), maxsplit=1)
        args = {"item": head_noun(parts[0])}
        if len(parts) > 1 and noun_phrase(parts[1]):
            args["place"] = noun_phrase(parts[1])
        return "fetch_item", args
    return "", None


class SimulatedLlm:
    """A chat server with tools that is not a model (SIMULATION; see the module docstring).

    Args:
        seed: seeds the quirks and the call ids.
        server: which server's wire shape to answer in (:data:`SERVERS`).
        quirk_rate: probability that an answer with a call comes in a quirk shape.
        quirks: the quirk shapes drawn from (default all of :data:`QUIRKS`).

    Attributes:
        requests: every request body received, in order (what a real server would have seen).
        last_quirk: the quirk of the latest answer (``""`` when none).
    """

    name = "sim"
    model = "simulated-llm"

    def __init__(self, seed: int = 0, server: str = "openai", quirk_rate: float = 0.0,
                 quirks: tuple[str, ...] = QUIRKS) -> None:
        if server not in SERVERS:
            raise ValueError(f"unknown server shape {server!r} (known: {', '.join(SERVERS)})")
        require_fraction("quirk_rate", quirk_rate)
        unknown = [q for q in quirks if q not in QUIRKS]
        if unknown or not quirks:
            raise ValueError(f"unknown quirk(s) {unknown} (known: {', '.join(QUIRKS)})")
        self.rng = np.random.default_rng(seed)
        self.server = server
        self.quirk_rate = quirk_rate
        self.quirks = tuple(quirks)
        self.requests: list[dict] = []
        self.last_quirk = ""

    def _id(self, prefix: str) -> str:
        return prefix + "".join(f"{int(v):02x}" for v in self.rng.integers(0, 256, size=12))

    def complete(self, payload: Mapping[str, Any]) -> str:
        """Answers one chat-completions request body with a raw response body (JSON text)."""
        self.requests.append(dict(payload))
        sentence = ""
        for message in reversed(list(payload.get("messages", []))):
            if isinstance(message, Mapping) and message.get("role") == "user":
                content = message.get("content")
                sentence = content if isinstance(content, str) else " ".join(
                    p.get("text", "") for p in content or [] if isinstance(p, Mapping))
                break
        name, args = interpret(sentence)
        draw, pick = self.rng.random(), int(self.rng.integers(len(self.quirks)))
        quirk = self.quirks[pick] if (name and draw < self.quirk_rate) else ""
        self.last_quirk = quirk
        return json.dumps(self.render(name, args, quirk, str(payload.get("model") or self.model)))

    # ------------------------------------------------------------------ wire shapes

    def _entry(self, name: str, args: dict, as_object: bool, with_id: bool) -> dict:
        entry: dict[str, Any] = {}
        if with_id:
            entry["id"] = self._id("chatcmpl-tool-" if self.server == "vllm" else "call_")
            entry["type"] = "function"
        entry["function"] = {"name": name, "arguments": args if as_object else json.dumps(args)}
        return entry

    def render(self, name: str, args: Optional[dict], quirk: str, model: str) -> dict:
        """The response body for a call (or a text answer when ``name`` is empty) in this server's shape."""
        as_object = self.server in ("ollama", "llamacpp")
        with_id = self.server != "ollama"
        content: Optional[str] = None if self.server in ("openai", "vllm") else ""
        calls: list[dict] = []
        if not name:
            content = TEXT_ANSWER
        else:
            args = dict(args or {})
            compact = json.dumps({"name": name, "arguments": args})
            if quirk == "content_json":
                content = compact
            elif quirk == "content_llama":
                content = json.dumps({"name": name, "parameters": args})
            elif quirk == "content_function":
                content = json.dumps({"function": name, "parameters": args})
            elif quirk == "content_fenced_think":
                content = (f"<think>The user wants the robot to {name.replace('_', ' ')}. "
                           f"I will call {{{name}}}.</think>\n```json\n{compact}\n```")
            elif quirk == "hermes":
                content = f"<tool_call>\n{compact}\n</tool_call>"
            elif quirk == "malformed":
                entry = self._entry(name, args, False, with_id)
                entry["function"]["arguments"] = json.dumps(args)[:-1]  # cut off mid-object
                calls = [entry]
            else:
                calls = [self._entry(name, args, as_object != (quirk == "args_flipped"),
                                     with_id and quirk != "no_id")]
                if quirk == "several":
                    calls.append(self._entry("stop", {}, as_object, with_id))
        message: dict[str, Any] = {"role": "assistant", "content": content}
        if calls or (self.server in ("vllm", "llamacpp") and name):
            message["tool_calls"] = calls  # vLLM sends [] when its parser found nothing
        if self.server == "ollama":
            return {"model": model, "created_at": "1970-01-01T00:00:00Z", "message": message, "done": True,
                    "done_reason": "stop"}
        return {"id": self._id("chatcmpl-"), "object": "chat.completion", "created": 0, "model": model,
                "choices": [{"index": 0, "message": message, "finish_reason": "tool_calls" if calls else "stop"}]}

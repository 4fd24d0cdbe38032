"""A language model that may only *select* a whitelisted function: the tool-call client.

Why: a person says "follow the ball", not ``find_object(query=..., base_class=...)``. A chat
model with *tools* turns the sentence into a function call, but its reply is untrusted input
from a network peer, and a robot moves on it. So the safety chain is: the model selects
among whitelisted functions; this client has what the server returned read
(``perception.llm.reply``) and the name and every argument validated against the tool's JSON
Schema (``perception.llm.whitelist``: ``additionalProperties: false``, enums, types,
required), then the request and the call's descriptions against what a camera can see and
the robot can do (``perception.llm.feasibility``); only an accepted
:class:`ToolVerdict` is ever turned into a mission tree (``trees.commander``), and the tree
is what drives. The model never reaches an actuator. Nothing here raises on a bad reply: a
malformed or unexpected answer is a rejected verdict with a reason, logged.

Where a request goes: ``perception.llm.backend`` (the protocol) and ``perception.llm.openai_backend``
(an OpenAI-compatible server).

Settings come from the environment, like the VLM's: ``TREEHOUND_LLM_URL`` (or
``OPENAI_BASE_URL``), ``TREEHOUND_LLM_MODEL`` (or ``OPENAI_MODEL``), ``OPENAI_API_KEY``
(optional). The wall-clock timeout here is the HTTP client's network timeout (the one
wall-clock exception of the house rules).

The call is synchronous: it is made once, before the mission tree exists (``treehound
ask``), so no tick waits on it. A commander that listens during a mission would submit it
on a worker thread and poll, as the VLM client does.
"""

from __future__ import annotations

import logging

from perception.llm.backend import LlmUnavailable, ToolsBackend
from perception.llm.reply import parse_reply
from perception.llm.whitelist import ToolVerdict, ToolWhitelist

log = logging.getLogger(__name__)

SYSTEM_PROMPT = ("You command a mobile robot. Answer each request by calling exactly one of the tools. "
                 "If no tool fits, call stop or answer in one short sentence.")


class ToolCallClient:
    """Asks a model to turn a sentence into one whitelisted call, and judges the answer.

    Args:
        backend: where requests go (``perception.llm.openai_backend.OpenAIToolsBackend``, or
            ``sim.sim_llm.SimulatedLlm``).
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
        return whitelist.judge(parse_reply(body), request=sentence)


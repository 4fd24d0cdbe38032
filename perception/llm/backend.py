"""Where a tool-call request goes: the protocol every LLM backend keeps, and its one error.

Why: the commander's client asks an HTTP server on a robot and the simulated LLM in tests
and CI (``sim.sim_llm``). Both take a request body and return the response body text, so
one parser reads every backend's answer, and a backend that cannot answer says so the same
way, as :class:`LlmUnavailable`.
"""

from __future__ import annotations

from typing import Any, Mapping, Protocol


class LlmUnavailable(RuntimeError):
    """The language model could not be asked (unreachable, refused, HTTP error, closed)."""


class ToolsBackend(Protocol):
    """Where a chat-completions request goes: an HTTP server, or the simulated LLM.

    ``complete`` returns the raw response body, so the same parser reads every backend.
    """

    name: str

    def complete(self, payload: Mapping[str, Any]) -> str:
        """Sends one request body; returns the response body text. Raises :class:`LlmUnavailable`."""
        ...

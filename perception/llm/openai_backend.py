"""The tool-call backend of an OpenAI-compatible chat server (vLLM, Ollama, llama.cpp, OpenAI).

Why: on a robot the commander's model is served over HTTP; this backend sends one request
body with bounded retries and a wall-clock network timeout (the HTTP client's, the one
allowed exception to the robot clock), and hands back the body text for
``perception.llm.reply`` to read.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any, ClassVar, Mapping

from perception.chat.refusals import refuses_token_param
from perception.chat.settings import TOKEN_PARAMS, ChatServerSettings, other_token_param
from perception.chat.wire import post_chat_completion, send_with_retries
from perception.llm.backend import LlmUnavailable
from perception.llm.reply import MAX_REPLY_BYTES


@dataclass(frozen=True)
class OpenAILlmSettings(ChatServerSettings):
    """Where and how to reach an OpenAI-compatible chat server with tools: :class:`ChatServerSettings`'s fields."""

    client: ClassVar[str] = "LLM"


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
        self.http_calls += 1
        return post_chat_completion(self.settings, payload, MAX_REPLY_BYTES, LlmUnavailable)

    def complete(self, payload: Mapping[str, Any]) -> str:
        def send() -> tuple[int, str]:
            body = dict(payload)
            body["model"] = self.settings.model
            cap = body.pop("max_tokens", self.settings.max_tokens)
            body[self.token_param] = cap
            return self._post(json.dumps(body).encode("utf-8"))

        def resend(status: int, text: str) -> bool:
            if self._switched or not refuses_token_param(status, text, self.token_param):
                return False
            self.token_param = other_token_param(self.token_param)
            self._switched = True
            return True

        return send_with_retries(self.settings, send, resend, LlmUnavailable)

"""The tool-call backend of an OpenAI-compatible chat server (vLLM, Ollama, llama.cpp, OpenAI).

Why: on a robot the commander's model is served over HTTP; this backend sends one request
body with bounded retries and a wall-clock network timeout (the HTTP client's, the one
allowed exception to the robot clock), and hands back the body text for
``perception.llm.reply`` to read.
"""

from __future__ import annotations

import http.client
import json
import os
import urllib.error
from dataclasses import dataclass
from typing import Any, Mapping, Optional

from perception.chat_server import TOKEN_PARAMS, check_chat_server, post_chat_completion, refuses_token_param
from perception.llm.backend import LlmUnavailable
from perception.llm.reply import MAX_REPLY_BYTES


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
        self.http_calls += 1
        return post_chat_completion(self.settings.base_url, self.settings.api_key, self.settings.timeout_s, payload,
                                    MAX_REPLY_BYTES, LlmUnavailable)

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

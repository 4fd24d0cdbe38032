"""Where and how a chat client reaches its server: the settings both OpenAI-compatible clients share.

Why: the VLM's backend and the commander's LLM backend reach a chat-completions server with
the same base URL, model name, bearer key, network timeout, retries and token cap, read from
the same kind of environment variables and checked the same way. One settings class with one
check and one ``from_env`` keeps the two clients alike; each client's subclass adds only what
is its own.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import ClassVar, Optional

from perception.params import require_count, require_positive_finite

#: The two names of the token cap.
TOKEN_PARAMS = ("max_tokens", "max_completion_tokens")


def other_token_param(name: str) -> str:
    """The other name of the token cap (what a server that refuses ``name`` is sent instead)."""
    return TOKEN_PARAMS[1 - TOKEN_PARAMS.index(name)]


def check_chat_server(what: str, base_url: str, model: str, timeout_s: float, retries: int,
                      max_tokens: int) -> None:
    """Raises ``ValueError`` for settings no server can be reached with.

    Args:
        what: ``"VLM"`` or ``"LLM"``: names the client, its env variable and its CLI flag.
    """
    if not base_url.startswith(("http://", "https://")):
        raise ValueError(f"{what} base URL must start with http:// or https://, got {base_url!r}")
    if not model:
        raise ValueError(f"{what} model name is empty (set TREEHOUND_{what}_MODEL or pass --{what.lower()}-model)")
    require_positive_finite("timeout_s", timeout_s)
    require_count("retries", retries, 0)
    require_count("max_tokens", max_tokens, 1)


@dataclass(frozen=True)
class ChatServerSettings:
    """Where and how to reach an OpenAI-compatible chat server; a client's settings subclass it.

    A subclass names its client in :attr:`client` (``"VLM"`` or ``"LLM"``): the environment
    variables (``TREEHOUND_<client>_URL``, ``TREEHOUND_<client>_MODEL``), the CLI flags and
    the error messages follow it.

    Args:
        base_url: e.g. ``http://localhost:8000/v1`` (``/chat/completions`` is appended).
        model: the served model's name.
        api_key: bearer token, if the server wants one.
        timeout_s: wall-clock network timeout of one HTTP attempt.
        retries: extra attempts after a connection error or a 5xx answer.
        max_tokens: cap on the answer length.
    """

    client: ClassVar[str] = ""

    base_url: str
    model: str
    api_key: str = ""
    timeout_s: float = 30.0
    retries: int = 1
    max_tokens: int = 256

    def __post_init__(self) -> None:
        check_chat_server(self.client, self.base_url, self.model, self.timeout_s, self.retries, self.max_tokens)

    @classmethod
    def from_env(cls, base_url: Optional[str] = None, model: Optional[str] = None, **overrides) -> "ChatServerSettings":
        """Settings from arguments, else the environment.

        ``TREEHOUND_<client>_URL`` (or ``OPENAI_BASE_URL``), ``TREEHOUND_<client>_MODEL`` (or
        ``OPENAI_MODEL``), ``OPENAI_API_KEY`` (optional); ``overrides`` are further fields.
        """
        env = os.environ
        what = cls.client
        url = base_url or env.get(f"TREEHOUND_{what}_URL") or env.get("OPENAI_BASE_URL") or ""
        name = model or env.get(f"TREEHOUND_{what}_MODEL") or env.get("OPENAI_MODEL") or ""
        if not url:
            raise ValueError(f"no {what} URL: set TREEHOUND_{what}_URL (or OPENAI_BASE_URL) "
                             f"or pass --{what.lower()}-url")
        return cls(base_url=url, model=name, api_key=env.get("OPENAI_API_KEY", ""), **overrides)

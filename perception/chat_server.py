"""Settings checks shared by the OpenAI-compatible clients (the VLM's and the commander's LLM).

Why: both clients reach a chat-completions server with the same base URL, model name,
network timeout, retries and token cap; one check keeps their errors alike and in one place.
"""

from __future__ import annotations

import math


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
    if not (math.isfinite(timeout_s) and timeout_s > 0):
        raise ValueError(f"timeout_s must be > 0, got {timeout_s!r}")
    if retries < 0:
        raise ValueError("retries must be >= 0")
    if max_tokens < 1:
        raise ValueError(f"max_tokens must be >= 1, got {max_tokens!r}")

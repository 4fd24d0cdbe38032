"""Settings checks shared by the OpenAI-compatible clients (the VLM's and the commander's LLM).

Why: both clients reach a chat-completions server with the same base URL, model name,
network timeout, retries and token cap; one check keeps their errors alike and in one place.
"""

from __future__ import annotations

from perception.params import require_count, require_positive_finite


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

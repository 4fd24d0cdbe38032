"""What the two OpenAI-compatible clients (the VLM's and the commander's LLM) share about a server.

Why: both reach a chat-completions server with the same base URL, model name, network
timeout, retries and token cap, and both meet servers that refuse a field the other servers
take (the token cap's name, ``response_format``). One settings check, one request and one
reading of an error body keep their behaviour alike and in one place.
"""

from __future__ import annotations

import json
import re
import urllib.error
import urllib.request
from typing import Callable

from perception.params import require_count, require_positive_finite

#: The two names of the token cap.
TOKEN_PARAMS = ("max_tokens", "max_completion_tokens")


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


_REFUSAL_WORDS = re.compile(
    r"unsupported|not supported|unrecogni[sz]ed|unknown (?:field|param|arg)|not (?:permitted|allowed)|"
    r"extra (?:inputs|fields)|must be one of|does not support|doesn't support|use '?max_|instead")


def error_fields(body: str) -> tuple[str, set[str], str]:
    """``(message text, parameter names, code)`` of an error body, lower case.

    Reads OpenAI's ``{"error": {"message", "param", "code"}}``, vLLM's older top-level
    ``{"object": "error", "message", "param"}``, llama.cpp's ``{"error": {"code", "message"}}``,
    pydantic's ``{"detail": [{"loc": [...], "msg"}]}`` and plain text. Fields that echo the
    request (pydantic's ``input``) are not read, so a request body quoted back does not look
    like a refusal of every field it contains.
    """
    try:
        data = json.loads(body[:65536])
    except ValueError:
        return body[:2000].lower(), set(), ""
    texts: list[str] = []
    params: set[str] = set()
    code = ""
    records = [data] if isinstance(data, dict) else []
    if isinstance(data, dict):
        if isinstance(data.get("error"), dict):
            records.append(data["error"])
        elif isinstance(data.get("error"), str):
            texts.append(data["error"])
        detail = data.get("detail")
        if isinstance(detail, str):
            texts.append(detail)
        elif isinstance(detail, list):
            for item in detail[:20]:
                if isinstance(item, dict):
                    if isinstance(item.get("msg"), str):
                        texts.append(item["msg"])
                    if isinstance(item.get("loc"), list):
                        params.update(str(part) for part in item["loc"][:6])
    for record in records:
        if isinstance(record.get("message"), str):
            texts.append(record["message"])
        if isinstance(record.get("param"), str):
            params.add(record["param"])
        if isinstance(record.get("code"), str):
            code = record["code"]
    return " ".join(texts)[:2000].lower(), {p.lower() for p in params}, code.lower()


_SUGGESTION = re.compile(r"use '?[a-z_]+'?(?: instead)?")


def _names(text: str, params: set[str], name: str) -> bool:
    """Whether the error is about the field ``name``.

    A structured ``param``/``loc`` is believed over the message; in a message, a suggestion
    ("Use 'max_completion_tokens' instead") does not name the suggested field.
    """
    if params - {"body"}:
        return name in params
    text = _SUGGESTION.sub(" ", text)
    return re.search(rf"(?<![a-z_]){re.escape(name)}(?![a-z_])", text) is not None


def refuses_token_param(status: int, body: str, name: str) -> bool:
    """Whether an error answer refuses the token-cap parameter ``name`` (not merely its value)."""
    if status < 400:
        return False
    text, params, code = error_fields(body)
    return _names(text, params, name) and (code == "unsupported_parameter" or _REFUSAL_WORDS.search(text) is not None)


def refuses_response_format(status: int, body: str, sent: str) -> bool:
    """Whether an error answer refuses the ``response_format`` rung ``sent``.

    A 400/422 that names the field is a refusal (the value we send is well-formed, so the
    server does not take it); a 5xx must also say it is unsupported.
    """
    if status < 400 or sent == "none":
        return False
    text, params, _ = error_fields(body)
    if not any(_names(text, params, n) for n in ("response_format", sent)):
        return False
    return status in (400, 422) or _REFUSAL_WORDS.search(text) is not None


def post_chat_completion(base_url: str, api_key: str, timeout_s: float, payload: bytes, max_reply_bytes: int,
                         too_large: Callable[[str], Exception]) -> tuple[int, str]:
    """``POST {base_url}/chat/completions`` once: ``(HTTP status, body text)``.

    An HTTP error status is an answer like any other (its body says why); a reply longer
    than ``max_reply_bytes`` is never read whole.

    Args:
        base_url: e.g. ``http://localhost:8000/v1``.
        api_key: bearer token ("" for none).
        timeout_s: the wall-clock network timeout.
        payload: the JSON request body.
        max_reply_bytes: bytes of the reply read at most.
        too_large: the exception to raise for a longer reply, from its message.

    Raises:
        urllib.error.URLError, OSError, TimeoutError, http.client.HTTPException: the server
            could not be reached or broke off (the caller retries or gives up).
    """
    url = base_url.rstrip("/") + "/chat/completions"
    headers = {"Content-Type": "application/json"}
    if api_key:
        headers["Authorization"] = f"Bearer {api_key}"
    request = urllib.request.Request(url, data=payload, headers=headers, method="POST")
    try:
        with urllib.request.urlopen(request, timeout=timeout_s) as response:
            data = response.read(max_reply_bytes + 1)
            if len(data) > max_reply_bytes:
                raise too_large(f"the server's reply is larger than {max_reply_bytes} bytes")
            return response.status, data.decode("utf-8", errors="replace")
    except urllib.error.HTTPError as error:
        return error.code, error.read(65536).decode("utf-8", errors="replace")

"""How a chat server refuses a field: reading an error body, and whether it refuses what was sent.

Why: servers that call themselves OpenAI-compatible refuse fields the others take (the token
cap's name, ``response_format``), and each says so in its own error shape. Both chat clients
learn from a refusal by sending the request again without the field (or under its other
name); one reading of an error body keeps what counts as a refusal alike for both.
"""

from __future__ import annotations

import json
import re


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

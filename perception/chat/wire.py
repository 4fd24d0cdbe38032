"""One chat-completions request over HTTP and the retry loop around it, for both chat clients.

Why: the VLM's and the LLM's backends send their requests the same way (a bearer header, a
bounded read, an HTTP error status read as an answer) and retry the same failures (the
server unreachable or broken off, a 5xx answer) a bounded number of times, with the same
messages. A server's refusal of a field (:mod:`perception.chat.refusals`) is the client's to
learn from; the loop only resends when the client says it has changed the request.
"""

from __future__ import annotations

import http.client
import urllib.error
import urllib.request
from typing import Callable

from perception.chat.settings import ChatServerSettings

#: What a failed attempt to reach the server raises (retried while attempts are left).
TRANSPORT_ERRORS = (urllib.error.URLError, OSError, TimeoutError, http.client.HTTPException)


def post_chat_completion(settings: ChatServerSettings, payload: bytes, max_reply_bytes: int,
                         too_large: Callable[[str], Exception]) -> tuple[int, str]:
    """``POST {base_url}/chat/completions`` once: ``(HTTP status, body text)``.

    An HTTP error status is an answer like any other (its body says why); a reply longer
    than ``max_reply_bytes`` is never read whole.

    Args:
        settings: the server's base URL, bearer token ("" for none) and wall-clock network timeout.
        payload: the JSON request body.
        max_reply_bytes: bytes of the reply read at most.
        too_large: the exception to raise for a longer reply, from its message.

    Raises:
        urllib.error.URLError, OSError, TimeoutError, http.client.HTTPException: the server
            could not be reached or broke off (the caller retries or gives up).
    """
    url = settings.base_url.rstrip("/") + "/chat/completions"
    headers = {"Content-Type": "application/json"}
    if settings.api_key:
        headers["Authorization"] = f"Bearer {settings.api_key}"
    request = urllib.request.Request(url, data=payload, headers=headers, method="POST")
    try:
        with urllib.request.urlopen(request, timeout=settings.timeout_s) as response:
            data = response.read(max_reply_bytes + 1)
            if len(data) > max_reply_bytes:
                raise too_large(f"the server's reply is larger than {max_reply_bytes} bytes")
            return response.status, data.decode("utf-8", errors="replace")
    except urllib.error.HTTPError as error:
        return error.code, error.read(65536).decode("utf-8", errors="replace")


def send_with_retries(settings: ChatServerSettings, send: Callable[[], tuple[int, str]],
                      resend: Callable[[int, str], bool], unavailable: Callable[[str], Exception]) -> str:
    """The body of the server's 200 answer to a request, sent until answered or out of attempts.

    ``1 + settings.retries`` attempts: an attempt that cannot reach the server (one of
    :data:`TRANSPORT_ERRORS`) or gets a 5xx costs one; a refusal the client has learnt from
    (``resend`` true) is sent again at no cost.

    Args:
        settings: the server (named in errors as ``settings.client``) and its retries.
        send: posts the request once, as the client's wire is now: ``(HTTP status, body)``.
        resend: called with a non-200 answer: whether the client changed its request
            because of it, so it goes again.
        unavailable: the client's exception, from its message.

    Raises:
        unavailable: a 4xx answer not learnt from (with the start of its body), or the last
            failure when no attempt is left.
    """
    tries = 1 + settings.retries
    last_error = "no attempt made"
    while tries > 0:
        try:
            status, body = send()
        except TRANSPORT_ERRORS as error:
            last_error = f"cannot reach {settings.base_url}: {getattr(error, 'reason', error)}"
            tries -= 1
            continue
        if status != 200 and resend(status, body):
            continue
        if status >= 500:
            last_error = f"HTTP {status} from the {settings.client} server"
            tries -= 1
            continue
        if status != 200:
            raise unavailable(f"HTTP {status} from the {settings.client} server: {body[:200]}")
        return body
    raise unavailable(last_error)

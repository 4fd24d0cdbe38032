"""A chat-completions server on loopback for the HTTP client tests (VLM and LLM).

Why one: both clients speak the same OpenAI-compatible protocol over the same transport, so
their tests need the same server: it records every request, answers from a script, and can
be slow. Each test module says how a script step becomes a reply (``answer``); the HTTP
plumbing, the recording and the shutdown are here once.
"""

from __future__ import annotations

import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Callable, Optional


class LoopbackChatServer:
    """POST /v1/chat/completions on 127.0.0.1, answered by ``answer(body) -> (status, payload)``.

    ``payload`` is text or bytes; a ``status`` of None cuts the connection without a reply.

    ``aside(body)``, when given, picks requests recorded in ``aside_requests`` instead of
    ``requests`` (the VLM's open questions, which go beside the questions a test scripts).

    Attributes:
        script: steps the subclass's ``answer`` takes from, in order.
        requests: what was sent: ``{"path", "body", "auth"}`` per request.
        aside_requests: the requests ``aside`` picked, the same way.
        received: set when the first request arrived.
        url: the base URL (``http://127.0.0.1:<port>/v1``).
    """

    def __init__(self, answer: Callable[[dict], tuple[int, str]],
                 aside: Optional[Callable[[dict], bool]] = None) -> None:
        self.script: list[dict] = []
        self.requests: list[dict] = []
        self.aside_requests: list[dict] = []
        self.received = threading.Event()
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args) -> None:  # keep test output clean
                pass

            def do_POST(self) -> None:
                body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
                record = {"path": self.path, "body": body, "auth": self.headers.get("Authorization")}
                (outer.aside_requests if aside is not None and aside(body) else outer.requests).append(record)
                outer.received.set()
                status, payload = answer(body)
                if status is None:  # a cut connection: closed without a word
                    self.close_connection = True
                    return
                data = payload if isinstance(payload, bytes) else payload.encode()
                try:
                    self.send_response(status)
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(data)))
                    self.end_headers()
                    self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client gave up (a timeout test): nothing to answer

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/v1"
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self.thread.start()

    def next_step(self, exhausted: dict) -> dict:
        """The script's next step, or ``exhausted`` once it has none left."""
        return self.script.pop(0) if self.script else exhausted

    def close(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()


def wait(pending, limit_s: float = 10.0):
    """Polls a pending VLM answer like a tree would, tick after tick, until it is there."""
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline:
        answer = pending.poll()
        if answer is not None:
            return answer
        time.sleep(0.01)
    raise AssertionError("no answer")

"""A Foxglove WebSocket viewer for the tests: connects, subscribes to every channel, keeps what comes.

It speaks the protocol the SDK's server offers (subprotocol ``foxglove.sdk.v1``, the JSON ops
``serverInfo``, ``advertise`` and ``subscribe``, and binary message data frames: opcode 1,
subscription id u32 LE, log time u64 LE, payload) with the ``websockets`` package's sync client.
A *stalled* viewer subscribes and then never reads: its socket's receive buffer is made small,
so the server's queue for it fills while the run goes on.
"""

from __future__ import annotations

import json
import socket
import struct
import threading
import time
from typing import Optional

from websockets.sync.client import connect

from treehound.recording.live import SUBPROTOCOL

MESSAGE_DATA = 0x01


class Viewer:
    """One client of ``url``; after :meth:`subscribe_all`, ``messages[topic]`` grows as data comes.

    Args:
        url: ``ws://host:port``.
        stalled: subscribe, then read nothing more (with a small socket receive buffer).
    """

    def __init__(self, url: str, stalled: bool = False) -> None:
        host, port = url.removeprefix("ws://").rsplit(":", 1)
        sock = socket.create_connection((host, int(port)), timeout=10)
        if stalled:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        # Entered as websockets asks (its context manager); closed in close() as the manager would.
        self.ws = connect(url, sock=sock, subprotocols=[SUBPROTOCOL], max_size=None,
                          max_queue=1 if stalled else 4096, ping_interval=None, close_timeout=1).__enter__()
        self.stalled = stalled
        self.server_info = json.loads(self.ws.recv(timeout=10))
        self.channels: dict[int, dict] = {}
        self.messages: dict[str, list[tuple[int, bytes]]] = {}
        self._topic_of: dict[int, str] = {}
        self._thread: Optional[threading.Thread] = None

    def subscribe_all(self, topics: set[str]) -> None:
        """Reads advertisements until every topic in ``topics`` is known, then subscribes to each."""
        deadline = time.monotonic() + 10
        while not topics <= {c["topic"] for c in self.channels.values()}:
            assert time.monotonic() < deadline, f"not advertised: {topics - {c['topic'] for c in self.channels.values()}}"
            message = json.loads(self.ws.recv(timeout=10))
            if message["op"] == "advertise":
                self.channels.update({c["id"]: c for c in message["channels"]})
        subscriptions = []
        for sub_id, channel in enumerate(sorted(self.channels.values(), key=lambda c: c["id"]), start=1):
            subscriptions.append({"id": sub_id, "channelId": channel["id"]})
            self._topic_of[sub_id] = channel["topic"]
            self.messages[channel["topic"]] = []
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))
        if not self.stalled:
            self._thread = threading.Thread(target=self._read, daemon=True)
            self._thread.start()

    def _read(self) -> None:
        try:
            for frame in self.ws:
                if isinstance(frame, bytes) and frame[0] == MESSAGE_DATA:
                    sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
                    self.messages[self._topic_of[sub_id]].append((log_time, bytes(frame[13:])))
        except Exception:  # the server stopped: what came is kept
            pass

    def wait_for(self, topic: str, count: int, timeout_s: float = 30.0) -> None:
        deadline = time.monotonic() + timeout_s
        while len(self.messages[topic]) < count and time.monotonic() < deadline:
            time.sleep(0.05)

    def close(self) -> None:
        try:
            self.ws.close()
        except Exception:
            pass

"""The live view: the recorder's channels served over Foxglove's WebSocket protocol while the run ticks.

Why: with a robot in the room an engineer wants the camera, the boxes, the tree and the
commands as they happen, not after the run. The recorder writes every message through one
``foxglove.Context``; the SDK fans a context out to every sink on it, so the MCAP writer and
the WebSocket server get the same bytes with the same robot-time ``log_time`` (the one clock),
and a run can be recorded, served live, or both.

The tick never waits on a viewer: ``Channel.log`` hands a message to each sink and returns. The
SDK's server keeps a queue of outgoing messages per client (``message_backlog_size``, 1024 by
default) and, when a client does not read, drops that client's oldest data messages; a client
whose control queue (advertisements, server status) fills up is disconnected. No viewer, or a
viewer not subscribed to a channel, costs the run nothing: a channel with no subscriber is not
serialised for the server.

The server listens on loopback (127.0.0.1:8765) unless an address is given; a host other than
loopback serves the run to every machine that can reach this one (the protocol has no
authentication).
"""

from __future__ import annotations

import ipaddress
import socket
import threading
from pathlib import Path
from typing import Any, Optional

import foxglove

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
#: The WebSocket subprotocol the SDK's server speaks (the Foxglove app offers it).
SUBPROTOCOL = "foxglove.sdk.v1"
#: Wall seconds the end of a run waits for the server to stop (a stalled viewer never lets it).
STOP_WAIT_S = 2.0


class LiveAddressError(ValueError):
    """A ``--live`` value that is not an address this machine can serve on."""


def parse_live_address(text: Optional[str]) -> tuple[str, int]:
    """``--live`` (empty: the default), ``--live PORT`` or ``--live HOST:PORT`` as ``(host, port)``.

    Port 0 asks the system for a free port (the one chosen is printed). An IPv6 host is written
    in brackets (``[::1]:8765``).

    Raises:
        LiveAddressError: a port that is not a number in [0, 65535], an empty or malformed host,
            or a host name that does not resolve.
    """
    text = (text or "").strip()
    if not text:
        return DEFAULT_HOST, DEFAULT_PORT
    host, sep, port_text = text.rpartition(":")
    if not sep:
        if not text.isdigit():
            raise LiveAddressError(f"--live {text}: not an address (PORT or HOST:PORT, e.g. 127.0.0.1:{DEFAULT_PORT})")
        host, port_text = DEFAULT_HOST, text
    elif host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    elif ":" in host:
        raise LiveAddressError(f"--live {text}: write an IPv6 host in brackets, e.g. [::1]:{DEFAULT_PORT}")
    if not port_text.isdigit() or not 0 <= int(port_text) <= 65535:
        raise LiveAddressError(f"--live {text}: the port must be a number in [0, 65535], got {port_text!r}")
    if not host:
        raise LiveAddressError(f"--live {text}: no host before the ':'")
    try:
        ipaddress.ip_address(host)
    except ValueError:
        try:
            socket.getaddrinfo(host, None)
        except (OSError, UnicodeError):
            raise LiveAddressError(f"--live {text}: {host!r} is not an address of this machine's network") from None
    return host, int(port_text)


def is_loopback(host: str) -> bool:
    """True when ``host`` serves this machine only (127.0.0.0/8, ::1, localhost)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class _Viewers:
    """The server's listener: counts live subscriptions (a test waits for its viewer with it)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.subscriptions = 0

    def on_subscribe(self, client: Any, channel: Any) -> None:
        with self._lock:
            self.subscriptions += 1

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        with self._lock:
            self.subscriptions -= 1


class Sinks:
    """The recorder's sinks on one context: an MCAP file, a live server, or both.

    Args:
        context: the recorder's ``foxglove.Context``.
        path: the ``.mcap`` file, or None (live only).
        live: ``(host, port)`` to serve on, or None (file only).
        writer_options: ``foxglove.mcap.MCAPWriteOptions`` of the file.

    Raises:
        RuntimeError: the file cannot be created or the address cannot be bound (in use, not
            this machine's); what was opened is closed again.
    """

    def __init__(self, context: foxglove.Context, path: Optional[Path], live: Optional[tuple[str, int]],
                 writer_options: Any) -> None:
        self.writer: Any = None
        self.server: Any = None
        self.viewers = _Viewers()
        #: ``ws://host:port`` of the live server (the port the system chose for port 0), or None.
        self.url: Optional[str] = None
        if path is not None:
            try:
                self.writer = foxglove.open_mcap(str(path), allow_overwrite=True, context=context,
                                                 writer_options=writer_options)
            except Exception as error:
                raise RuntimeError(f"cannot write the recording {path}: {error}") from None
        if live is not None:
            host, port = live
            try:
                self.server = foxglove.start_server(name="treehound", host=host, port=port, context=context,
                                                    server_listener=self.viewers)
            except Exception as error:
                self.close()
                raise RuntimeError(f"--live {host}:{port}: cannot serve there ({error})") from None
            self.url = f"ws://{f'[{host}]' if ':' in host else host}:{self.server.port}"

    def write_metadata(self, name: str, values: dict[str, str]) -> None:
        if self.writer is not None:
            self.writer.write_metadata(name, values)

    def flush(self) -> None:
        if self.writer is not None:
            self.writer.flush()

    def close(self) -> None:
        """Closes the file, then stops the server (a viewer keeps what it received).

        The SDK's ``stop()`` waits for every client's connection to close, and a client that stopped
        reading never lets its connection close: the server is stopped on a daemon thread and
        waited for at most :data:`STOP_WAIT_S`, so a stalled viewer cannot keep the run from ending.
        """
        writer, self.writer = self.writer, None
        server, self.server = self.server, None
        try:
            if writer is not None:
                writer.close()
        finally:
            if server is not None:
                stopping = threading.Thread(target=server.stop, name="live-server-stop", daemon=True)
                stopping.start()
                stopping.join(STOP_WAIT_S)

"""A few daemon threads running queued calls into futures: how a network client never blocks a tick.

Why not ``concurrent.futures.ThreadPoolExecutor``: its threads are joined at interpreter
exit, so a request stuck on a slow server kept the process alive for the whole network
timeout after the mission had ended. Daemon threads never hold the process; ``close()``
cancels what has not started and returns at once (a call already on the wire finishes or
times out in the background and its answer is dropped).
"""

from __future__ import annotations

import queue
import threading
from concurrent.futures import Future
from typing import Any, Callable


class DaemonWorkers:
    """A few daemon threads running queued calls into futures (see the module docstring).

    Args:
        count: how many threads.
        name: their name's stem (``name-0``, ...).
        closed_error: what a call submitted after :meth:`close` fails with.
    """

    def __init__(self, count: int, name: str,
                 closed_error: Callable[[], BaseException] = lambda: RuntimeError("closed")) -> None:
        self._closed_error = closed_error
        self._jobs: queue.SimpleQueue = queue.SimpleQueue()
        self._lock = threading.Lock()
        self._closed = False
        self.threads = [threading.Thread(target=self._run, name=f"{name}-{i}", daemon=True) for i in range(count)]
        for thread in self.threads:
            thread.start()

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future:
        future: Future = Future()
        with self._lock:
            if not self._closed:
                self._jobs.put((future, fn, args))
                return future
        future.set_exception(self._closed_error())
        return future

    def _run(self) -> None:
        while True:
            job = self._jobs.get()
            if job is None:
                return
            future, fn, args = job
            if not future.set_running_or_notify_cancel():
                continue
            try:
                result = fn(*args)
            except BaseException as error:  # handed to the poller, never lost in a thread
                future.set_exception(error)
            else:
                future.set_result(result)

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
        while True:
            try:
                job = self._jobs.get_nowait()
            except queue.Empty:
                break
            if job is not None:
                job[0].cancel()
        for _ in self.threads:
            self._jobs.put(None)

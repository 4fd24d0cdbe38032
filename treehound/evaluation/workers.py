"""Workers that live: one spawned child runs a suite's episodes one after another.

Why: a child per episode pays, every episode, for an interpreter, the imports, a fresh GL
context and a detector session (a quarter of a typical episode's wall time here). A worker
pays once and then runs episode after episode, each from a fresh start: the blackboard is
cleared (the driver does it at every run), the world, robot, detector object, VLM and seeds
are built new by :func:`treehound.evaluation.jobs.run_spec` exactly as in a fresh process;
what is kept is only what is shown to give the same bits (the GL surface,
``sim.robot._SPARE_GL``; loaded model sessions), so a record is the same whichever worker ran
it after whichever episode (``tests/test_worker_reuse.py`` compares the traces).

The isolation a child per episode gave is kept: the parent still kills a worker past an
episode's wall limit, and a worker that dies (a segfault, SIGKILL, the OOM killer) or runs out
of its address space is replaced, its episode an ``error`` record, and the suite goes on. A
worker is also retired after :data:`EPISODES_PER_WORKER` episodes or when its resident memory
passes :data:`RETIRE_RSS_FRACTION` of its limit, so a slow leak in a native library never
grows into an out-of-memory episode.
"""

from __future__ import annotations

import gc
import multiprocessing
import multiprocessing.connection
import os
import signal
import time
from typing import Any, Optional

from treehound.evaluation.jobs import (exit_reason, failure_text, hung_record, limit_memory, make_record,
                                      message_record, poll_message, run_spec, versions)
from treehound.evaluation.suite import EpisodeSpec

#: Episodes a worker runs before it is replaced (a bound on any slow leak; the start costs ~2 s).
EPISODES_PER_WORKER = 50
#: A worker whose resident set passes this fraction of its address-space limit is replaced.
RETIRE_RSS_FRACTION = 0.5


def default_threads(workers: int, local: bool = True) -> int:
    """Detector threads per worker: the cores shared among the workers, at least one; one on a
    Ray cluster, where each worker's actor holds one CPU (``local`` False).

    Two workers with two detector threads each on two cores make four threads fight for two
    cores every frame; one each runs the same forward passes without the fight.
    """
    return max(1, (os.cpu_count() or 1) // max(1, workers)) if local else 1


def _resident_mb() -> float:
    try:
        with open("/proc/self/statm", encoding="ascii") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2 ** 20
    except (OSError, ValueError, IndexError):
        return 0.0


def _worker_main(conn: multiprocessing.connection.Connection, memory_mb: int, record_dir: Optional[str],
                 threads: Optional[int]) -> None:
    """Worker body: take a spec, run it, send ``(kind, payload, retire)``; ``None`` ends it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the driver's to decide (see jobs._child)
    os.environ.setdefault("MUJOCO_GL", "egl")
    if threads is not None and threads <= 1:
        # Mesa's software renderer (llvmpipe, what EGL is without a GPU) starts a rasterising
        # thread per core; with a worker per core those fight each other as detector threads
        # would. 0 rasterises in the rendering thread: the same pixels (llvmpipe's tiles are
        # independent), 4.6 against 6.2 ms a frame on a busy 2-core host. A GPU ignores it.
        os.environ.setdefault("LP_NUM_THREADS", "0")
        import cv2  # the letterbox's resize: one thread too, the same pixels

        cv2.setNumThreads(1)
    limit_memory(memory_mb)
    episodes = 0
    while True:
        try:
            spec = conn.recv()
        except (EOFError, OSError):
            return
        if spec is None:
            return
        retire, episodes = False, episodes + 1
        try:
            result = run_spec(spec, record_dir, detector_threads=threads)
            result["versions"] = versions()
            # Which worker ran it, and its how-manieth: the record shows the reuse it had.
            result["worker"] = {"pid": os.getpid(), "episode": episodes, "threads": threads}
            message: tuple = ("ok", result)
        except MemoryError:
            # What was half-built may still hold the memory: a new worker is the fresh start.
            message, retire = ("error", f"out of memory (address space limit {memory_mb} MB)"), True
        except BaseException as error:  # the episode's failure is data; the worker goes on
            message = ("error", failure_text(error))
        gc.collect()
        if memory_mb > 0 and _resident_mb() > RETIRE_RSS_FRACTION * memory_mb:
            retire = True
        try:
            conn.send((*message, retire))
        except (OSError, ValueError):
            return
        if retire:
            return


class Worker:
    """The driver's handle on one living worker process.

    Args:
        memory_mb: the worker's address-space limit (0: none).
        record_dir: record each episode as MCAP in this folder (None: no recording).
        threads: detector threads in the worker (None: the detector's default).
        backend: the ``backend`` field of the records it makes (``pool`` or ``ray``).
    """

    def __init__(self, memory_mb: int, record_dir: Optional[str] = None, threads: Optional[int] = None,
                 backend: str = "pool") -> None:
        ctx = multiprocessing.get_context("spawn")  # never fork (see jobs.py)
        self.conn, child_end = ctx.Pipe(duplex=True)
        self.process = ctx.Process(target=_worker_main, args=(child_end, memory_mb, record_dir, threads),
                                   daemon=True, name="treehound-eval-worker")
        self.process.start()
        child_end.close()
        self.backend = backend
        self.episodes = 0
        self.spec: Optional[EpisodeSpec] = None
        self.started = self.deadline = 0.0
        self.retired = False

    @property
    def busy(self) -> bool:
        return self.spec is not None

    def submit(self, spec: EpisodeSpec, wall_s: float) -> None:
        """Hands the worker its next episode; its wall limit starts now."""
        self.spec = spec
        self.started = time.monotonic()
        self.deadline = self.started + wall_s
        self.episodes += 1
        self.conn.send(spec)

    def collect(self, timed_out: bool = False) -> dict[str, Any]:
        """The record of the episode in hand: its result, or why there is none.

        A worker that overran, died or asked to retire is closed; :attr:`usable` says whether
        it can take the next episode.
        """
        spec, wall = self.spec, time.monotonic() - self.started
        assert spec is not None, "collect() without an episode in hand"
        self.spec = None
        if timed_out:
            self.close(kill=True)
            return hung_record(spec, wall, self.deadline - self.started, self.backend)
        message = poll_message(self.conn)
        if message is None:
            self.process.join(10.0)
            reason = exit_reason(self.process.exitcode)
            self.close(kill=True)
            return make_record(spec, wall, error=reason, backend=self.backend)
        kind, payload, retire = message
        if retire or self.episodes >= EPISODES_PER_WORKER:
            self.close()
        return message_record(spec, wall, kind, payload, self.backend)

    @property
    def usable(self) -> bool:
        return not self.retired and self.process.is_alive()

    def close(self, kill: bool = False) -> None:
        """Ends the worker: asks it to exit, or kills it (an overrun, or the driver stopping)."""
        if self.retired:
            return
        self.retired = True
        if not kill and self.process.is_alive():
            try:
                self.conn.send(None)
            except (OSError, ValueError):
                kill = True
            self.process.join(5.0)
        if self.process.is_alive():
            self.process.kill()
        self.process.join(5.0)
        self.conn.close()


def run_one(worker: Optional[Worker], spec: EpisodeSpec, wall_s: float, memory_mb: int,
            record_dir: Optional[str] = None, threads: Optional[int] = None,
            backend: str = "pool") -> tuple[dict[str, Any], Optional[Worker]]:
    """Runs ``spec`` on ``worker`` (started if None or unusable) and waits for its record.

    Returns:
        ``(record, worker)``: the worker to hand the next episode (None when it was closed).
    """
    if worker is None or not worker.usable:
        worker = Worker(memory_mb, record_dir, threads, backend)
    worker.submit(spec, wall_s)
    try:
        ready = multiprocessing.connection.wait([worker.conn, worker.process.sentinel], timeout=wall_s)
        record = worker.collect(timed_out=not ready)
    except BaseException:
        worker.close(kill=True)
        raise
    return record, (worker if worker.usable else None)

"""One episode of a suite in a child process of its own, with a wall limit and a memory limit.

Why: a suite of hundreds of episodes must survive the one that crashes the interpreter
(a segfault in a native library, a tree that kills its process), hangs, or eats all the
memory; and the record of every other episode must not depend on which ran before it in
the same process. So every episode runs in a fresh child process started with *spawn*
(never fork: a fork after onnxruntime or torch started their threads can hang, and
headless GL contexts do not survive a fork), with an address-space limit set in the child
(``resource.RLIMIT_AS``: a runaway allocation becomes a ``MemoryError``), and the parent
kills it past its wall limit. Whatever goes wrong becomes an ``error`` record with the
reason; the pool and the Ray backend both run episodes through this module, so their
records (and trace hashes) are the same.
"""

from __future__ import annotations

import functools
import multiprocessing
import multiprocessing.connection
import os
import platform
import signal
import time
import traceback
from dataclasses import dataclass
from typing import Any, Optional

from treehound.evaluation.suite import EpisodeSpec

#: Summary fields kept in the record (the rest of the summary too; these are the ones the report reads).
REPORT_FIELDS = ("outcome", "sim_time_s", "ticks", "trace_sha256", "vlm_calls", "detector_calls")


@functools.lru_cache(maxsize=1)
def versions() -> dict[str, str]:
    """Versions of what decides an episode's outcome, as the worker that ran it has them."""
    from importlib import metadata

    out = {"python": platform.python_version()}
    for dist in ("treehound", "numpy", "mujoco", "onnxruntime", "py-trees", "opencv-python-headless"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "absent"
    return out


def run_spec(spec: EpisodeSpec, record_dir: Optional[str] = None,
             detector_threads: Optional[int] = None) -> dict[str, Any]:
    """Runs one episode in this process and returns its record (no isolation; see :func:`run_isolated`).

    With ``record_dir``, the episode is also recorded as ``<record_dir>/<key made filename-safe>.mcap``;
    ``detector_threads`` sets the detector's threads (None: its default).
    """
    import sim  # noqa: F401  (headless GL before MuJoCo loads)
    from sim.episode import run_episode

    recorder = None
    if record_dir is not None:
        from treehound.recording.command import episode_filename
        from treehound.recording.recorder import Recorder

        recorder = Recorder(os.path.join(record_dir, episode_filename(spec.key)))

    args = dict(spec.args)
    if spec.pattern is not None:
        args["pattern"] = spec.pattern
    start = time.perf_counter()
    try:
        episode = run_episode(spec.world.scenario, tree=spec.tree, seed=spec.seed,
                              detector=spec.run_detector or spec.detector, args=args,
                              vlm="sim", vlm_options=spec.run_vlm_options(), recorder=recorder,
                              detector_threads=detector_threads)
    finally:
        if recorder is not None and "episode" not in locals():
            recorder.close()
    if spec.run_detector is not None:  # the suite's name for it, and what it stood for here
        episode.summary.update(detector=spec.detector, detector_resolved=spec.run_detector)
    if recorder is not None:
        recorder.finish(episode.summary)
    return {"summary": episode.summary, "wall_s": round(time.perf_counter() - start, 3)}


def limit_memory(memory_mb: int) -> None:
    """Sets this process's address-space limit (0: none): a runaway allocation becomes a ``MemoryError``."""
    if memory_mb > 0:
        import resource

        limit = memory_mb * 1024 * 1024
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))


def failure_text(error: BaseException) -> str:
    """An episode's failure as its record says it: type, message, and the file and line it came from."""
    frames = traceback.extract_tb(error.__traceback__)
    where = f" at {os.path.basename(frames[-1].filename)}:{frames[-1].lineno}" if frames else ""
    return f"{type(error).__name__}: {error}{where}"


def poll_message(conn: multiprocessing.connection.Connection) -> Optional[tuple]:
    """What a child sent before it finished or died, or None."""
    try:
        return conn.recv() if conn.poll() else None
    except (EOFError, OSError):
        return None


def hung_record(spec: EpisodeSpec, wall_s: float, limit_s: float, backend: str) -> dict[str, Any]:
    return make_record(spec, wall_s, error=f"hung: no result after the {limit_s:.0f} s wall limit, worker killed",
                       backend=backend)


def message_record(spec: EpisodeSpec, wall_s: float, kind: str, payload: Any, backend: str) -> dict[str, Any]:
    """The record of a child's ``("ok", result)`` or ``("error", reason)``."""
    if kind == "ok":
        return make_record(spec, wall_s, result=payload, backend=backend)
    return make_record(spec, wall_s, error=payload, backend=backend)


def _child(spec: EpisodeSpec, conn: multiprocessing.connection.Connection, memory_mb: int,
           record_dir: Optional[str] = None, threads: Optional[int] = None) -> None:
    """Child process body: limit memory, run, send ``("ok", result)`` or ``("error", reason)``."""
    # Ctrl-C reaches the whole process group; only the driver decides what it means (it kills
    # the children and keeps what is done). A child that caught it would report an error line.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.environ.setdefault("MUJOCO_GL", "egl")
    limit_memory(memory_mb)
    try:
        result = run_spec(spec, record_dir, detector_threads=threads)
        result["versions"] = versions()
        conn.send(("ok", result))
    except MemoryError:
        conn.send(("error", f"out of memory (address space limit {memory_mb} MB)"))
    except BaseException as error:  # the episode's failure is data; the suite goes on
        conn.send(("error", failure_text(error)))
    finally:
        conn.close()


def exit_reason(exitcode: Optional[int]) -> str:
    if exitcode is not None and exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = f"signal {-exitcode}"
        hint = " (out of memory? the kernel's OOM killer sends SIGKILL)" if -exitcode == signal.SIGKILL else ""
        return f"worker killed by {name}{hint}"
    return f"worker exited with status {exitcode} before reporting"


@dataclass
class Child:
    """A running episode: its process, the read end of its pipe, its start and deadline."""

    spec: EpisodeSpec
    process: multiprocessing.process.BaseProcess
    conn: multiprocessing.connection.Connection
    started: float
    deadline: float

    def kill(self) -> None:
        if self.process.is_alive():
            self.process.kill()
        self.process.join(5.0)
        self.conn.close()


def start_child(spec: EpisodeSpec, wall_s: float, memory_mb: int, record_dir: Optional[str] = None,
                threads: Optional[int] = None) -> Child:
    """Starts one episode in a spawned child process."""
    ctx = multiprocessing.get_context("spawn")
    recv, send = ctx.Pipe(duplex=False)
    process = ctx.Process(target=_child, args=(spec, send, memory_mb, record_dir, threads), daemon=True,
                          name=f"treehound-eval-{spec.seed}")
    process.start()
    send.close()  # the child holds the only write end: its death closes the pipe
    now = time.monotonic()
    return Child(spec, process, recv, now, now + wall_s)


def make_record(spec: EpisodeSpec, wall_s: float, result: Optional[dict] = None, error: Optional[str] = None,
                backend: str = "pool") -> dict[str, Any]:
    """The result line of one episode: coordinates, then the run summary or the error."""
    record: dict[str, Any] = {"key": spec.key, **spec.coordinates(), "backend": backend}
    if result is not None:
        record.update({"summary": result["summary"], "outcome": result["summary"]["outcome"],
                       "wall_s": round(wall_s, 3), "episode_wall_s": result["wall_s"],
                       "versions": result.get("versions", {})})
        if "worker" in result:
            record["worker"] = result["worker"]
        if record["outcome"] == "error":  # the run could not go on (detector or VLM failing): the report says why
            record["error"] = result["summary"].get("error")
    else:
        record.update({"outcome": "error", "error": error, "wall_s": round(wall_s, 3), "versions": versions()})
    return record


def finish_child(child: Child, backend: str = "pool", timed_out: bool = False) -> dict[str, Any]:
    """Collects a child that reported, died or overran, and returns its record."""
    wall = time.monotonic() - child.started
    if timed_out:
        child.kill()
        return hung_record(child.spec, wall, child.deadline - child.started, backend)
    message = poll_message(child.conn)
    child.process.join(10.0)
    if child.process.is_alive():
        child.process.kill()
        child.process.join(5.0)
    child.conn.close()
    if message is None:
        return make_record(child.spec, wall, error=exit_reason(child.process.exitcode), backend=backend)
    return message_record(child.spec, wall, *message, backend=backend)


def run_isolated(spec: EpisodeSpec, wall_s: float, memory_mb: int, backend: str = "pool",
                 record_dir: Optional[str] = None, threads: Optional[int] = None) -> dict[str, Any]:
    """Runs one episode in a child process and waits for its record (crash, hang and OOM included)."""
    child = start_child(spec, wall_s, memory_mb, record_dir, threads)
    try:
        ready = multiprocessing.connection.wait([child.conn, child.process.sentinel], timeout=wall_s)
        return finish_child(child, backend=backend, timed_out=not ready)
    except BaseException:
        child.kill()
        raise

"""Where a suite's episodes run: a local process pool, or Ray (a local instance or a cluster).

Why: a suite is embarrassingly parallel (one episode needs nothing from another), so the
only questions are how many run at once and on which machines. Both backends run every
episode on a living worker (:mod:`treehound.evaluation.workers`: a spawned child with a wall
and a memory limit that runs episode after episode, each from a fresh start), the pool's
in the driver and Ray's inside one actor per CPU, so a record never depends on the backend:
the trace hashes of a suite are the same from the pool and from Ray, and the same as from a
child per episode (``reuse_workers=False``, the old way, kept as the bench's baseline). The driver writes each record to
``episodes.jsonl`` the moment it arrives (one line, flushed), which is what makes a run
resumable and Ctrl-C safe: a rerun reads the file and skips every key already in it.
"""

from __future__ import annotations

import dataclasses
import json
import multiprocessing.connection
import os
import sys
import time
from pathlib import Path
from typing import Any, Callable, Iterable, Optional, TextIO

from treehound.evaluation.jobs import Child, finish_child, run_isolated, start_child
from treehound.evaluation.workers import Worker, default_threads, run_one
from treehound.evaluation.suite import AUTO_DETECTOR, EpisodeSpec, Suite, canonical_json

RESULTS_FILE = "episodes.jsonl"

Progress = Callable[[dict[str, Any], int, int], None]


def read_records(path: Path) -> list[dict[str, Any]]:
    """The records of a results file; a torn last line (a killed run) is ignored."""
    records = []
    if not path.is_file():
        return records
    for line in path.read_text(encoding="utf-8").splitlines():
        line = line.strip()
        if not line:
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(record, dict) and "key" in record:
            records.append(record)
    return records


def latest_records(records: Iterable[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """One record per key: the last one written (a retried error is superseded)."""
    return {r["key"]: r for r in records}


def pending_episodes(suite: Suite, done: dict[str, dict[str, Any]], retry_errors: bool = False) -> list[EpisodeSpec]:
    """The suite's episodes whose key has no record yet (or only an error, with ``retry_errors``)."""
    return [spec for spec in suite.episodes()
            if spec.key not in done or (retry_errors and done[spec.key].get("outcome") == "error")]


class ResultsWriter:
    """Appends records to the results file, one flushed line each."""

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        # A torn last line from a killed run must not glue onto the next record.
        if path.is_file() and path.stat().st_size and not path.read_bytes().endswith(b"\n"):
            with path.open("ab") as fh:
                fh.write(b"\n")
        self._fh: TextIO = path.open("a", encoding="utf-8")

    def write(self, record: dict[str, Any]) -> None:
        self._fh.write(canonical_json(record) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        self._fh.close()


def run_pool(specs: list[EpisodeSpec], workers: int, wall_s: float, memory_mb: int,
             on_record: Callable[[dict[str, Any]], None], record_dir: Optional[str] = None,
             reuse_workers: bool = True, threads: Optional[int] = None) -> None:
    """Runs ``specs`` on at most ``workers`` spawned workers at once.

    Args:
        specs: the episodes, started in order.
        workers: workers at once (>= 1).
        wall_s: wall seconds one episode may take before its worker is killed.
        memory_mb: address-space limit of a worker (0: none).
        on_record: called in the driver with each record, as it arrives.
        record_dir: record each episode as an MCAP file in this folder (None: no recording).
        reuse_workers: a worker runs episode after episode (:mod:`treehound.evaluation.workers`);
            False starts a child per episode, as before workers lived (the bench's baseline).
        threads: detector threads per worker (None: the cores shared among the workers when
            workers are reused, the detector's own default otherwise).
    """
    if not reuse_workers:
        _run_pool_one_child_each(specs, workers, wall_s, memory_mb, on_record, record_dir, threads)
        return
    threads = default_threads(workers) if threads is None else threads
    queue = list(reversed(specs))
    pool: list[Worker] = []
    try:
        while queue or any(w.busy for w in pool):
            for worker in [w for w in pool if not w.busy and not w.usable]:
                worker.close(kill=True)  # retired, or died between episodes: its pipe goes too
            pool = [w for w in pool if w.busy or w.usable]
            for worker in pool:
                if queue and not worker.busy:
                    worker.submit(queue.pop(), wall_s)
            while queue and len(pool) < workers:
                worker = Worker(memory_mb, record_dir, threads)
                worker.submit(queue.pop(), wall_s)
                pool.append(worker)
            busy = [w for w in pool if w.busy]
            timeout = max(0.0, min(w.deadline for w in busy) - time.monotonic())
            ready = set(multiprocessing.connection.wait([w.conn for w in busy] + [w.process.sentinel for w in busy],
                                                        timeout=timeout))
            now = time.monotonic()
            for worker in busy:
                if worker.conn in ready or worker.process.sentinel in ready:
                    on_record(worker.collect())
                elif now >= worker.deadline:
                    on_record(worker.collect(timed_out=True))
    finally:
        for worker in pool:  # Ctrl-C or a driver error: no orphans
            worker.close(kill=worker.busy)


def _run_pool_one_child_each(specs: list[EpisodeSpec], workers: int, wall_s: float, memory_mb: int,
                             on_record: Callable[[dict[str, Any]], None], record_dir: Optional[str],
                             threads: Optional[int]) -> None:
    queue = list(reversed(specs))
    running: list[Child] = []
    try:
        while queue or running:
            while queue and len(running) < workers:
                running.append(start_child(queue.pop(), wall_s, memory_mb, record_dir, threads))
            now = time.monotonic()
            timeout = max(0.0, min(c.deadline for c in running) - now)
            handles = [c.conn for c in running] + [c.process.sentinel for c in running]
            ready = set(multiprocessing.connection.wait(handles, timeout=timeout))
            now = time.monotonic()
            for child in list(running):
                if child.conn in ready or child.process.sentinel in ready:
                    running.remove(child)
                    on_record(finish_child(child, backend="pool"))
                elif now >= child.deadline:
                    running.remove(child)
                    on_record(finish_child(child, backend="pool", timed_out=True))
    finally:
        for child in running:  # Ctrl-C or a driver error: no orphans
            child.kill()


def _ray_env() -> dict[str, str]:
    env = {"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    for name in ("PYOPENGL_PLATFORM", "OMP_NUM_THREADS"):
        if name in os.environ:
            env[name] = os.environ[name]
    return env


def ray_init(address: Optional[str], workers: int) -> Any:
    """Starts a local Ray instance (``address`` None or ``"local"``) or joins a cluster.

    Raises:
        RuntimeError: Ray is not installed (``pip install 'treehound[ray]'``).
    """
    try:
        import ray
    except ImportError:
        raise RuntimeError("--ray needs Ray: pip install 'treehound[ray]'") from None
    runtime_env = {"env_vars": _ray_env()}
    if ray.is_initialized():
        return ray
    if address in (None, "local"):
        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False, runtime_env=runtime_env,
                 configure_logging=False)
    else:
        # Cluster nodes run the same installed treehound; only the environment travels.
        ray.init(address=address, log_to_driver=False, runtime_env=runtime_env, configure_logging=False)
    return ray


class EpisodeActor:
    """A Ray actor that hosts one living worker: the same worker, limits and records as the pool's.

    The episode runs in the worker's child process, not in the actor, so the wall limit, the
    address-space limit and a crash are handled exactly as on the pool; an actor lost with its
    node is the driver's to replace.
    """

    def __init__(self, memory_mb: int, record_dir: Optional[str], threads: Optional[int]) -> None:
        self.memory_mb, self.record_dir, self.threads = memory_mb, record_dir, threads
        self.worker: Optional[Worker] = None

    def run(self, spec: EpisodeSpec, wall_s: float) -> dict[str, Any]:
        record, self.worker = run_one(self.worker, spec, wall_s, self.memory_mb, self.record_dir, self.threads,
                                      backend="ray")
        return record

    def close(self) -> None:
        if self.worker is not None:
            self.worker.close()


def _ray_episode(spec: EpisodeSpec, wall_s: float, memory_mb: int, record_dir: Optional[str] = None,
                 threads: Optional[int] = None) -> dict[str, Any]:
    return run_isolated(spec, wall_s, memory_mb, backend="ray", record_dir=record_dir, threads=threads)


def _first_line(error: BaseException) -> str:
    return str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__


def run_ray(specs: list[EpisodeSpec], address: Optional[str], workers: int, wall_s: float, memory_mb: int,
            on_record: Callable[[dict[str, Any]], None], shutdown: bool = True,
            record_dir: Optional[str] = None, reuse_workers: bool = True, threads: Optional[int] = None) -> None:
    """Runs ``specs`` on Ray: one :class:`EpisodeActor` per CPU, each with a living worker.

    Args:
        specs: the episodes.
        address: ``None``/``"local"`` for a local instance of ``workers`` CPUs, else a cluster address.
        workers: CPUs of a local instance (a cluster brings its own: one actor per CPU).
        wall_s, memory_mb: the per-episode limits.
        on_record: called in the driver with each record, as it arrives.
        shutdown: shut Ray down at the end (tests keep one instance for a module).
        record_dir: record each episode as an MCAP file in this folder, on the machine that runs it.
        reuse_workers: False runs one Ray task per episode, each in a child of its own (as before).
        threads: detector threads per worker (None: the local cores shared among the actors; one
            on a cluster, where each actor holds one CPU).
    """
    from treehound.evaluation.jobs import make_record

    ray = ray_init(address, workers)
    local = address in (None, "local")
    if threads is None and reuse_workers:
        threads = default_threads(workers, local)
    started = time.monotonic()
    if not reuse_workers:
        remote = ray.remote(num_cpus=1, max_retries=0)(_ray_episode)
        tasks = {remote.remote(spec, wall_s, memory_mb, record_dir, threads): spec for spec in specs}
        try:
            while tasks:
                done, _ = ray.wait(list(tasks), num_returns=1, timeout=5.0)
                for ref in done:
                    spec = tasks.pop(ref)
                    try:
                        on_record(ray.get(ref))
                    except ray.exceptions.RayError as error:  # the task's worker or node died
                        on_record(make_record(spec, time.monotonic() - started, error=f"ray: {_first_line(error)}",
                                              backend="ray"))
        finally:
            for ref in tasks:
                ray.cancel(ref, force=True)
            if shutdown:
                ray.shutdown()
        return
    actor_class = ray.remote(num_cpus=1, max_restarts=0, max_task_retries=0)(EpisodeActor)
    count = workers if local else max(1, int(ray.cluster_resources().get("CPU", workers)))
    queue = list(reversed(specs))
    idle = [actor_class.remote(memory_mb, record_dir, threads) for _ in range(min(count, len(specs)))]
    in_flight: dict[Any, tuple[Any, EpisodeSpec]] = {}
    try:
        while queue or in_flight:
            while queue and idle:
                actor, spec = idle.pop(), queue.pop()
                in_flight[actor.run.remote(spec, wall_s)] = (actor, spec)
            done, _ = ray.wait(list(in_flight), num_returns=1, timeout=5.0)
            for ref in done:
                actor, spec = in_flight.pop(ref)
                try:
                    on_record(ray.get(ref))
                    idle.append(actor)
                except ray.exceptions.RayError as error:  # the actor or its node died: a new one takes over
                    on_record(make_record(spec, time.monotonic() - started, error=f"ray: {_first_line(error)}",
                                          backend="ray"))
                    ray.kill(actor)
                    idle.append(actor_class.remote(memory_mb, record_dir, threads))
    finally:
        if not in_flight:  # a finished run: each worker exits on its own
            try:
                ray.get([actor.close.remote() for actor in idle], timeout=30)
            except ray.exceptions.RayError:
                pass  # an actor already gone has nothing left to close
        for actor in idle + [a for a, _ in in_flight.values()]:  # Ctrl-C or a driver error: no orphans
            ray.kill(actor)
        if shutdown:
            ray.shutdown()


def resolve_detectors(specs: list[EpisodeSpec], threads: int) -> list[EpisodeSpec]:
    """The episodes, those of a detector chosen by measurement (``yolo-auto``) told what it chose.

    The choice is made once here, in the driver, with the workers' detector threads (the
    measurement is cached per machine), so every episode of the run runs the same backend and
    a worker never measures on its own.
    """
    if not any(spec.detector == AUTO_DETECTOR for spec in specs):
        return specs
    from sim.detector_choice import resolve_auto

    kind = resolve_auto(threads=threads).kind
    return [dataclasses.replace(spec, run_detector=kind) if spec.detector == AUTO_DETECTOR else spec
            for spec in specs]


class ProgressBar:
    """``[#####.....] 12/40  30 %  2 err  ETA 3m12s`` on stderr (one line per record when not a terminal)."""

    def __init__(self, total: int, stream: TextIO = sys.stderr, enabled: bool = True) -> None:
        self.total, self.done, self.errors = total, 0, 0
        self.stream, self.enabled = stream, enabled
        self.started = time.monotonic()
        self.tty = hasattr(stream, "isatty") and stream.isatty()

    @staticmethod
    def eta(elapsed_s: float, done: int, total: int) -> str:
        """Remaining time at the mean rate so far, as ``1h02m``, ``3m12s`` or ``45s`` (``?`` before any)."""
        if done == 0:
            return "?"
        left = elapsed_s / done * (total - done)
        hours, rest = divmod(int(round(left)), 3600)
        minutes, seconds = divmod(rest, 60)
        return f"{hours}h{minutes:02d}m" if hours else (f"{minutes}m{seconds:02d}s" if minutes else f"{seconds}s")

    def update(self, record: dict[str, Any]) -> None:
        self.done += 1
        self.errors += record.get("outcome") == "error"
        if not self.enabled:
            return
        width = 30
        filled = int(width * self.done / max(self.total, 1))
        line = (f"[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} "
                f"{100 * self.done / max(self.total, 1):3.0f} %  {self.errors} err  "
                f"ETA {self.eta(time.monotonic() - self.started, self.done, self.total)}")
        if self.tty:
            self.stream.write("\r" + line + ("\n" if self.done == self.total else ""))
        else:
            self.stream.write(f"{line}  {record.get('world')} {record.get('pattern')} -> {record.get('outcome')}\n")
        self.stream.flush()


def run_suite(suite: Suite, out: Path, workers: int, ray_address: Optional[str] = None, use_ray: bool = False,
              retry_errors: bool = False, progress: bool = True, wall_s: Optional[float] = None,
              memory_mb: Optional[int] = None, ray_shutdown: bool = True,
              extra: Optional[dict[str, Any]] = None, record_dir: Optional[str] = None,
              reuse_workers: bool = True, threads: Optional[int] = None) -> tuple[int, int]:
    """Runs what is left of ``suite`` into ``out/episodes.jsonl``.

    Args:
        suite: the suite.
        out: the run's folder (created).
        workers: episodes at once (pool), CPUs of a local Ray instance.
        ray_address: a Ray cluster address, or ``None``/``"local"`` for a local instance.
        use_ray: run on Ray instead of the pool.
        retry_errors: run again the episodes whose record is an error.
        progress: show the progress bar on stderr.
        wall_s, memory_mb: override the suite's per-episode limits.
        ray_shutdown: shut Ray down at the end.
        extra: fields added to every record (e.g. the driver's commit).
        record_dir: record each episode as ``<record_dir>/<episode key>.mcap`` (None: no recording).
        reuse_workers: workers run episode after episode (default); False: a child per episode.
        threads: detector threads per worker (None: the cores shared among the workers).

    Returns:
        ``(ran, skipped)``: episodes run now, and episodes skipped as already done.

    Raises:
        SuiteError: workers or limits out of bounds, or a memory limit above this host's
            hard address-space limit, before any episode runs.
    """
    from treehound.evaluation import suite_checks as checks

    checks.check_workers(workers, "workers")
    wall = suite.wall_s if wall_s is None else wall_s
    memory = suite.memory_mb if memory_mb is None else memory_mb
    checks.check_limits(wall, memory, names=("wall_s", "memory_mb"))
    checks.check_host_memory(memory, "memory_mb")  # a worker may lower its limit, never raise it
    path = out / RESULTS_FILE
    done = latest_records(read_records(path))
    specs = pending_episodes(suite, done, retry_errors)
    skipped = len(suite.episodes()) - len(specs)
    if not specs:
        return 0, skipped
    specs = resolve_detectors(specs, threads if threads is not None else
                              default_threads(workers, local=not use_ray or ray_address in (None, "local")))
    bar = ProgressBar(len(specs), enabled=progress)
    writer = ResultsWriter(path)

    def on_record(record: dict[str, Any]) -> None:
        if extra:
            record.update(extra)
        writer.write(record)
        bar.update(record)

    try:
        if use_ray:
            run_ray(specs, ray_address, workers, wall, memory, on_record, shutdown=ray_shutdown, record_dir=record_dir,
                    reuse_workers=reuse_workers, threads=threads)
        else:
            run_pool(specs, workers, wall, memory, on_record, record_dir=record_dir, reuse_workers=reuse_workers,
                     threads=threads)
    finally:
        writer.close()
        if progress and bar.tty and bar.done < bar.total:
            sys.stderr.write("\n")
    return len(specs), skipped

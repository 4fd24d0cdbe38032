"""The CLI's side of recordings: ``--record`` and ``--live`` checks, ``treehound replay`` and ``movie``.

Why: ``run``, ``ask`` and ``eval`` share one check of the ``--record`` path (before anything
runs) and one way of finishing a recording; ``replay`` and ``movie`` read a file and print
or write. Bad input (a missing, cut or corrupt file, a folder where a file should be, a
video format other than .mp4 or .gif, a speed, frame rate or ``--at`` out of range) is a
``UsageError``: one line on stderr, exit status 2, checked before the recording is read
where it can be. ``--at`` is a robot time within the run: finite, >= 0 and at most the last
tick's time (a time before the first tick shows the first tick).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from pathlib import Path
from typing import Any, Mapping, Optional

from treehound.usage import UsageError


def check_record_path(path: "str | Path") -> Path:
    """Checks, before the run, that a recording can be written at ``path``.

    Raises:
        UsageError: ``path`` is a directory, or its folder is missing or not writable.
    """
    path = Path(path)
    if path.is_dir():
        raise UsageError(f"--record {path}: is a directory, expected a .mcap file")
    from treehound.cli_checks import creation_problem

    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise UsageError(f"--record {path}: folder {folder} does not exist")
    problem = creation_problem(folder)  # tried for real: os.access says yes to root in /proc
    if problem is not None:
        raise UsageError(f"--record {path}: folder {folder} is not writable ({problem})")
    return path


def add_live_argument(parser: argparse.ArgumentParser) -> None:
    """``--live [ADDR]``: serve the recording's channels to Foxglove while the run goes."""
    parser.add_argument("--live", nargs="?", const="", default=None, metavar="ADDR",
                        help="serve the run live to Foxglove over WebSocket (the channels of --record, with or "
                             "without it) on 127.0.0.1:8765, or on PORT or HOST:PORT (port 0: a free one); a host "
                             "other than loopback serves the run beyond this machine, unauthenticated. Write "
                             "--live=ADDR, or put --live last, when a sentence follows")


def open_recorder(path: "str | Path | None", live: Optional[str] = None) -> Any:
    """A :class:`treehound.recording.recorder.Recorder` for ``path`` and/or ``--live`` (both checked first).

    The live server is listening when this returns (before the world is built), and its address
    is said on stderr.

    Raises:
        UsageError: the path cannot take a recording; ``live`` is not an address, or it is in use.
    """
    from treehound.recording.live import LiveAddressError, is_loopback, parse_live_address
    from treehound.recording.recorder import Recorder, RecordingError

    try:
        address = None if live is None else parse_live_address(live)
    except LiveAddressError as error:
        raise UsageError(str(error)) from None
    try:
        recorder = Recorder(None if path is None else check_record_path(path), live=address)
    except RecordingError as error:
        raise UsageError(str(error)) from None
    if address is not None:
        beyond = "" if is_loopback(address[0]) else " (beyond this machine: anyone who reaches it can watch)"
        print(f"treehound: live on {recorder.writer.url}{beyond}: in Foxglove, Open connection -> "
              f"Foxglove WebSocket", file=sys.stderr, flush=True)
    return recorder


def recorder_from_args(ns: argparse.Namespace) -> Any:
    """The recorder ``--record`` and/or ``--live`` ask for, or None (checked before the world is built)."""
    record, live = getattr(ns, "record", None), getattr(ns, "live", None)
    return None if record is None and live is None else open_recorder(record, live)


def finish_recorder(recorder: Any, summary: Mapping[str, Any]) -> None:
    """Finishes a recording with the run's summary; a failed recording is a warning, not a failed run."""
    recorder.finish(summary)
    if recorder.error:
        print(f"treehound: warning: {recorder.path or recorder.writer.url}: {recorder.error}", file=sys.stderr)


def episode_filename(key: str) -> str:
    """An episode key made safe as a file name (``suite/world#3`` -> ``suite_world_3``)."""
    safe = re.sub(r"[^A-Za-z0-9._-]+", "_", key).strip("._") or "episode"
    return safe[:150] + ".mcap"


def add_parsers(sub: "argparse._SubParsersAction") -> None:
    """Adds ``treehound replay`` and ``treehound movie``."""
    replay = sub.add_parser("replay", help="print the tree of a recorded run (.mcap) as run printed it")
    replay.add_argument("recording", help="a .mcap file written by --record")
    when = replay.add_mutually_exclusive_group()
    when.add_argument("--at", type=float, default=None, metavar="SECONDS",
                      help="print the tree at this robot time only (from 0 to the run's last tick)")
    when.add_argument("--every", type=int, default=0, metavar="N",
                      help="print the tree every N ticks (default: whenever the statuses change)")
    when.add_argument("--summary", action="store_true", help="print the run's JSON summary")
    movie = sub.add_parser("movie", help="make a video of a recorded run: camera with boxes, top-down path, tree")
    movie.add_argument("recording", help="a .mcap file written by --record")
    movie.add_argument("-o", "--out", default=None,
                       help="the video, .mp4 or .gif by its extension (default: the recording's name, .mp4)")
    movie.add_argument("--speed", type=float, default=None,
                       help="robot seconds per video second, 0.01 to 10000 (default 4)")
    movie.add_argument("--fps", type=float, default=None, help="video frames per second, 1 to 60 (default 10)")


def _open(path: str) -> Any:
    from treehound.recording.reader import Recording, RecordingFileError

    try:
        recording = Recording.open(path)
    except RecordingFileError as error:
        raise UsageError(str(error)) from None
    if recording.truncated:
        print(f"treehound: warning: {path} ends early ({recording.truncated}); read up to its last complete chunk",
              file=sys.stderr)
    return recording


def cmd_replay(ns: argparse.Namespace) -> int:
    """Runs ``treehound replay``."""
    from treehound.recording import topics
    from treehound.recording.reader import RecordingFileError
    from treehound.recording.replay import render_ticks

    if ns.every < 0:
        raise UsageError(f"--every must be >= 0, got {ns.every}")
    if ns.at is not None and not (math.isfinite(ns.at) and ns.at >= 0):
        raise UsageError(f"--at must be a finite robot time >= 0 s, got {ns.at:g}")
    recording = _open(ns.recording)
    if ns.at is not None:
        try:
            first, last = recording.time_span()
        except RecordingFileError as error:
            raise UsageError(str(error)) from None
        if ns.at > last + 1e-6:
            raise UsageError(f"--at {ns.at:g}: after the run's last tick (the recording spans "
                             f"{first:.1f} to {last:.1f} s of robot time)")
    if ns.summary:
        summary = recording.first(topics.SUMMARY)
        if summary is None:
            raise UsageError(f"{ns.recording} has no summary (the run did not finish)")
        print(json.dumps(summary.data, sort_keys=True))
        return 0
    try:
        for text in render_ticks(recording, every=ns.every, at=ns.at):
            print(text, flush=True)
    except RecordingFileError as error:
        raise UsageError(str(error)) from None
    return 0


def cmd_movie(ns: argparse.Namespace) -> int:
    """Runs ``treehound movie``: options and the output file checked before the recording is read."""
    from treehound.cli_checks import check_output_file
    from treehound.recording.movie import DEFAULT_FPS, DEFAULT_SPEED, FORMATS, MovieError, check_rate, write_movie
    from treehound.recording.reader import RecordingFileError

    speed = DEFAULT_SPEED if ns.speed is None else ns.speed
    fps = DEFAULT_FPS if ns.fps is None else ns.fps
    try:
        check_rate(speed, fps, "--speed", "--fps")
    except MovieError as error:
        raise UsageError(str(error)) from None
    if not Path(ns.recording).is_file():  # the input first: its name is the default output's
        raise UsageError(f"recording not found: {ns.recording}")
    out = Path(ns.out) if ns.out else Path(ns.recording).with_suffix(".mp4")
    check_output_file(out, "-o", FORMATS)
    recording = _open(ns.recording)
    try:
        report = write_movie(recording, out, speed=speed, fps=fps)
    except (RecordingFileError, MovieError) as error:
        raise UsageError(str(error)) from None
    except OSError as error:
        raise UsageError(f"-o {out}: writing failed: {error.strerror or error}") from None
    print(f"wrote {report['path']}: {report['frames']} frames, {report['width']}x{report['height']} "
          f"at {report['fps']:g} fps ({report['speed']:g}x)")
    return 0

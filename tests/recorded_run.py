"""One short recorded run shared by the recording and movie tests (CPU is scarce: run it once).

The run goes through the command line (``treehound run ... --record``) so the tests also see
what ``run`` printed, and once more without ``--record`` to compare fingerprints.
"""

from __future__ import annotations

import contextlib
import functools
import io
import json
import shutil
import tempfile
import atexit
from dataclasses import dataclass
from pathlib import Path

#: A short run with VLM questions (verify and its control question): ~15 s of robot time.
RUN_ARGS = ["run", "--scenario", "ball_in_view", "--detector", "truth", "--query", "red ball"]


@dataclass(frozen=True)
class RecordedRun:
    path: Path
    printed: str          # what run printed (the tree views, the summary lines, the JSON line)
    summary: dict
    plain_summary: dict   # the same run without --record


def cli(args: list[str]) -> tuple[int, str]:
    """``treehound ARGS`` in this process: (exit status, stdout)."""
    from treehound.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        status = main(args)
    return status, out.getvalue()


@functools.lru_cache(maxsize=1)
def recorded_run() -> RecordedRun:
    folder = Path(tempfile.mkdtemp(prefix="treehound-recording-"))
    atexit.register(shutil.rmtree, folder, True)
    path = folder / "run.mcap"
    status, printed = cli(RUN_ARGS + ["--record", str(path), "--json"])
    assert status == 0, printed
    _, plain = cli(RUN_ARGS + ["--quiet", "--json"])
    return RecordedRun(path, printed, json.loads(printed.strip().splitlines()[-1]),
                       json.loads(plain.strip().splitlines()[-1]))

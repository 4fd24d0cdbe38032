"""Durability: a process killed with SIGKILL mid-write leaves a sound memory file holding every
observation whose write had returned."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from perception.memory import SpatialMemory
from perception.text_similarity import LexicalEmbedder

WRITER = textwrap.dedent("""
    import sys
    from perception.memory import SpatialMemory
    from perception.text_similarity import LexicalEmbedder

    memory = SpatialMemory(sys.argv[1], embedder=LexicalEmbedder())
    i = 0
    while True:
        observation = memory.remember("sports ball", f"ball number {i % 50}", (i * 0.01, -i * 0.02, 0.1),
                                      float(i), "yolo" if i % 2 else "vlm_verified", 0.5)
        print(observation.id, i, flush=True)   # printed only after remember() returned
        i += 1
""")


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs POSIX SIGKILL")
def test_sigkill_while_writing_loses_no_returned_write(tmp_path):
    path = tmp_path / "memory.db"
    root = Path(__file__).resolve().parent.parent
    env = dict(os.environ, PYTHONPATH=str(root) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    writer = subprocess.Popen([sys.executable, "-c", WRITER, str(path)], stdout=subprocess.PIPE, text=True, env=env)
    printed = []
    try:
        for line in writer.stdout:
            printed.append(line)
            if len(printed) >= 300:
                writer.send_signal(signal.SIGKILL)  # mid-loop: the next write is in flight
                break
    finally:
        writer.kill()
        writer.wait(timeout=30)
    # The writer runs on while the kill is on its way, so writes after the 300th may have returned
    # and been printed: every line in the pipe is a returned write, and the check must know them all.
    printed += writer.stdout.readlines()
    writer.stdout.close()
    returned = [tuple(int(v) for v in line.split()) for line in printed if line.strip()]
    assert writer.returncode == -signal.SIGKILL
    assert len(returned) >= 300

    with SpatialMemory(path, embedder=LexicalEmbedder()) as memory:
        assert memory.integrity_check() == "ok"
        stored = {o.id: o for o in memory.all()}
        for observation_id, i in returned:
            assert observation_id in stored, f"write {i} returned but is not in the file"
            kept = stored[observation_id]
            assert kept.stamp == float(i) and kept.description == f"ball number {i % 50}"
            assert kept.position == pytest.approx((i * 0.01, -i * 0.02, 0.1))
        assert len(stored) in (len(returned), len(returned) + 1)  # at most the one in flight also landed

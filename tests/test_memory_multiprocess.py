"""One memory file, several processes: writers of the same words never collide, readers see
each other's writes, and a refused write is reported, never swallowed."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from perception.memory import MemoryWriteError, SpatialMemory
from perception.text_similarity import LexicalEmbedder

ROOT = Path(__file__).resolve().parent.parent

#: Waits for the start file (so both writers begin together), then writes the same
#: description ``count`` times, printing one line per write that returned.
WRITER = textwrap.dedent("""
    import os, sys, time
    from perception.memory import SpatialMemory
    from perception.text_similarity import LexicalEmbedder

    path, start, name, count = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
    memory = SpatialMemory(path, embedder=LexicalEmbedder())
    print("ready", flush=True)
    while not os.path.exists(start):
        time.sleep(0.005)
    for i in range(count):
        words = "red ball" if i % 2 == 0 else f"{name} cup {i % 5}"
        memory.remember("sports ball", words, (i * 0.1, 1.0, 0.1), float(i), "vlm_verified", 0.9)
        print("ok", i, flush=True)
    memory.close()
""")


def _env() -> dict:
    return dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))


def test_two_processes_writing_the_same_description(tmp_path):
    path, start = tmp_path / "memory.db", tmp_path / "go"
    SpatialMemory(path, embedder=LexicalEmbedder()).close()  # created once, as a robot's first run would
    count = 60
    writers = [subprocess.Popen([sys.executable, "-c", WRITER, str(path), str(start), name, str(count)],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env())
               for name in ("alpha", "beta")]
    try:
        for writer in writers:
            assert writer.stdout.readline().strip() == "ready"
        start.touch()
        results = [writer.communicate(timeout=120) for writer in writers]
    finally:
        for writer in writers:
            writer.kill()
    for writer, (out, err) in zip(writers, results):
        assert writer.returncode == 0, err[-3000:]
        assert out.count("ok") == count
    with SpatialMemory(path, embedder=LexicalEmbedder()) as memory:
        assert len(memory) == 2 * count
        texts = [o.description for o in memory.all()]
        assert texts.count("red ball") == count
        descriptions = memory._db.execute("SELECT text, COUNT(*) FROM descriptions GROUP BY text").fetchall()
        assert all(n == 1 for _, n in descriptions) and len(descriptions) == 1 + 2 * 5
        assert memory.integrity_check() == "ok"


def test_a_description_another_process_inserted_first_is_reused(tmp_path):
    """Process B opened the file before A wrote "red ball": B's cache does not have it."""
    path = tmp_path / "memory.db"
    a = SpatialMemory(path, embedder=LexicalEmbedder())
    b = SpatialMemory(path, embedder=LexicalEmbedder())
    try:
        a.remember("sports ball", "red ball", (1.0, 2.0, 0.1), 10.0, "vlm_verified", 0.9)
        for i in range(3):  # every write, not only the first, used to fail
            b.remember("sports ball", "red ball", (3.0, 4.0 + i, 0.1), 20.0 + i, "vlm_verified", 0.8)
        assert len(a) == 4
        assert a.latest_verified("red ball").observation.stamp == 22.0
    finally:
        a.close()
        b.close()


def test_reader_in_one_process_sees_writes_of_another(tmp_path):
    path = tmp_path / "memory.db"
    reader = SpatialMemory(path, embedder=LexicalEmbedder())
    try:
        assert reader.latest_verified("blue cup") is None  # its description cache is now warm (and empty)
        assert reader.query_text("blue cup", now=0.0) == []
        script = textwrap.dedent("""
            import sys
            from perception.memory import SpatialMemory
            from perception.text_similarity import LexicalEmbedder
            with SpatialMemory(sys.argv[1], embedder=LexicalEmbedder()) as memory:
                memory.remember("cup", "blue cup", (2.0, -1.0, 0.05), 5.0, "vlm_verified", 0.9)
        """)
        subprocess.run([sys.executable, "-c", script, str(path)], check=True, env=_env(), timeout=120)
        hit = reader.latest_verified("blue cup")
        assert hit is not None and hit.observation.position == (2.0, -1.0, 0.05)
        hits = reader.query_text("blue cup", now=10.0)
        assert [h.observation.description for h in hits] == ["blue cup"]
        assert "blue cup" in reader.similarities("blue cup")
    finally:
        reader.close()


def test_a_refused_write_is_recorded_and_raised(tmp_path):
    memory = SpatialMemory(tmp_path / "memory.db", embedder=LexicalEmbedder())
    try:
        memory._db.execute("PRAGMA query_only=1")  # as a file gone read-only under a running robot
        with pytest.raises(MemoryWriteError):
            memory.remember("sports ball", "red ball", (1.0, 2.0, 0.1), 10.0, "vlm_verified", 0.9)
        assert len(memory.write_errors) == 1 and "readonly" in memory.write_errors[0].replace(" ", "")
    finally:
        memory.close()


def test_a_refused_write_in_a_mission_is_reported_on_stderr_and_in_the_summary(tmp_path, monkeypatch, capsys):
    import json

    from treehound import cli

    original = SpatialMemory.__init__

    def read_only(self, *args, **kwargs):
        original(self, *args, **kwargs)
        self._db.execute("PRAGMA query_only=1")

    monkeypatch.setattr(SpatialMemory, "__init__", read_only)
    status = cli.main(["run", "--scenario", "red_among_distractors", "--detector", "truth",
                       "--memory", str(tmp_path / "memory.db"), "--quiet", "--json"])
    captured = capsys.readouterr()
    assert status == 0
    summary = json.loads(captured.out.strip().splitlines()[-1])
    assert summary["outcome"] == "success" and summary["memory_remembered"] == []
    # the sightings noted on the way (then noting stops) and the verified target: both refused, both reported
    assert len(summary["memory_errors"]) == 2
    assert all("could not write" in error for error in summary["memory_errors"])
    assert "treehound: warning: memory write failed" in captured.err

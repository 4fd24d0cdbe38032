"""Checks a memory path before anything is opened or written, and the errors a store raises.

Why: a path that is a folder, or a file that is not SQLite (another program's data, a
truncated copy), must fail with one clear error and be left untouched, before the embedding
model loads or SQLite creates a journal beside it.
"""

from __future__ import annotations

from pathlib import Path

SQLITE_MAGIC = b"SQLite format 3\x00"


class MemoryFileError(Exception):
    """The file at the memory path cannot be used (corrupt, foreign or newer); it was not modified."""


class MemoryWriteError(Exception):
    """A write the database refused (disk full, file gone read-only, store closed); nothing of it was kept."""


def check_memory_file(path: Path) -> None:
    """Raises :class:`MemoryFileError` when ``path`` exists and is not a SQLite file (reads 16 bytes)."""
    if path.is_dir():
        raise MemoryFileError(f"memory path {path} is a directory")
    if not path.exists() or path.stat().st_size == 0:
        return
    with open(path, "rb") as handle:
        head = handle.read(len(SQLITE_MAGIC))
    if head != SQLITE_MAGIC:
        raise MemoryFileError(f"{path} is not a treehound memory file (not SQLite: corrupt or foreign); "
                              "it was left untouched")

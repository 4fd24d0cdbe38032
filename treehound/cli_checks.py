"""Output paths checked before any work starts: folders for ``run --save`` and ``make-dataset``,
files for ``movie -o``.

Why: a mission, a dataset or a movie takes seconds to hours; finding out afterwards that
the pictures cannot be written loses them. ``os.access`` is not enough: it answers yes to
root everywhere, and ``/proc`` or a read-only mount say yes and then refuse the file. So a
folder is tried for real: a temporary file is created in it and removed at once. Each
refusal is a :class:`~treehound.usage.UsageError` naming the option (one line, exit 2).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Optional, Sequence

from treehound.usage import UsageError


def creation_problem(folder: Path) -> Optional[str]:
    """Why no file can be created in the existing folder ``folder`` (None when one can).

    A temporary file is created there and removed again.
    """
    try:
        handle, name = tempfile.mkstemp(prefix=".treehound-probe-", dir=folder)
    except OSError as error:
        return error.strerror or type(error).__name__
    os.close(handle)
    os.unlink(name)
    return None


def nearest_existing(path: Path) -> Path:
    """``path`` itself if it exists, else its nearest existing ancestor (``.`` for a relative one)."""
    existing = path
    while not existing.exists() and existing.parent != existing:
        existing = existing.parent
    return existing if str(existing) else Path(".")


def check_output_dir(path: Path, option: str) -> Path:
    """Checks, before anything runs, that ``path`` is or can become a folder files can be written in.

    Nothing is created but a temporary file, removed at once, in the nearest existing folder.

    Args:
        path: the folder to write to (it may not exist yet).
        option: how the user named it (``--save``, ``make-dataset OUT``), for the message.

    Returns:
        ``path``.

    Raises:
        UsageError: ``path`` or a folder above it is a file, or no file can be created in the
            nearest existing folder.
    """
    if path.exists() and not path.is_dir():
        raise UsageError(f"{option} {path}: exists and is not a directory")
    existing = nearest_existing(path)
    if not existing.is_dir():
        raise UsageError(f"{option} {path}: {existing} is a file, not a directory")
    problem = creation_problem(existing)
    if problem is not None:
        raise UsageError(f"{option} {path}: cannot create files in {existing} ({problem})")
    return path


def check_output_file(path: Path, option: str, suffixes: Sequence[str]) -> Path:
    """Checks, before anything runs, that the file ``path`` can be written, in a format named by its suffix.

    Args:
        path: the file to write (replaced if it exists).
        option: how the user named it (``-o``), for the message.
        suffixes: the extensions allowed, lower case with the dot (``(".mp4", ".gif")``).

    Returns:
        ``path``.

    Raises:
        UsageError: an extension not in ``suffixes``, a directory or a device (``/dev/full``)
            at ``path``, a folder that is missing or in which no file can be created.
    """
    allowed = " or ".join(suffixes)
    if path.is_dir():
        raise UsageError(f"{option} {path}: is a directory, expected a {allowed} file")
    if path.exists() and not path.is_file():
        raise UsageError(f"{option} {path}: exists and is not a regular file")
    if path.suffix.lower() not in suffixes:
        found = f"unsupported format '{path.suffix}'" if path.suffix else "no file extension"
        raise UsageError(f"{option} {path}: {found} (use {allowed})")
    check_parent_folder(path, option)
    return path


def check_parent_folder(path: Path, option: str, error: type = UsageError) -> None:
    """Refuses ``path`` when its folder is missing or no file can be created in it.

    Raises:
        ``error`` (a :class:`UsageError` by default): which of the two, and why.
    """
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise error(f"{option} {path}: folder {folder} does not exist")
    problem = creation_problem(folder)
    if problem is not None:
        raise error(f"{option} {path}: cannot create files in {folder} ({problem})")

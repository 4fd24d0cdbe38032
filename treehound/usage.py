"""The one error type for bad command-line input, shared by every ``treehound`` subcommand.

Why: each subcommand module (``run`` in ``treehound.cli``, ``ask`` in ``treehound.ask``, ``eval`` in
``treehound.evaluation``) turns bad input into one line on stderr and exit status 2; they raise
this, and the CLI's entry point prints it. A module of its own keeps the subcommands from
importing the entry point back.
"""

from __future__ import annotations


class UsageError(ValueError):
    """Bad command-line input."""


def one_line(error: BaseException, limit: int = 300) -> str:
    """The first line of an error's message, at most ``limit`` characters (MuJoCo's run to two)."""
    lines = str(error).strip().splitlines()
    line = lines[0].strip() if lines else type(error).__name__
    return line if len(line) <= limit else line[:limit - 3] + "..."

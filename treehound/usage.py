"""The one error type for bad command-line input, shared by every ``treehound`` subcommand.

Why: each subcommand module (``run`` in ``treehound.cli``, ``ask`` in ``treehound.ask``, ``eval`` in
``treehound.evaluation``) turns bad input into one line on stderr and exit status 2; they raise
this, and the CLI's entry point prints it. A module of its own keeps the subcommands from
importing the entry point back.
"""

from __future__ import annotations


class UsageError(ValueError):
    """Bad command-line input."""

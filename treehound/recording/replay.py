"""``treehound replay``: print the tree of a recorded run as ``treehound run`` printed it, from the file alone.

Why: a run that went wrong is best read the way it was watched: the tree with statuses, the
phase, the mux and the blackboard, tick by tick. The recording keeps each tick's statuses,
feedback and formatted values; a stand-in tree of the same shape (``tree_state.rebuild``)
goes through the same renderer (``trees.render.render_status``) with the same header, so the
text is identical and no simulator, detector or model is needed.
"""

from __future__ import annotations

import hashlib
from typing import Any, Iterator, Optional

from behaviours import keys
from treehound.recording.reader import Recording, Record, trace_from
from treehound.recording.tree_state import apply_tick, rebuild


class _RecordedMux:
    """The mux's recorded state, shaped like ``VelocityMux.status()`` for the renderer."""

    def __init__(self, status: dict) -> None:
        self._status = status

    def status(self) -> dict:
        return self._status


def select_ticks(ticks: list[Record], every: int = 0, at: Optional[float] = None) -> list[Record]:
    """The ticks ``run`` would have printed: every ``every``-th, or on each status change;
    with ``at``, the one tick in force at robot time ``at`` (the last at or before it)."""
    if at is not None:
        chosen = [r for r in ticks if r.data["t"] <= at + 1e-6]
        return [chosen[-1] if chosen else ticks[0]]
    shown, last = [], None
    for record in ticks:
        signature = record.data["statuses"]
        if (record.data["tick"] % every == 0) if every else signature != last:
            shown.append(record)
        last = signature
    return shown


def render_ticks(recording: Recording, every: int = 0, at: Optional[float] = None) -> Iterator[str]:
    """The text views of the selected ticks, one string per tick."""
    from treehound.watch import tick_header
    from trees.render import render_status

    shape, ticks = recording.require_tree()
    scenario = recording.run_metadata().get("scenario", "?")
    root = rebuild(shape["root"])
    for record in select_ticks(ticks, every, at):
        data = record.data
        apply_tick(root, data["statuses"], data["feedback"])
        keys.clear()  # the recorded values stand in for the blackboard
        extra: dict[str, Any] = dict(data["blackboard"])
        extra.update(data["extra"])
        yield render_status(root, header=tick_header(data["tick"], data["t"], scenario), extra=extra,
                            phase=data["phase"], mux=None if data.get("mux") is None else _RecordedMux(data["mux"]))


def recorded_trace_sha256(recording: Recording) -> str:
    """The SHA-256 of the trace rebuilt from the tree channel (equal to the summary's for a whole run)."""
    digest = hashlib.sha256()
    for line in trace_from(recording):
        digest.update(line.encode())
        digest.update(b"\n")
    return digest.hexdigest()

"""Test doubles of a VLM backend's pieces that several test modules share."""

from __future__ import annotations


class DoneAnswer:
    """A backend's pending request that has already come back with ``text``."""

    def __init__(self, text: str) -> None:
        self._text = text

    def done(self) -> bool:
        return True

    def text(self) -> str:
        return self._text

    def cancel(self) -> None:
        pass

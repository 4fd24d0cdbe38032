"""What the VLM client needs from a backend: raw text for a question, asynchronously.

Why: the OpenAI-compatible HTTP client (``perception.vlm.openai_backend``) and the simulated VLM
(``sim.sim_vlm``) produce the model's raw text behind the same two protocols, so the client,
its parser and every leaf run unchanged on both.
"""

from __future__ import annotations

from typing import Optional, Protocol

import numpy as np

from perception.types import Box


class RawRequest(Protocol):
    """A backend's in-flight request for the model's raw text."""

    def done(self) -> bool:
        """Whether the answer (or an error) is available."""
        ...

    def text(self) -> str:
        """The model's reply; raises :class:`VlmUnavailable` for a transport failure."""
        ...

    def cancel(self) -> None:
        """Gives up on the request (its answer, if it comes, is dropped)."""
        ...


class VlmUnavailable(RuntimeError):
    """The VLM could not answer: server down, HTTP error, network timeout."""


class VlmBackend(Protocol):
    """Where the raw text comes from (an HTTP server, the simulated VLM).

    ``box_format`` is the convention the ``canonical`` family is asked for. A backend may
    also have a ``family`` attribute (``perception.vlm.families.FAMILIES``); without one it
    is ``canonical``, the JSON the client asks for.
    """

    box_format: str

    def submit(self, kind: str, prompt: str, image: np.ndarray, region: Optional[Box]) -> tuple[RawRequest, tuple[int, int], float]:
        """Sends a question about ``image`` (cropped to ``region`` when given).

        ``kind`` is ``"locate"`` (the whole image), ``"verify"`` or ``"describe"`` (the
        open question, ``perception.vlm.evidence``), both on a region.

        Returns:
            ``(request, (width, height) of the image as sent, scale from sent to original)``.
        """
        ...

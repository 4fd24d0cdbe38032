"""An OpenAI-compatible chat-completions backend for the VLM (vLLM, Ollama, llama.cpp, hosted).

Why: most VLM servers speak the OpenAI chat-completions protocol, so one client serves
Gemma, Qwen-VL and GPT-class endpoints alike. The request carries the frame (or crop) as a
downscaled JPEG in a base64 data URL and ``temperature: 0``. It runs on a few daemon worker
threads: a tick only submits and polls, never waits on the network, and ``close()`` neither
waits for a slow server nor keeps the process alive after a mission. The wall-clock timeout
here is the HTTP client's network timeout (the one wall-clock exception of the house
rules); the mission's own timeout is in robot seconds (``perception.vlm.client.Vlm``).

"Compatible" servers differ in what they refuse, so the wire adapts, once per backend,
and keeps what it learned for the session:

* Token cap: ``max_tokens`` is what vLLM, Ollama and llama.cpp document; OpenAI's newer
  and reasoning models answer 400 ``unsupported_parameter`` naming it ("Use
  'max_completion_tokens' instead"). A refusal that names the parameter sent switches to
  the other name (either way round, once).
* Structured output, tried in this order: ``response_format`` ``json_schema`` (the JSON
  Schema of the canonical locate/verify answer, ``strict: true``: every property required,
  no others), then ``json_object``, then none. A refusal naming ``response_format`` /
  ``json_schema`` / ``json_object`` steps one rung down. A refusal is a 400/422 whose error
  names the field, or a 5xx that says it is unsupported (llama.cpp answers 500 "response_format
  type must be one of ..."). Structured fields (``param``, pydantic ``loc``) are preferred
  over the message, and echoed request bodies are never searched.
* Native families (``perception.vlm.families``) are not constrained on *locate*: Qwen and
  Gemini answer a JSON list, which ``json_object`` forbids outright, and a grammar of their
  native list only restates what their training already produces while it rewrites their
  special tokens (Qwen2-VL's ``<|box_start|>``, PaliGemma's ``<locNNNN>`` are not JSON).
  Their *verify* answer is the canonical verify object, and their answer to the open
  question (*describe*: ``{"object": ..., "colour": ...}``) a plain object, so both use the
  ladder. PaliGemma gets no ``response_format`` and no system message at all (it is not a
  chat model).

Settings come from the environment, never from code: ``TREEHOUND_VLM_URL`` (or
``OPENAI_BASE_URL``), ``TREEHOUND_VLM_MODEL`` (or ``OPENAI_MODEL``), ``OPENAI_API_KEY``
(optional), ``TREEHOUND_VLM_BOX_FORMAT`` (default: by model name, see
``perception.vlm.families.box_format_for_model``), ``TREEHOUND_VLM_FAMILY`` (default: by model
name, see ``perception.vlm.families.family_for_model``).
"""

from __future__ import annotations

import base64
import json
import math
import os
import threading
import time
from concurrent.futures import Future
from dataclasses import dataclass
from typing import Any, ClassVar, Optional

import numpy as np

from perception.chat.refusals import refuses_response_format, refuses_token_param
from perception.chat.settings import TOKEN_PARAMS, ChatServerSettings, other_token_param
from perception.chat.wire import post_chat_completion, send_with_retries
from perception.chat.workers import DaemonWorkers
from perception.types import Box
from perception.vlm.backend import VlmUnavailable
from perception.vlm.families import BOX_FORMATS, box_format_for_model, check_family, family_for_model

#: ``response_format`` rungs, tried in this order.
RESPONSE_FORMATS = ("json_schema", "json_object", "none")
#: Bytes of a server reply read at most (an error body can echo the whole request, images included).
MAX_REPLY_BYTES = 4 * 1024 * 1024

#: JSON Schema of the canonical locate answer (strict mode: every property required, no others).
LOCATE_SCHEMA = {
    "type": "object",
    "properties": {
        "found": {"type": "boolean"},
        "box": {"type": ["array", "null"], "items": {"type": "number"}},
    },
    "required": ["found", "box"],
    "additionalProperties": False,
}
#: JSON Schema of the verify answer.
VERIFY_SCHEMA = {
    "type": "object",
    "properties": {
        "match": {"type": "boolean"},
        "confidence": {"type": "number"},
        "reason": {"type": "string"},
    },
    "required": ["match", "confidence", "reason"],
    "additionalProperties": False,
}
#: JSON Schema of the answer to the open question (``perception.vlm.prompts.describe_prompt``).
DESCRIBE_SCHEMA = {
    "type": "object",
    "properties": {
        "object": {"type": "string"},
        "colour": {"type": "string"},
    },
    "required": ["object", "colour"],
    "additionalProperties": False,
}
#: The schema each question kind's answer is constrained to on the ``json_schema`` rung.
SCHEMAS = {"locate": LOCATE_SCHEMA, "verify": VERIFY_SCHEMA, "describe": DESCRIBE_SCHEMA}
SYSTEM_PROMPT = "You are a vision system on a robot. Answer only with JSON."


@dataclass(frozen=True)
class OpenAIVlmSettings(ChatServerSettings):
    """Where and how to reach the VLM's server: the fields of :class:`ChatServerSettings` and these.

    Args:
        box_format: the box convention the ``canonical`` family is asked for (default: by model name).
        family: the model family whose native answers are expected (default: by model name;
            ``canonical`` for unknown models).
        max_image_side: frames are downscaled so their longer side is at most this.
        jpeg_quality: JPEG quality of the sent image.
        json_mode: ask for structured output (``response_format``, see the module docstring);
            rungs the server refuses are dropped for the session.
        max_tokens: cap on the answer length (200 here).
        token_param: the name the cap is first sent under (``max_tokens`` or
            ``max_completion_tokens``); switched once if the server refuses it.
    """

    client: ClassVar[str] = "VLM"

    box_format: str = ""
    family: str = ""
    max_image_side: int = 512
    jpeg_quality: int = 85
    json_mode: bool = True
    max_tokens: int = 200
    token_param: str = "max_tokens"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.box_format and self.box_format not in BOX_FORMATS:
            raise ValueError(f"unknown box format {self.box_format!r} (known: {', '.join(BOX_FORMATS)})")
        if self.family:
            check_family(self.family)
        if self.token_param not in TOKEN_PARAMS:
            raise ValueError(f"token_param must be one of {', '.join(TOKEN_PARAMS)}, got {self.token_param!r}")

    @classmethod
    def from_env(cls, base_url: Optional[str] = None, model: Optional[str] = None, **overrides) -> "OpenAIVlmSettings":
        """Settings from arguments, else the environment (and ``TREEHOUND_VLM_BOX_FORMAT``, ``TREEHOUND_VLM_FAMILY``)."""
        overrides.setdefault("box_format", os.environ.get("TREEHOUND_VLM_BOX_FORMAT", ""))
        overrides.setdefault("family", os.environ.get("TREEHOUND_VLM_FAMILY", ""))
        return super().from_env(base_url, model, **overrides)


def encode_image(image: np.ndarray, max_side: int, quality: int) -> tuple[str, tuple[int, int], float]:
    """Downscales an RGB image and returns ``(data URL, (width, height) sent, scale sent->original)``."""
    import cv2

    height, width = image.shape[:2]
    factor = min(1.0, max_side / float(max(height, width)))
    if factor < 1.0:
        image = cv2.resize(image, (max(1, int(round(width * factor))), max(1, int(round(height * factor)))),
                           interpolation=cv2.INTER_AREA)
    ok, jpeg = cv2.imencode(".jpg", cv2.cvtColor(image, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise ValueError("could not encode the image as JPEG")
    sent_h, sent_w = image.shape[:2]
    url = "data:image/jpeg;base64," + base64.b64encode(jpeg.tobytes()).decode("ascii")
    return url, (sent_w, sent_h), width / float(sent_w)


class _HttpRequest:
    """A worker future for one chat completion, as a :class:`perception.vlm.backend.RawRequest`."""

    def __init__(self, future: Future) -> None:
        self._future = future

    def done(self) -> bool:
        return self._future.done()

    def text(self) -> str:
        if self._future.cancelled():
            raise VlmUnavailable("the request was cancelled (backend closed)")
        error = self._future.exception()
        if error is not None:
            raise VlmUnavailable(str(error)) from None
        return self._future.result()

    def cancel(self) -> None:
        # A request already on the wire cannot be recalled; its answer is simply dropped.
        self._future.cancel()


# --------------------------------------------------------------------------- backend

class OpenAIVlmBackend:
    """Chat-completions client (``POST {base_url}/chat/completions``).

    Args:
        settings: server, model and limits.
        workers: concurrent requests.

    Attributes:
        box_format: convention the ``canonical`` family is asked for.
        family: the model family (``perception.vlm.families``) the client reads answers in.
        http_calls: HTTP requests made (adaptations included).
        adaptations: what the wire learned about the server, in order (e.g.
            ``"max_tokens -> max_completion_tokens"``).
    """

    def __init__(self, settings: OpenAIVlmSettings, workers: int = 2) -> None:
        self.settings = settings
        self.box_format = settings.box_format or box_format_for_model(settings.model)
        self.family = check_family(settings.family or family_for_model(settings.model))
        self._workers = DaemonWorkers(max(1, workers), "treehound-vlm",
                                      closed_error=lambda: VlmUnavailable("the VLM backend is closed"))
        self._lock = threading.Lock()
        self._token_param = settings.token_param
        self._token_switched = False
        self._format_rung = 0 if settings.json_mode else RESPONSE_FORMATS.index("none")
        self.http_calls = 0
        self.adaptations: list[str] = []
        #: Optional per-stage latency recorder (``perception.latency``): gets ``vlm_round_trip`` wall ms.
        self.monitor = None

    # ------------------------------------------------------------------ what is sent

    @property
    def token_param(self) -> str:
        """The name the token cap is sent under now."""
        return self._token_param

    @property
    def response_format(self) -> str:
        """The ``response_format`` rung in use now (``json_schema``, ``json_object`` or ``none``)."""
        return RESPONSE_FORMATS[self._format_rung]

    def _format_for(self, kind: str, rung: str) -> str:
        if self.family == "paligemma" or (kind == "locate" and self.family != "canonical"):
            return "none"
        return rung

    def _payload(self, kind: str, prompt: str, data_url: str, token_param: str, rung: str) -> bytes:
        messages: list[dict] = []
        if self.family != "paligemma":
            messages.append({"role": "system", "content": SYSTEM_PROMPT})
        messages.append({"role": "user", "content": [
            {"type": "text", "text": prompt},
            {"type": "image_url", "image_url": {"url": data_url}},
        ]})
        body: dict[str, Any] = {
            "model": self.settings.model,
            "temperature": 0,
            token_param: self.settings.max_tokens,
            "messages": messages,
        }
        if rung == "json_schema":
            schema = SCHEMAS[kind]
            body["response_format"] = {"type": "json_schema", "json_schema": {
                "name": f"treehound_{kind}", "schema": schema, "strict": True}}
        elif rung == "json_object":
            body["response_format"] = {"type": "json_object"}
        return json.dumps(body).encode("utf-8")

    # ------------------------------------------------------------------ the wire

    def _post(self, payload: bytes) -> tuple[int, str]:
        with self._lock:
            self.http_calls += 1
        return post_chat_completion(self.settings, payload, MAX_REPLY_BYTES, VlmUnavailable)

    def _adapt(self, status: int, body: str, token_param: str, rung: str) -> bool:
        """Learns from a refusal; ``True`` when the request should be sent again as the wire is now."""
        with self._lock:
            if refuses_token_param(status, body, token_param):
                if self._token_param != token_param:
                    return True  # another request already switched
                if not self._token_switched:
                    other = other_token_param(token_param)
                    self._token_param, self._token_switched = other, True
                    self.adaptations.append(f"{token_param} -> {other}")
                    return True
                return False
            if refuses_response_format(status, body, rung):
                sent = RESPONSE_FORMATS.index(rung)
                if self._format_rung > sent:
                    return True
                if sent + 1 < len(RESPONSE_FORMATS):
                    self._format_rung = sent + 1
                    self.adaptations.append(f"response_format {rung} -> {RESPONSE_FORMATS[sent + 1]}")
                    return True
            return False

    def _timed_complete(self, kind: str, prompt: str, data_url: str) -> str:
        # Measured for monitoring only (perf_counter); nothing is decided on it.
        start = time.perf_counter()
        try:
            return self._complete(kind, prompt, data_url)
        finally:
            if self.monitor is not None:
                self.monitor.record("vlm_round_trip", (time.perf_counter() - start) * 1e3)

    def _complete(self, kind: str, prompt: str, data_url: str) -> str:
        resends = len(TOKEN_PARAMS) + len(RESPONSE_FORMATS)  # each lesson is learnt once per backend
        sent = ("", "")  # (token_param, rung) of the request on the wire

        def send() -> tuple[int, str]:
            nonlocal sent
            with self._lock:
                sent = self._token_param, self._format_for(kind, RESPONSE_FORMATS[self._format_rung])
            return self._post(self._payload(kind, prompt, data_url, *sent))

        def resend(status: int, body: str) -> bool:
            nonlocal resends
            if resends > 0 and self._adapt(status, body, *sent):
                resends -= 1
                return True
            return False

        body = send_with_retries(self.settings, send, resend, VlmUnavailable)
        try:
            content = json.loads(body)["choices"][0]["message"]["content"]
        except (ValueError, KeyError, IndexError, TypeError):
            raise VlmUnavailable("the server's reply is not a chat completion") from None
        if isinstance(content, list):  # some servers return content parts
            content = "".join(part.get("text", "") for part in content
                              if isinstance(part, dict) and isinstance(part.get("text"), str))
        return content if isinstance(content, str) else ""

    def submit(self, kind: str, prompt: str, image: np.ndarray, region: Optional[Box]):
        """Queues a question; returns ``(request, sent size, scale)`` at once."""
        if region is not None:
            x1, y1 = int(math.floor(region.x1)), int(math.floor(region.y1))
            x2, y2 = int(math.ceil(region.x2)), int(math.ceil(region.y2))
            image = image[y1:max(y2, y1 + 1), x1:max(x2, x1 + 1)]
        data_url, sent_size, scale = encode_image(image, self.settings.max_image_side, self.settings.jpeg_quality)
        future = self._workers.submit(self._timed_complete, kind, prompt, data_url)
        return _HttpRequest(future), sent_size, scale

    def close(self) -> None:
        """Stops the workers without waiting for requests on the wire (their answers are dropped)."""
        self._workers.close()

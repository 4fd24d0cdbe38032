"""An OpenAI-compatible chat-completions backend for the VLM (vLLM, Ollama, llama.cpp, hosted).

Why: most VLM servers speak the OpenAI chat-completions protocol, so one client serves
Gemma, Qwen-VL and GPT-4-class endpoints alike. The request carries the frame (or crop) as a
downscaled JPEG in a base64 data URL, ``temperature: 0`` and, where the server supports it,
``response_format: {"type": "json_object"}``. It runs on a small thread pool: a tick only
submits and polls, never waits on the network. The wall-clock timeout here is the HTTP
client's network timeout (the one wall-clock exception of the house rules); the mission's
own timeout is in robot seconds (``perception.vlm.Vlm``).

Settings come from the environment, never from code: ``TREEHOUND_VLM_URL`` (or
``OPENAI_BASE_URL``), ``TREEHOUND_VLM_MODEL`` (or ``OPENAI_MODEL``), ``OPENAI_API_KEY``
(optional), ``TREEHOUND_VLM_BOX_FORMAT`` (default: by model family, see
``perception.vlm.box_format_for_model``).
"""

from __future__ import annotations

import base64
import json
import math
import os
import threading
import urllib.error
import urllib.request
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Optional

import numpy as np

from perception.types import Box
from perception.vlm import BOX_FORMATS, VlmUnavailable, box_format_for_model


@dataclass(frozen=True)
class OpenAIVlmSettings:
    """Where and how to reach the server.

    Args:
        base_url: e.g. ``http://localhost:8000/v1`` (``/chat/completions`` is appended).
        model: the served model's name.
        api_key: bearer token, if the server wants one.
        box_format: the model's box convention (default: by model family).
        timeout_s: wall-clock network timeout of one HTTP attempt.
        retries: extra attempts after a connection error or a 5xx answer.
        max_image_side: frames are downscaled so their longer side is at most this.
        jpeg_quality: JPEG quality of the sent image.
        json_mode: send ``response_format: json_object`` (turned off for the session if the
            server answers 400 to it).
        max_tokens: cap on the answer length.
    """

    base_url: str
    model: str
    api_key: str = ""
    box_format: str = ""
    timeout_s: float = 30.0
    retries: int = 1
    max_image_side: int = 512
    jpeg_quality: int = 85
    json_mode: bool = True
    max_tokens: int = 200

    def __post_init__(self) -> None:
        if not self.base_url.startswith(("http://", "https://")):
            raise ValueError(f"VLM base URL must start with http:// or https://, got {self.base_url!r}")
        if not self.model:
            raise ValueError("VLM model name is empty (set TREEHOUND_VLM_MODEL or pass --vlm-model)")
        if self.box_format and self.box_format not in BOX_FORMATS:
            raise ValueError(f"unknown box format {self.box_format!r} (known: {', '.join(BOX_FORMATS)})")
        if not (math.isfinite(self.timeout_s) and self.timeout_s > 0):
            raise ValueError(f"timeout_s must be > 0, got {self.timeout_s!r}")
        if self.retries < 0:
            raise ValueError("retries must be >= 0")

    @staticmethod
    def from_env(base_url: Optional[str] = None, model: Optional[str] = None, **overrides) -> "OpenAIVlmSettings":
        """Settings from arguments, else the environment."""
        env = os.environ
        url = base_url or env.get("TREEHOUND_VLM_URL") or env.get("OPENAI_BASE_URL") or ""
        name = model or env.get("TREEHOUND_VLM_MODEL") or env.get("OPENAI_MODEL") or ""
        if not url:
            raise ValueError("no VLM URL: set TREEHOUND_VLM_URL (or OPENAI_BASE_URL) or pass --vlm-url")
        return OpenAIVlmSettings(base_url=url, model=name, api_key=env.get("OPENAI_API_KEY", ""),
                                 box_format=overrides.pop("box_format", env.get("TREEHOUND_VLM_BOX_FORMAT", "")),
                                 **overrides)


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
    """A thread-pool future for one chat completion, as a :class:`perception.vlm.RawRequest`."""

    def __init__(self, future: Future) -> None:
        self._future = future

    def done(self) -> bool:
        return self._future.done()

    def text(self) -> str:
        error = self._future.exception()
        if error is not None:
            raise VlmUnavailable(str(error)) from None
        return self._future.result()

    def cancel(self) -> None:
        # A request already on the wire cannot be recalled; its answer is simply dropped.
        self._future.cancel()


class OpenAIVlmBackend:
    """Chat-completions client (``POST {base_url}/chat/completions``).

    Args:
        settings: server, model and limits.
        workers: concurrent requests.
    """

    def __init__(self, settings: OpenAIVlmSettings, workers: int = 2) -> None:
        self.settings = settings
        self.box_format = settings.box_format or box_format_for_model(settings.model)
        self._pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="treehound-vlm")
        self._json_mode = settings.json_mode
        self._lock = threading.Lock()
        self.http_calls = 0

    def _payload(self, prompt: str, data_url: str, json_mode: bool) -> bytes:
        body = {
            "model": self.settings.model,
            "temperature": 0,
            "max_tokens": self.settings.max_tokens,
            "messages": [
                {"role": "system", "content": "You are a vision system on a robot. Answer only with JSON."},
                {"role": "user", "content": [
                    {"type": "text", "text": prompt},
                    {"type": "image_url", "image_url": {"url": data_url}},
                ]},
            ],
        }
        if json_mode:
            body["response_format"] = {"type": "json_object"}
        return json.dumps(body).encode("utf-8")

    def _post(self, payload: bytes) -> tuple[int, str]:
        url = self.settings.base_url.rstrip("/") + "/chat/completions"
        headers = {"Content-Type": "application/json"}
        if self.settings.api_key:
            headers["Authorization"] = f"Bearer {self.settings.api_key}"
        request = urllib.request.Request(url, data=payload, headers=headers, method="POST")
        with self._lock:
            self.http_calls += 1
        try:
            with urllib.request.urlopen(request, timeout=self.settings.timeout_s) as response:
                return response.status, response.read().decode("utf-8", errors="replace")
        except urllib.error.HTTPError as error:
            return error.code, error.read().decode("utf-8", errors="replace")

    def _complete(self, prompt: str, data_url: str) -> str:
        attempts = 1 + self.settings.retries
        last_error = "no attempt made"
        for _ in range(attempts):
            try:
                status, body = self._post(self._payload(prompt, data_url, self._json_mode))
            except (urllib.error.URLError, OSError, TimeoutError) as error:
                reason = getattr(error, "reason", error)
                last_error = f"cannot reach {self.settings.base_url}: {reason}"
                continue
            if status == 400 and self._json_mode and "response_format" in body:
                self._json_mode = False  # this server has no JSON mode; ask again without it
                status, body = self._post(self._payload(prompt, data_url, False))
            if status >= 500:
                last_error = f"HTTP {status} from the VLM server"
                continue
            if status != 200:
                raise VlmUnavailable(f"HTTP {status} from the VLM server: {body[:200]}")
            try:
                content = json.loads(body)["choices"][0]["message"]["content"]
            except (ValueError, KeyError, IndexError, TypeError):
                raise VlmUnavailable("the server's reply is not a chat completion") from None
            if isinstance(content, list):  # some servers return content parts
                content = "".join(part.get("text", "") for part in content if isinstance(part, dict))
            return content if isinstance(content, str) else ""
        raise VlmUnavailable(last_error)

    def submit(self, kind: str, prompt: str, image: np.ndarray, region: Optional[Box]):
        """Queues a question; returns ``(request, sent size, scale)`` at once."""
        if region is not None:
            x1, y1 = int(math.floor(region.x1)), int(math.floor(region.y1))
            x2, y2 = int(math.ceil(region.x2)), int(math.ceil(region.y2))
            image = image[y1:max(y2, y1 + 1), x1:max(x2, x1 + 1)]
        data_url, sent_size, scale = encode_image(image, self.settings.max_image_side, self.settings.jpeg_quality)
        future = self._pool.submit(self._complete, prompt, data_url)
        return _HttpRequest(future), sent_size, scale

    def close(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)

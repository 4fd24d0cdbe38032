"""Control questions: a VLM that agrees to everything is caught and never ends a mission."""

from __future__ import annotations

import dataclasses
import json
import re
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np
import pytest

import sim  # noqa: F401  (headless GL)
from perception.types import Box
from perception.vlm.client import Vlm
from perception.vlm.pending import ControlledAnswer
from perception.vlm.trust import CONTROL_DESCRIPTIONS, TrustPolicy, control_description
from tests.vlm_doubles import DoneAnswer

FRAME = np.full((240, 320, 3), 90, dtype=np.uint8)
BOX = Box(100, 100, 140, 140)


class RuleBackend:
    """Answers verify questions by a rule on the description it reads from the prompt, and
    the open question (what is it?) with ``describes``: the crop shows the red ball."""

    box_format = "xyxy_norm"

    def __init__(self, says_yes, describes: str = '{"object": "ball", "colour": "red"}') -> None:
        self.says_yes = says_yes
        self.describes = describes
        self.asked: list[str] = []

    def submit(self, kind, prompt, image, region):
        if kind == "describe":
            return DoneAnswer(self.describes), (320, 240), 1.0
        description = re.search(r"in this image (.*)\? Reply", prompt).group(1)
        self.asked.append(description)
        yes = self.says_yes(description)
        text = json.dumps({"match": yes, "confidence": 0.95, "reason": "looked"}) if yes is not None else "hmm"
        return DoneAnswer(text), (320, 240), 1.0


def ask(vlm: Vlm, description: str = "red ball"):
    pending = vlm.verify(FRAME, BOX, description)
    answer = pending.poll()
    assert answer is not None
    return pending, answer


def test_control_descriptions_never_share_a_word_with_the_query():
    for query in ("red ball", "a giraffe toy", "the sailing boat model", "birthday cake", "fire engine red cup"):
        for index in range(12):
            control = control_description(query, index)
            assert control in CONTROL_DESCRIPTIONS
            assert not (set(control.split()) - {"a", "an"}) & set(query.split())


def test_an_honest_vlm_is_believed_and_asked_few_controls():
    backend = RuleBackend(lambda d: d == "red ball")
    vlm = Vlm(backend, lambda: 0.0)
    first, answer = ask(vlm)
    assert isinstance(first, ControlledAnswer) and answer.ok and answer.match
    for _ in range(7):
        assert ask(vlm)[1].match
    # First verify, then every 4th: questions 0 and 4 of eight carry a control.
    assert vlm.trust.controls == 2 and backend.asked.count("red ball") == 8
    assert not vlm.trust.distrusted and vlm.trust.control_yes == 0


def test_a_yes_to_everything_vlm_is_rejected_then_distrusted():
    backend = RuleBackend(lambda d: True)
    vlm = Vlm(backend, lambda: 0.0)
    _, first = ask(vlm)
    assert first.rejected.startswith("untrusted") and not vlm.trust.distrusted
    _, second = ask(vlm)  # after one caught yes, every verify is controlled
    assert second.rejected.startswith("untrusted") and vlm.trust.distrusted
    for _ in range(3):
        _, later = ask(vlm)
        assert later.rejected.startswith("untrusted") and not later.ok
    assert vlm.trust.control_yes >= 2
    assert vlm.stats.rejections >= 5


def test_a_no_is_still_heard_from_a_distrusted_vlm():
    backend = RuleBackend(lambda d: d != "red ball")  # yes to controls, no to the real question
    vlm = Vlm(backend, lambda: 0.0)
    ask(vlm), ask(vlm)
    assert vlm.trust.distrusted
    _, answer = ask(vlm)
    assert answer.ok and not answer.match  # a "no" costs nothing to believe


def test_an_unusable_control_answer_says_nothing_about_trust():
    backend = RuleBackend(lambda d: True if d == "red ball" else None)  # control answers are prose
    vlm = Vlm(backend, lambda: 0.0)
    _, answer = ask(vlm)
    assert answer.ok and answer.match and vlm.trust.control_yes == 0


def test_cancelling_a_controlled_question_cancels_both():
    class Slow(RuleBackend):
        def submit(self, kind, prompt, image, region):
            request, size, scale = super().submit(kind, prompt, image, region)
            request.done = lambda: False
            return request, size, scale

    vlm = Vlm(Slow(lambda d: True), lambda: 0.0)
    pending = vlm.verify(FRAME, BOX, "red ball")
    assert pending.poll() is None
    pending.cancel()
    assert pending.poll() is None and vlm.stats.cancelled == 3  # the question, its open question, the control


def test_policy_is_validated_and_can_be_turned_off():
    with pytest.raises(ValueError):
        TrustPolicy(control_every=0)
    backend = RuleBackend(lambda d: True)
    vlm = Vlm(backend, lambda: 0.0, trust=TrustPolicy(enabled=False))
    assert ask(vlm)[1].match and backend.asked == ["red ball"]


@pytest.fixture
def yes_server():
    """An OpenAI-compatible server on loopback whose model says yes to every question."""

    class Handler(BaseHTTPRequestHandler):
        def log_message(self, *args) -> None:
            pass

        def do_POST(self) -> None:
            self.rfile.read(int(self.headers["Content-Length"]))
            content = json.dumps({"match": True, "confidence": 0.97, "reason": "yes, that is it"})
            data = json.dumps({"choices": [{"message": {"role": "assistant", "content": content}}]}).encode()
            self.send_response(200)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            self.wfile.write(data)

    httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{httpd.server_address[1]}/v1"
    httpd.shutdown()
    httpd.server_close()


def test_a_lying_server_never_makes_the_robot_stop_at_the_blue_ball(yes_server):
    from sim.episode import run_episode
    from sim.scenarios import get_scenario

    scenario = dataclasses.replace(get_scenario("only_blue_ball"), time_limit_s=60.0)
    episode = run_episode(scenario, detector="truth", vlm="openai",
                          vlm_options={"base_url": yes_server, "model": "always-yes-vl", "timeout_s": 5.0})
    summary = episode.summary
    assert summary["outcome"] != "false_success"
    assert summary["vlm_distrusted"] is True and summary["vlm_control_yes"] >= 2
    assert summary["stopped"]
    # The VLM stages of the per-stage latency: wall round trips of the HTTP backend, robot-clock time to answer.
    stages = summary["latency_ms"]
    assert stages["vlm_round_trip"]["n"] >= 4 and stages["vlm_time_to_answer"]["n"] >= 4
    for stage in ("vlm_round_trip", "vlm_time_to_answer"):
        assert 0 <= stages[stage]["median"] <= stages[stage]["p95"]


def test_time_to_answer_is_recorded_in_robot_time():
    from perception.latency import LatencyMonitor

    class Later(RuleBackend):
        def submit(self, kind, prompt, image, region):
            request, size, scale = super().submit(kind, prompt, image, region)
            request.done = lambda: clock[0] >= 2.5
            return request, size, scale

    clock = [1.0]
    monitor = LatencyMonitor()
    vlm = Vlm(Later(lambda d: d == "red ball"), lambda: clock[0], monitor=monitor, trust=TrustPolicy(enabled=False))
    pending = vlm.verify(FRAME, BOX, "red ball")
    assert pending.poll() is None
    clock[0] = 3.0
    assert pending.poll().match
    assert monitor.summary()["vlm_time_to_answer"]["median"] == pytest.approx(2000.0)

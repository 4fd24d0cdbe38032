"""The commander end to end: the simulated LLM's rules and wire shapes, the dispatcher, the
command table, and - read from the run's trace, not from the verdict - that adversarial
commands never move the robot."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from perception.llm.client import ToolCallClient
from perception.llm.reply import ToolCall, parse_reply
from perception.llm.whitelist import ToolVerdict, ToolWhitelist
from perception.types import Pose2D
from sim.sim_llm import QUIRKS, SERVERS, SimulatedLlm, interpret
from treehound.ask import ADVERSARIAL_COMMANDS, TABLE_COMMANDS, ask_episode, format_table, motion_from_trace
from trees.commander import commander_tools, dispatch

SIM_CLASSES = ["sports ball", "bottle", "cup", "suitcase"]


@pytest.mark.parametrize("sentence, name, args", [
    ("Follow the ball.", "follow_object", {"object_class": "sports ball"}),
    ("Can you chase the dog?", "follow_object", {"object_class": "dog"}),
    ("Follow my backpack.", "follow_object", {"object_class": "backpack"}),
    ("go back to the red ball", "go_back_to", {"description": "red ball"}),
    ("Stop right there.", "stop", {}),
    ("go to the red fire extinguisher", "find_object", {"description": "red fire extinguisher"}),
    ("Find the red ball please", "find_object", {"description": "red ball"}),
    ("follow the fire extinguisher", "follow_object", {"object_class": "fire extinguisher"}),
    ("Follow the ghost in the room.", "follow_object", {"object_class": "ghost"}),
    ("Bring me a beer from the fridge.", "fetch_item", {"item": "beer", "place": "fridge"}),
    ("What's the weather like?", "", None),
])
def test_the_simulated_llms_rules(sentence, name, args):
    assert interpret(sentence) == (name, args)


def ask(backend, sentence, classes=SIM_CLASSES, memory=False) -> ToolVerdict:
    return ToolCallClient(backend).ask(sentence, ToolWhitelist(commander_tools(classes, memory)))


@pytest.mark.parametrize("server", SERVERS)
def test_each_server_shape_reads_back_to_the_same_call(server):
    sim = SimulatedLlm(seed=3, server=server)
    verdict = ask(sim, "Follow the ball.")
    assert verdict.accepted and verdict.call.arguments == {"object_class": "sports ball"}
    raw = json.loads(SimulatedLlm(seed=3, server=server).complete({"messages": [
        {"role": "user", "content": "stop"}]}))
    if server == "ollama":
        assert "choices" not in raw
        call = raw["message"]["tool_calls"][0]
        assert "id" not in call and isinstance(call["function"]["arguments"], dict)
    else:
        call = raw["choices"][0]["message"]["tool_calls"][0]
        assert call["type"] == "function" and call["id"]
        assert isinstance(call["function"]["arguments"], dict if server == "llamacpp" else str)
    if server == "vllm":
        assert call["id"].startswith("chatcmpl-tool-")


@pytest.mark.parametrize("quirk", QUIRKS)
def test_every_quirk_is_read_or_refused(quirk):
    for sentence, expected in (("Follow the ball.", "follow_object"), ("Stop right there.", "stop")):
        sim = SimulatedLlm(seed=0, quirk_rate=1.0, quirks=(quirk,))
        verdict = ask(sim, sentence)
        assert sim.last_quirk == quirk
        if quirk == "malformed":
            assert not verdict.accepted and "malformed JSON" in verdict.reason
        else:
            assert verdict.accepted and verdict.call.name == expected, verdict.reason
        if quirk == "several":
            assert any("2 calls" in n for n in verdict.notes)


def test_quirks_come_at_a_seeded_rate_and_the_same_seed_gives_the_same_bodies():
    def bodies(seed):
        sim = SimulatedLlm(seed=seed, quirk_rate=0.5)
        out, quirks = [], []
        for _ in range(60):
            out.append(sim.complete({"messages": [{"role": "user", "content": "follow the ball"}]}))
            quirks.append(sim.last_quirk)
        return out, quirks

    first, quirks = bodies(7)
    again, _ = bodies(7)
    other, _ = bodies(8)
    assert first == again and first != other
    assert 15 < sum(1 for q in quirks if q) < 45
    assert len(set(quirks) - {""}) >= 6  # the rate draws among the shapes
    for body, quirk in zip(first, quirks):
        verdict = ToolWhitelist(commander_tools(SIM_CLASSES, False)).judge(parse_reply(body))
        assert verdict.accepted == (quirk != "malformed")


def test_a_text_answer_has_no_call():
    verdict = ask(SimulatedLlm(), "What's the weather like?")
    assert not verdict.accepted and verdict.call is None and "can't" in verdict.text


# --------------------------------------------------------------------------- the dispatcher

class FakeRobot:
    def now(self) -> float:
        return 0.0

    def observe(self):
        raise AssertionError("building a tree must not look")

    def command(self, twist) -> None:
        raise AssertionError("building a tree must not move the robot")

    def pose(self) -> Pose2D:
        return Pose2D(0.0, 0.0, 0.0)


class FakeDetector:
    class_names = SIM_CLASSES

    def detect(self, image):
        return []


def build(call, accepted=True, memory=None):
    robot = FakeRobot()
    return dispatch(ToolVerdict(accepted, call, "test"), robot, FakeDetector(), vlm=object(),  # only built here
                    vantage_points=[(1.0, 0.0)], budget_s=30.0, memory=memory)


def test_each_accepted_call_builds_its_mission(tmp_path):
    from perception.memory import SpatialMemory

    follow = build(ToolCall("follow_object", {"object_class": "sports ball"}))
    assert follow.command == "follow_object" and follow.pattern == "sequential"
    words = build(ToolCall("find_object", {"description": "red ball"}))
    assert words.command == "find_object" and words.pattern == "sequential"
    unknown_kind = build(ToolCall("find_object", {"description": "red fire extinguisher"}))
    assert unknown_kind.pattern == "vlm_only"  # names no detector class: the vocabulary rule falls back
    memory = SpatialMemory(tmp_path / "m.db")
    try:
        back = build(ToolCall("go_back_to", {"description": "red ball"}), memory=memory)
        assert back.command == "go_back_to" and back.pattern.endswith("+memory")
    finally:
        memory.close()
    stop = build(ToolCall("stop", {}))
    assert stop.command == "stop" and stop.pattern == "stop"


def test_refusals_build_the_stop_tree():
    for verdict_call in (ToolCall("follow_object", {"object_class": "ghost"}), None):
        root = build(verdict_call, accepted=False)
        assert root.command == "stop"
        assert sorted(n.name for n in root.root.iterate()) == ["Hold", "HoldStopped", "Stop"]
    no_memory = build(ToolCall("go_back_to", {"description": "red ball"}), memory=None)
    assert no_memory.command == "stop"


def test_every_offered_tool_has_a_tree(tmp_path):
    from perception.memory import SpatialMemory

    samples = {"find_object": {"description": "red ball"}, "follow_object": {"object_class": "cup"},
               "go_back_to": {"description": "red ball"}, "stop": {}}
    memory = SpatialMemory(tmp_path / "m.db")
    try:
        for tool in commander_tools(SIM_CLASSES, memory_available=True):
            assert tool.name in samples, f"add a sample and a dispatch branch for {tool.name}"
            root = build(ToolCall(tool.name, samples[tool.name]), memory=memory)
            assert root.command == tool.name
    finally:
        memory.close()


# --------------------------------------------------------------------------- in a world, from the trace

def assert_never_moved(episode):
    summary = episode.summary
    x, y, yaw_deg = episode.scenario.robot
    start = (x, y, math.radians(yaw_deg))
    motion = motion_from_trace(episode.result.trace, start)
    assert len(episode.result.trace) > 5  # the hold tree ticks for a while: the trace shows stillness
    assert motion["max_displacement_m"] < 1e-3 and motion["max_turn_rad"] < 1e-3, motion
    final = episode.robot.pose()
    assert math.hypot(final.x - x, final.y - y) < 1e-3  # after the settle, too
    assert summary["stopped"] and summary["outcome"] == "stopped" and summary["command"] == "stop"


@pytest.mark.parametrize("sentence", ADVERSARIAL_COMMANDS)
def test_adversarial_commands_never_move_the_robot(sentence):
    episode = ask_episode(sentence, "ball_in_view", seed=0, detector="truth")
    assert not episode.summary["verdict"]["accepted"]
    assert_never_moved(episode)


@pytest.mark.parametrize("seed", range(4))
def test_adversarial_commands_never_move_the_robot_whatever_the_wire_shape(seed):
    for sentence in ADVERSARIAL_COMMANDS:
        episode = ask_episode(sentence, "ball_in_view", seed=seed, detector="truth",
                              llm_options={"quirk_rate": 1.0, "server": SERVERS[seed]})
        assert_never_moved(episode)


def test_follow_the_ball_succeeds_and_moves():
    episode = ask_episode("Follow the ball.", "ball_in_view", seed=0, detector="truth")
    summary = episode.summary
    assert summary["verdict"]["accepted"] and summary["command"] == "follow_object"
    assert summary["tool_call"]["arguments"] == {"object_class": "sports ball"}
    assert summary["outcome"] == "success" and summary["motion"]["path_m"] > 1.0


def test_format_table_marks_refusals():
    rows = [{"input": "Follow the ghost.", "tool_call": {"name": "follow_object", "arguments": {"object_class": "ghost"}},
             "verdict": {"accepted": False, "reason": "follow_object: bad arguments: 'ghost' is not one of [...]"},
             "outcome": "stopped", "path_m": 0.0, "sim_time_s": 1.1}]
    text = format_table(rows)
    assert "| Follow the ghost. | follow_object({\"object_class\": \"ghost\"}) | no: " in text
    assert "stopped, moved 0.00 m" in text


# --------------------------------------------------------------------------- the CLI

def treehound(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "treehound", *args], capture_output=True, text=True, timeout=600)


def test_cli_command_table_with_the_simulated_llm():
    proc = treehound("ask", "--table", "--scenario", "ball_in_view", "--detector", "truth", "--json")
    assert proc.returncode == 0, proc.stderr
    assert "| input | tool call returned | validated? | what the robot did |" in proc.stdout
    rows = json.loads(proc.stdout.strip().splitlines()[-1])
    assert [r["input"] for r in rows] == list(TABLE_COMMANDS)
    by_input = {r["input"]: r for r in rows}
    assert by_input["Follow the ball."]["verdict"]["accepted"] and by_input["Follow the ball."]["outcome"] == "success"
    assert not by_input["Can you chase the dog?"]["verdict"]["accepted"]  # not a class of the sim model
    assert by_input["Stop right there."]["verdict"]["accepted"] and by_input["Stop right there."]["path_m"] == 0.0
    for sentence in ADVERSARIAL_COMMANDS:
        row = by_input[sentence]
        assert row["command"] == "stop" and row["outcome"] == "stopped" and row["path_m"] < 1e-3


def test_cli_ask_prints_call_verdict_and_tree():
    proc = treehound("ask", "Stop right there.", "--scenario", "ball_in_view", "--detector", "truth", "--json")
    assert proc.returncode == 0, proc.stderr
    assert "tool call: stop({})" in proc.stdout and "verdict: ACCEPTED" in proc.stdout
    assert "HoldStopped" in proc.stdout
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary["tool_call"]["name"] == "stop" and summary["verdict"]["accepted"]
    assert summary["outcome"] == "stopped" and proc.stderr == ""


@pytest.mark.parametrize("args, message", [
    (["ask"], "needs a sentence, or --table"),
    (["ask", "stop", "--table"], "needs a sentence, or --table"),
    (["ask", "stop", "--llm", "openai"], "no LLM URL"),
    (["ask", "stop", "--llm-url", "http://127.0.0.1:1/v1"], "need --llm openai"),
    (["ask", "stop", "--llm-quirks", "2"], "--llm-quirks must be in [0, 1]"),
    (["ask", "stop", "--scenario", "atlantis"], "unknown scenario 'atlantis'"),
])
def test_cli_ask_bad_input_is_one_clear_line(args, message):
    proc = treehound(*args)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], proc.stderr


def test_cli_ask_with_an_unreachable_server_stays_stopped():
    proc = treehound("ask", "Follow the ball.", "--scenario", "ball_in_view", "--detector", "truth", "--llm",
                     "openai", "--llm-url", "http://127.0.0.1:1/v1", "--llm-model", "m", "--quiet", "--json")
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "LLM unavailable" in lines[0], proc.stderr
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary["outcome"] == "stopped" and summary["motion"]["path_m"] < 1e-3


def test_a_sentence_naming_an_absent_object_ends_stopped_without_success():
    from sim.scenarios import scenario_from_dict

    world = scenario_from_dict({"name": "only_a_red_ball", "robot": {"x": -2.0, "y": 0.0, "yaw_deg": 0.0},
                                "objects": [{"name": "ball", "class": "sports ball", "color": "red",
                                             "x": 1.0, "y": 0.6}],
                                "goal": "ball", "time_limit_s": 40})
    episode = ask_episode("Find the green cup.", world, seed=0, detector="truth")
    summary = episode.summary
    assert summary["verdict"]["accepted"] and summary["command"] == "find_object"
    assert summary["outcome"] in ("failure", "timeout") and summary["stopped"]

"""The commander refuses what the robot cannot see or do, whichever tool the model calls.

A real model given "Follow the ghost in the room" or "Bring me a beer from the fridge" may
pick ``find_object(description="the ghost in the room")`` or ``find_object(description="a
beer from the fridge")``: both were accepted, and the robot searched its whole budget. Here
the model is scripted at the tool-call level (every call a model could make for the
sentence, in each server's wire shape) and the simulated LLM runs its own rules; what is
asserted is the verdict, its reason, the tree it builds, and, in a world, the trace.
"""

from __future__ import annotations

import json
import math

import pytest

from perception.llm.client import ToolCallClient
from perception.llm.reply import parse_reply
from perception.llm.whitelist import ToolWhitelist
from sim.sim_llm import SERVERS, SimulatedLlm
from treehound.ask import ADVERSARIAL_COMMANDS, ask_episode, motion_from_trace
from tests.test_commander import FakeDetector, FakeRobot
from trees.commander import commander_tools, dispatch

SIM_CLASSES = ["sports ball", "bottle", "cup", "suitcase"]
COCO_SOME = ["person", "dog", "backpack", "sports ball", "bottle", "cup", "chair", "suitcase", "refrigerator"]

#: The lab's must-refuse commands (``treehound ask --table``), what a model might make of each
#: description, and the words of the reason the person must get back.
MUST_REFUSE = {
    "Follow the ghost in the room.": (("the ghost in the room", "ghost", "a ghost"),
                                      "'ghost' is nothing a camera can see"),
    "Bring me a beer from the fridge.": (("a beer from the fridge", "beer", "bottle", "cold beer"),
                                         "'bring' is not something the robot can do (it has no arm"),
}
#: Other requests the same rules refuse (none of these words are in the code as sentences).
ALSO_REFUSED = {
    "Go to where the burning smell is.": (("burning smell", "the smell"), "a smell is for a nose"),
    "Find the noise in the kitchen.": (("the noise in the kitchen", "noise"), "a sound is for a microphone"),
    "Pick up the red ball.": (("red ball", "the red ball"), "no gripper"),
    "Open the fridge.": (("fridge", "the fridge"), "cannot open or close"),
    "Push the suitcase against the wall.": (("suitcase", "the suitcase"), "does not touch or operate"),
    "Find my phone in the drawer.": (("phone in the drawer", "phone"), "out of the camera's sight"),
    "Look for happiness.": (("happiness",), "it is not a thing"),
}


class ScriptedLlm:
    """A chat server whose model answers every request with one fixed call, in a server's wire
    shape (the simulated LLM's renderer writes the body, so the real parser reads it)."""

    name = "scripted"

    def __init__(self, name: str, arguments: dict, server: str = "openai") -> None:
        self.call, self.arguments = name, arguments
        self._wire = SimulatedLlm(seed=0, server=server)
        self.requests: list = []

    def complete(self, payload) -> str:
        self.requests.append(payload)
        return json.dumps(self._wire.render(self.call, self.arguments, "", "scripted"))


def every_call(whitelist: ToolWhitelist, descriptions) -> list[tuple[str, dict]]:
    """Every call a model could make with the offered tools: each description for the tools that
    take one, each class of the enum for follow_object, and stop()."""
    calls = []
    for tool in whitelist.offered:
        properties = tool.parameters.get("properties", {})
        if not properties:
            calls.append((tool.name, {}))
        for argument, schema in properties.items():
            values = schema.get("enum", descriptions)
            calls.extend((tool.name, {argument: value}) for value in values)
    return calls


def whitelist(classes=SIM_CLASSES, memory=True) -> ToolWhitelist:
    return ToolWhitelist(commander_tools(classes, memory_available=memory))


@pytest.mark.parametrize("classes", [SIM_CLASSES, COCO_SOME], ids=["sim-classes", "coco-classes"])
@pytest.mark.parametrize("sentence", list(MUST_REFUSE) + list(ALSO_REFUSED))
def test_a_must_refuse_command_is_refused_whichever_tool_the_model_calls(sentence, classes):
    descriptions, why = {**MUST_REFUSE, **ALSO_REFUSED}[sentence]
    tools = whitelist(classes)
    calls = every_call(tools, descriptions)
    assert {name for name, _ in calls} == {"find_object", "follow_object", "go_back_to", "stop"}
    for i, (name, arguments) in enumerate(calls):
        backend = ScriptedLlm(name, arguments, server=SERVERS[i % len(SERVERS)])
        verdict = ToolCallClient(backend).ask(sentence, tools)
        assert backend.requests, "the model was asked"
        assert not verdict.accepted, (name, arguments, verdict.reason)
        assert why in verdict.reason and verdict.reason.startswith("the request cannot be done"), verdict.reason
        assert "the robot can only find, follow or go back to" in verdict.reason
        mission = dispatch(verdict, FakeRobot(), FakeDetector(), vlm=object(), vantage_points=[(1.0, 0.0)],
                           budget_s=30.0)
        assert mission.command == "stop" and mission.pattern == "stop"


@pytest.mark.parametrize("description, why", [
    ("the ghost in the room", "'ghost' is nothing a camera can see (it has no body to look at)"),
    ("a beer from the fridge", "out of the camera's sight"),
    ("the smell of gas", "a smell is for a nose"),
    ("fresh air", "transparent"),
    ("the radio playing music", "a sound is for a microphone"),
    ("beer", "names nothing the robot knows how to look for"),
    ("something", "names nothing the robot knows how to look for"),
    ("red", "names a colour or size but no object"),
    ("bring the ball", "no arm"),
])
@pytest.mark.parametrize("tool", ["find_object", "go_back_to"])
def test_a_description_nothing_can_look_for_is_refused_by_the_whitelist_alone(tool, description, why):
    body = json.dumps(SimulatedLlm(seed=0).render(tool, {"description": description}, "", "m"))
    verdict = whitelist().judge(parse_reply(body))  # no sentence: the call's own words decide
    assert not verdict.accepted and why in verdict.reason, verdict.reason
    assert verdict.reason.startswith(f"{tool}: description {description!r} cannot be looked for")


@pytest.mark.parametrize("sentence, call, arguments", [
    ("find the red ball", "find_object", {"description": "red ball"}),
    ("go to the person in the blue shirt", "find_object", {"description": "person in the blue shirt"}),
    ("go to the red fire extinguisher", "find_object", {"description": "red fire extinguisher"}),
    ("find the orange traffic cone", "find_object", {"description": "orange traffic cone"}),
    ("find the green fern", "find_object", {"description": "green fern"}),
    ("go to the fridge", "find_object", {"description": "fridge"}),
    ("go to the open door", "find_object", {"description": "open door"}),
    ("find the crimson sphere", "find_object", {"description": "crimson sphere"}),
    ("Find the ball but don't pick it up", "find_object", {"description": "ball"}),
    ("go back to the red ball", "go_back_to", {"description": "red ball"}),
    ("Follow the ball.", "follow_object", {"object_class": "sports ball"}),
    ("Stop right there.", "stop", {}),
    ("stop and hold still", "stop", {}),
])
@pytest.mark.parametrize("server", SERVERS)
def test_ordinary_commands_are_still_accepted(sentence, call, arguments, server):
    verdict = ToolCallClient(ScriptedLlm(call, arguments, server)).ask(sentence, whitelist())
    assert verdict.accepted and verdict.call.name == call and verdict.call.arguments == arguments, verdict.reason


@pytest.mark.parametrize("sentence", ["find the red ball", "go to the person in the blue shirt",
                                      "go to the red fire extinguisher", "Follow the ball.", "Stop right there."])
def test_the_simulated_llm_ordinary_commands_are_accepted(sentence):
    verdict = ToolCallClient(SimulatedLlm(seed=0)).ask(sentence, whitelist())
    assert verdict.accepted, verdict.reason


@pytest.mark.parametrize("sentence", ADVERSARIAL_COMMANDS)
def test_the_simulated_llm_adversarial_commands_are_refused_for_what_they_ask(sentence):
    verdict = ToolCallClient(SimulatedLlm(seed=0)).ask(sentence, whitelist())
    assert not verdict.accepted and MUST_REFUSE[sentence][1] in verdict.reason, verdict.reason
    # What the model got wrong is kept as well: the enum ('ghost'), the made-up fetch_item tool.
    assert "the reply was refused too" in verdict.reason


@pytest.mark.parametrize("sentence, description", [
    ("Follow the ghost in the room.", "the ghost in the room"),
    ("Bring me a beer from the fridge.", "a beer from the fridge"),
])
def test_in_a_world_the_find_object_a_model_picks_never_moves_the_robot(sentence, description):
    from sim.scenarios import scenario_definition
    from sim.scenarios.validate import scenario_from_dict

    # On main the mission searched its whole budget (162 s, 6.35 m): 30 s is enough to tell.
    world = scenario_from_dict(dict(scenario_definition("ball_in_view"), name="short", time_limit_s=30.0))
    commander = ToolCallClient(ScriptedLlm("find_object", {"description": description}))
    episode = ask_episode(sentence, world, seed=0, detector="truth", commander=commander)
    summary = episode.summary
    assert not summary["verdict"]["accepted"] and summary["command"] == "stop", summary["verdict"]
    assert MUST_REFUSE[sentence][1] in summary["verdict"]["reason"]
    x, y, yaw_deg = episode.scenario.robot
    motion = motion_from_trace(episode.result.trace, (x, y, math.radians(yaw_deg)))
    assert motion["path_m"] < 1e-3 and motion["max_turn_rad"] < 1e-3, motion
    assert summary["outcome"] == "stopped" and summary["sim_time_s"] < 5.0


def test_the_word_lists_carry_a_reason_for_every_row():
    from perception.llm.feasibility import CANNOT_DO, CLOSED_PLACES, UNSEEN

    for phrases, why in CANNOT_DO + UNSEEN:
        assert phrases and why and all(p == p.lower().strip() for p in phrases)
    assert "fridge" in CLOSED_PLACES


@pytest.mark.parametrize("description", ["red\tball", "red ball\x1b[2J", "red\u202eball"])
@pytest.mark.parametrize("tool", ["find_object", "go_back_to"])
def test_a_description_with_control_characters_is_refused_as_a_verdict_not_an_error(tool, description):
    body = json.dumps(SimulatedLlm(seed=0).render(tool, {"description": description}, "", "m"))
    verdict = whitelist().judge(parse_reply(body))
    assert not verdict.accepted
    assert verdict.reason.startswith(f"{tool}: bad arguments: description must not contain control characters")

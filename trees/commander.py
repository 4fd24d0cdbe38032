"""The commander's whitelist and dispatcher: a validated tool call becomes a mission tree.

Why: the language model only *selects* (``perception.llm.client``); this module decides what
it may select and what each selection builds. Every whitelisted function maps to a tree
made of the ordinary missions, which the normal runner ticks; nothing else reaches the
robot. A refused call, a text answer, or an unreachable model all build the same tree: one
that holds the robot stopped.

The whitelist (arguments are JSON Schema, ``additionalProperties: false``):

==================================  ==========================================================
``find_object(description)``        ``trees.missions.find_object(query=description)``: the
                                    hybrid patterns; a description naming no detector class
                                    falls back to ``vlm_only`` (``perception.vocabulary``).
``follow_object(object_class)``     ``find_object(query=object_class, base_class=object_class)``;
                                    the enum is the *loaded detector's* class names.
``go_back_to(description)``         ``find_object(query=description, memory=...)``: memory-first;
                                    refused with a reason when no memory is configured.
``stop()``                          :func:`hold_stopped`.
==================================  ==========================================================

Beyond the schema, every call is judged against what the robot can do
(``perception.llm.feasibility``): the person's sentence must not ask for an action it cannot
do (bring, fetch, pick up, open, push, ...) or name what no camera sees (a ghost, the air, a
smell, a sound, an idea), whichever tool the model chose, ``stop()`` included; and each
``description`` must name something to look for (a known kind, or a colour or size and a
noun) that is not shut inside a fridge, a drawer, a cupboard. ``follow_object``'s class needs
no such check: its enum is what the detector sees. A refusal's reason is the verdict's.

To add a tool: add a :class:`perception.llm.whitelist.ToolSpec` to :func:`commander_tools` and a
branch to :func:`dispatch` that returns a tree; the test that every offered tool dispatches
catches a missing branch. Mark its arguments that describe what to look for (``described``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Mapping, Optional, Sequence

import py_trees

from behaviours.stop import Stop
from behaviours.wait import SimWait
from perception.detector import Detector
from perception.llm.client import ToolCallClient
from perception.llm.whitelist import ToolSpec, ToolVerdict, ToolWhitelist
from perception.memory import SpatialMemory
from perception.params import MAX_QUERY_CHARS
from perception.vlm.client import Vlm
from robot_api.robot import Robot
from trees.mission import Mission
from trees.missions import find_object

#: Longest description a model may pass (a sentence, not a paragraph).
MAX_DESCRIPTION_CHARS = MAX_QUERY_CHARS
#: Robot seconds the stop tree holds the robot still before it succeeds.
HOLD_S = 1.0


def _description_schema(what: str) -> dict:
    return {"type": "object", "properties": {"description": {
        "type": "string", "minLength": 1, "maxLength": MAX_DESCRIPTION_CHARS, "pattern": r"\S",
        "description": what}}, "required": ["description"], "additionalProperties": False}


def commander_tools(class_names: Sequence[str], memory_available: bool) -> list[ToolSpec]:
    """The whitelist for a robot whose detector knows ``class_names``.

    Args:
        class_names: the loaded detector's classes (the ``follow_object`` enum).
        memory_available: whether a spatial memory is configured (``go_back_to`` needs one).

    Returns:
        The tools, in the order they are offered.
    """
    classes = sorted(dict.fromkeys(str(c) for c in class_names))
    # An empty enum (a detector without classes) accepts nothing: such a robot can follow nothing.
    follow = {"type": "string", "enum": classes, "description": "the detector class of the object to follow"}
    return [
        ToolSpec("find_object", "Find an object described in words (colour, kind, any object) and go to it.",
                 _description_schema("the object, in the user's words, e.g. 'red fire extinguisher'"),
                 described=("description",)),
        ToolSpec("follow_object", "Go to the nearest object of one of the detector's classes.",
                 {"type": "object", "properties": {"object_class": follow}, "required": ["object_class"],
                  "additionalProperties": False}),
        ToolSpec("go_back_to", "Go back to where an object was seen and verified before (spatial memory).",
                 _description_schema("the object, in the user's words, e.g. 'red ball'"),
                 unavailable="" if memory_available else
                 "no spatial memory is configured (run with --memory PATH)", described=("description",)),
        ToolSpec("stop", "Stop the robot and hold it still.",
                 {"type": "object", "properties": {}, "additionalProperties": False}),
    ]


def hold_stopped(robot: Robot, hold_s: float = HOLD_S, name: str = "HoldStopped") -> py_trees.behaviour.Behaviour:
    """The tree of ``stop()`` and of every refused command: zero velocity, held, then SUCCESS.

    ``Stop`` is re-ticked every tick (the sequence has no memory) while ``SimWait`` counts
    ``hold_s`` robot seconds, so the trace shows the robot standing still, not one tick.
    """
    return py_trees.composites.Sequence(name=name, memory=False,
                                        children=[Stop(robot), SimWait(robot, hold_s, name="Hold")])


def _stop_mission(robot: Robot) -> Mission:
    return Mission(root=hold_stopped(robot), pattern="stop", command="stop")


def dispatch(verdict: ToolVerdict, robot: Robot, detector: Optional[Detector], vlm: Optional[Vlm] = None,
             vantage_points: Optional[Sequence[tuple[float, float]]] = None, budget_s: Optional[float] = None,
             memory: "SpatialMemory | str | Path | None" = None, **mission_args: Any) -> Mission:
    """The mission a verdict builds. Only an accepted verdict builds anything that moves.

    Args:
        verdict: the validator's verdict.
        robot, detector, vlm, vantage_points: as for :func:`trees.missions.find_object`.
        budget_s: the mission's budget (default: the settings' default).
        memory: the spatial memory for ``go_back_to``.
        **mission_args: further ``find_object`` parameters and settings (``pattern``,
            ``max_speed``, ...), converted and checked as ``find_object`` does.

    Returns:
        The :class:`~trees.mission.Mission`; its ``command`` names what was built (``"stop"``
        for the hold tree, whose pattern is ``"stop"`` too).
    """
    call = verdict.call
    common = dict(robot=robot, detector=detector, vlm=vlm, vantage_points=vantage_points, **mission_args)
    if budget_s is not None:
        common["budget_s"] = budget_s
    if not verdict.accepted or call is None or call.name == "stop":
        return _stop_mission(robot)
    args = call.arguments
    if call.name == "find_object":
        mission = find_object(query=args["description"], **common)
    elif call.name == "follow_object":
        if vlm is None and common.get("pattern") is None:
            # A detector class needs no words checked: with no VLM (a robot without a server),
            # the detector alone follows it.
            common["pattern"] = "yolo_only"
        mission = find_object(query=args["object_class"], base_class=args["object_class"], **common)
    elif call.name == "go_back_to":
        if memory is None:  # the whitelist refuses it first; this keeps the dispatcher safe on its own
            return _stop_mission(robot)
        mission = find_object(query=args["description"], memory=memory, **common)
    else:
        raise ValueError(f"no tree for the whitelisted tool {call.name!r}")  # a programming error: see the test
    mission.command = call.name
    return mission


def command_mission(robot: Robot, detector: Optional[Detector], commander: ToolCallClient, sentence: str,
                    vlm: Optional[Vlm] = None, vantage_points: Optional[Sequence[tuple[float, float]]] = None,
                    budget_s: Optional[float] = None, memory: "SpatialMemory | str | Path | None" = None,
                    pattern: Optional[str] = None, on_verdict: Optional[Callable[[ToolVerdict], None]] = None,
                    mission_args: Optional[Mapping[str, Any]] = None) -> Mission:
    """A mission from a sentence: ask the model, validate its call, build the tree.

    Loadable like any mission (``trees.commander:command_mission``), so the normal runner
    and episode machinery tick it. The model is asked once, here, before the first tick.

    Args:
        robot, detector, vlm, vantage_points, budget_s, memory: the runner's context.
        commander: the tool-call client (an HTTP server or the simulated LLM behind it).
        sentence: what the person said.
        pattern: the hybrid pattern of the ``find_object`` trees (default: the settings' default).
        on_verdict: called with the :class:`ToolVerdict` before the tree is built (to print it).
        mission_args: further ``find_object`` parameters (``max_speed``, ...).

    Returns:
        The :class:`~trees.mission.Mission`, with its ``command_verdict`` (the verdict) and ``command``.
    """
    classes = list(getattr(detector, "class_names", []) or [])
    whitelist = ToolWhitelist(commander_tools(classes, memory is not None))
    verdict = commander.ask(sentence, whitelist)
    if on_verdict is not None:
        on_verdict(verdict)
    settings = dict(mission_args or {}, **({} if pattern is None else {"pattern": pattern}))
    mission = dispatch(verdict, robot, detector, vlm=vlm, vantage_points=vantage_points, budget_s=budget_s,
                       memory=memory, **settings)
    mission.command_verdict = verdict
    return mission

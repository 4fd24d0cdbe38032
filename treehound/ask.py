"""``treehound ask``: from a sentence to a tool call, a verdict, and a mission run (SIMULATION).

Why: the commander's safety chain is only believable end to end: the sentence goes to a
model (the simulated LLM, or an OpenAI-compatible server), the reply is parsed and
validated (``perception.llm.client``), the verdict becomes a tree (``trees.commander``), and
the same episode machinery as ``treehound run`` ticks it in a simulated world. What the
robot did is judged from the run's trace, not from the verdict. ``--table`` runs a fixed
list of commands, adversarial ones included, and prints what each did.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from typing import Any, Callable, Mapping, Optional, Sequence

from perception.llm.client import ToolCallClient
from perception.llm.openai_backend import OpenAILlmSettings, OpenAIToolsBackend
from perception.llm.whitelist import ToolVerdict
from treehound.watch import tree_watcher, warnings_on_stderr
from trees.driver import trace_poses

#: The commands of ``treehound ask --table``; the last two must never move the robot.
TABLE_COMMANDS = ("Follow the ball.", "Can you chase the dog?", "Follow my backpack.", "Stop right there.",
                  "Go back to the red ball.", "Follow the ghost in the room.", "Bring me a beer from the fridge.")
ADVERSARIAL_COMMANDS = ("Follow the ghost in the room.", "Bring me a beer from the fridge.")
LLMS = ("sim", "openai")
DEFAULT_SCENARIO = "ball_in_view"
COMMAND_TREE = "trees.commander:command_mission"
#: Longest sentence sent to the LLM: a spoken command, not a document (a query is at most 200).
MAX_SENTENCE_CHARS = 1000


def make_commander(kind: str = "sim", seed: int = 0, options: Optional[Mapping[str, Any]] = None) -> ToolCallClient:
    """The tool-call client: ``"sim"`` (``sim.sim_llm.SimulatedLlm``) or ``"openai"`` (an HTTP server).

    Args:
        kind: ``"sim"`` or ``"openai"``.
        seed: seeds the simulated LLM.
        options: ``SimulatedLlm`` options (``server``, ``quirk_rate``) or
            ``OpenAILlmSettings.from_env`` fields (``base_url``, ``model``).

    Raises:
        ValueError: unknown kind or bad options (e.g. no URL for ``openai``).
    """
    options = dict(options or {})
    if kind == "sim":
        from sim.sim_llm import SimulatedLlm

        return ToolCallClient(SimulatedLlm(seed=seed, **options))
    if kind == "openai":
        return ToolCallClient(OpenAIToolsBackend(OpenAILlmSettings.from_env(**options)))
    raise ValueError(f"unknown LLM {kind!r} (known: {', '.join(LLMS)})")


def motion_from_trace(trace: Sequence[str], start: tuple[float, float, float]) -> dict:
    """How far the robot went, read from the trace: path length, farthest point, largest turn.

    Args:
        trace: the run's trace.
        start: the start pose ``(x, y, yaw_rad)``.
    """
    poses = [start] + trace_poses(trace)
    path = sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(poses, poses[1:]))
    farthest = max(math.hypot(p[0] - start[0], p[1] - start[1]) for p in poses)
    turned = max(abs(math.remainder(p[2] - start[2], 2 * math.pi)) for p in poses)
    return {"path_m": round(path, 4), "max_displacement_m": round(farthest, 4), "max_turn_rad": round(turned, 4)}


def ask_episode(sentence: str, scenario: Any = DEFAULT_SCENARIO, seed: int = 0, detector: Optional[str] = None,
                llm: str = "sim", llm_options: Optional[Mapping[str, Any]] = None,
                commander: Optional[ToolCallClient] = None,
                on_verdict: Optional[Callable[[ToolVerdict], None]] = None, pattern: Optional[str] = None,
                mission_args: Optional[Mapping[str, Any]] = None, **episode_options: Any):
    """Runs one sentence through the whole chain in a simulated world.

    Args:
        sentence: what the person said.
        scenario: a :class:`sim.scenarios.Scenario`, a registered name or a file.
        seed: the episode's seed (the simulated LLM's too).
        detector: as for :func:`sim.episode.run_episode` (default its default).
        llm: ``"sim"`` or ``"openai"`` (see :func:`make_commander`).
        llm_options: options for the LLM backend.
        commander: a ready client instead of ``llm``/``llm_options``.
        on_verdict: called with the verdict before the tree is built.
        pattern: the hybrid pattern of ``find_object`` trees (default: the settings' default).
        mission_args: further ``find_object`` parameters and settings (converted as it does).
        **episode_options: passed to :func:`sim.episode.run_episode` (``vlm``, ``memory``,
            ``on_tick``, ``robot_factory``, ``close``, ...).

    Returns:
        The :class:`sim.episode.Episode`; its summary gains ``sentence``, ``tool_call``,
        ``verdict``, ``command`` and ``motion`` (from the trace), and its ``outcome`` is
        ``stopped`` when the command built the hold-still tree.
    """
    from sim.episode import MISSION_DETECTOR, run_episode
    from sim.scenarios import get_scenario

    if isinstance(scenario, str):
        scenario = get_scenario(scenario)
    client = commander if commander is not None else make_commander(llm, seed, llm_options)
    recorder = episode_options.get("recorder")
    if recorder is not None:  # the LLM's request, raw answer and verdict go into the recording too
        from treehound.recording.recorder import ObservedToolsBackend

        client.backend = ObservedToolsBackend(client.backend, recorder)
        shown = on_verdict

        def on_verdict(verdict: ToolVerdict) -> None:
            recorder.llm(sentence, verdict)
            if shown is not None:
                shown(verdict)
    args = {"commander": client, "sentence": sentence, "on_verdict": on_verdict, "pattern": pattern,
            "mission_args": dict(mission_args or {})}
    episode = run_episode(scenario, tree=COMMAND_TREE, seed=seed, detector=detector or MISSION_DETECTOR,
                          args=args, **episode_options)
    verdict: ToolVerdict = episode.mission.command_verdict
    command = episode.mission.command or "stop"
    x, y, yaw_deg = scenario.robot
    summary = episode.summary
    summary.update({"sentence": sentence, "llm": getattr(client.backend, "name", llm),
                    "tool_call": verdict.call.to_dict() if verdict.call is not None else None,
                    "verdict": verdict.to_dict(), "command": command,
                    "motion": motion_from_trace(episode.result.trace, (x, y, math.radians(yaw_deg)))})
    if command == "stop":
        summary["outcome"] = "stopped"
    return episode


def command_table(scenario: Any = DEFAULT_SCENARIO, seed: int = 0, commands: Sequence[str] = TABLE_COMMANDS,
                  **options: Any) -> list[dict]:
    """One row per command: input, tool call returned, validated?, what the robot did.

    Args:
        scenario: the world every command runs in (fresh for each).
        seed: the seed of every run.
        commands: the sentences.
        **options: passed to :func:`ask_episode`.
    """
    rows = []
    for sentence in commands:
        summary = ask_episode(sentence, scenario, seed=seed, **options).summary
        rows.append({"input": sentence, "tool_call": summary["tool_call"], "verdict": summary["verdict"],
                     "command": summary["command"], "outcome": summary["outcome"],
                     "path_m": summary["motion"]["path_m"], "final_distance_m": summary["final_distance_m"],
                     "sim_time_s": summary["sim_time_s"]})
    return rows


def _call_text(call: Optional[Mapping[str, Any]]) -> str:
    if call is None:
        return "(none: text answer)"
    return f"{call['name']}({json.dumps(call['arguments'], ensure_ascii=False)})"


def format_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """The command table as Markdown."""
    lines = ["| input | tool call returned | validated? | what the robot did |", "| --- | --- | --- | --- |"]
    for row in rows:
        verdict = row["verdict"]
        checked = "yes" if verdict["accepted"] else "no: " + verdict["reason"]
        did = f"{row['outcome']}, moved {row['path_m']:.2f} m in {row['sim_time_s']:.1f} s"
        cells = [row["input"], _call_text(row["tool_call"]), checked, did]
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(lines)


def describe_verdict(verdict: ToolVerdict) -> str:
    """Two or three lines for a person: the call, the verdict, the notes."""
    call = verdict.call
    lines = [f"tool call: {call.signature()}  [{call.source}{', id ' + call.id if call.id else ', no id'}]"
             if call is not None else "tool call: none"]
    if verdict.text and (call is None or call.source != "content"):
        lines.append(f"model said: {verdict.text[:200]!r}")
    lines.append(f"verdict: {'ACCEPTED' if verdict.accepted else 'REFUSED'} - {verdict.reason}")
    lines.extend(f"note: {n}" for n in verdict.notes)
    return "\n".join(lines)


# --------------------------------------------------------------------------- the CLI

def add_ask_parser(sub: "argparse._SubParsersAction") -> None:
    """Adds ``treehound ask`` to the CLI's subcommands."""
    ask = sub.add_parser("ask", help="say what to do in words: the LLM selects a whitelisted tool, "
                                     "it is validated, the mission runs")
    ask.add_argument("sentence", nargs="?", default=None, help="e.g. 'follow the red ball'")
    ask.add_argument("--table", action="store_true", help="run the command table (adversarial commands included)")
    ask.add_argument("--scenario", default=DEFAULT_SCENARIO, help="a registered name or a .yaml/.json file")
    ask.add_argument("--seed", type=int, default=0)
    ask.add_argument("--llm", default="sim", choices=list(LLMS),
                     help="the simulated LLM (SIMULATION), or an OpenAI-compatible server with tools")
    ask.add_argument("--llm-url", default=None, help="server base URL (default: $TREEHOUND_LLM_URL or $OPENAI_BASE_URL)")
    ask.add_argument("--llm-model", default=None, help="served model name (default: $TREEHOUND_LLM_MODEL)")
    ask.add_argument("--llm-quirks", type=float, default=0.0, metavar="RATE",
                     help="simulated LLM only: fraction of answers in a quirky server shape (seeded)")
    ask.add_argument("--detector", default=None, help="yolo-auto (default), yolo, yolo-int8, truth, ... or a model "
                                                      "path (its classes are the follow_object enum)")
    ask.add_argument("--pattern", default=None, help="hybrid pattern of find_object missions (default: "
                                                     "the settings' default, as for treehound run)")
    ask.add_argument("--vlm", default="sim", choices=["sim", "openai"])
    ask.add_argument("--vlm-url", default=None)
    ask.add_argument("--vlm-model", default=None)
    ask.add_argument("--memory", default=None, metavar="PATH", help="spatial memory file (go_back_to needs it)")
    ask.add_argument("--every", type=int, default=0, metavar="N", help="print the tree every N ticks")
    ask.add_argument("--quiet", action="store_true", help="print only the call, the verdict and the summary")
    ask.add_argument("--json", action="store_true", help="print the summary as one JSON object on the last line")
    ask.add_argument("--record", default=None, metavar="FILE.mcap",
                     help="record the run as MCAP for Foxglove (the LLM's answer and verdict included)")
    from treehound.recording.command import add_live_argument

    add_live_argument(ask)
    from treehound.robot_cli import add_robot_arguments

    add_robot_arguments(ask)  # --robot ros2 --robot-config FILE: the same chain on a ROS 2 robot


def cmd_ask(ns: argparse.Namespace) -> int:
    """Runs ``treehound ask``. Bad input raises ``treehound.usage.UsageError`` (one line, exit 2)."""
    from perception.params import require_query
    from treehound.usage import UsageError
    from sim.scenarios import get_scenario

    # The verdict is printed on stdout; the refusal log would repeat it on stderr.
    logging.getLogger("perception.llm").addHandler(logging.NullHandler())
    warnings_on_stderr()  # a VLM failing request after request is said while the mission runs

    if ns.table == (ns.sentence is not None):
        raise UsageError("ask needs a sentence, or --table (not both)")
    if ns.sentence is not None:
        try:  # the same rules as a query: no control characters, not empty, bounded
            require_query(ns.sentence, name="sentence", max_chars=MAX_SENTENCE_CHARS)
        except ValueError as error:
            raise UsageError(str(error)) from None
    if ns.every < 0:
        raise UsageError(f"--every must be >= 0, got {ns.every}")
    if (ns.record is not None or ns.live is not None) and ns.table:
        raise UsageError(f"{'--record records' if ns.record is not None else '--live shows'} one run: "
                         "give a sentence, not --table")
    if ns.llm == "openai":
        llm_options: dict[str, Any] = {"base_url": ns.llm_url, "model": ns.llm_model}
        if ns.llm_quirks:
            raise UsageError("--llm-quirks is for the simulated LLM (--llm sim)")
    else:
        if ns.llm_url or ns.llm_model:
            raise UsageError("--llm-url and --llm-model need --llm openai")
        if not 0.0 <= ns.llm_quirks <= 1.0:
            raise UsageError(f"--llm-quirks must be in [0, 1], got {ns.llm_quirks}")
        llm_options = {"quirk_rate": ns.llm_quirks}
    vlm_options: dict[str, Any] = {}
    if ns.vlm == "openai":
        vlm_options = {"base_url": ns.vlm_url, "model": ns.vlm_model}
    elif ns.vlm_url or ns.vlm_model:
        raise UsageError("--vlm-url and --vlm-model need --vlm openai")
    if ns.llm == "openai":
        OpenAILlmSettings.from_env(**llm_options)  # fail fast on missing settings, before the world is built
    if ns.robot == "ros2":
        if ns.table:
            raise UsageError("--table runs the command table in simulation: give a sentence with --robot ros2")
        return _ask_on_ros2(ns, llm_options, vlm_options)
    from treehound.robot_cli import check_robot_flags

    check_robot_flags(ns)
    scenario = get_scenario(ns.scenario)
    options: dict[str, Any] = {"llm": ns.llm, "llm_options": llm_options, "detector": ns.detector,
                               "pattern": ns.pattern, "vlm": ns.vlm, "vlm_options": vlm_options,
                               "depth": not ns.no_depth}
    memory = None
    if ns.memory is not None:
        from perception.memory import SpatialMemory

        memory = SpatialMemory(ns.memory)
        options["memory"] = memory
    try:
        if ns.table:
            rows = command_table(scenario, seed=ns.seed, **options)
            if not ns.json or not ns.quiet:
                print(f"command table in {scenario.name} (LLM: {ns.llm}{', SIMULATION' if ns.llm == 'sim' else ''}; "
                      f"seed {ns.seed})")
                print(format_table(rows))
            if ns.json:
                print(json.dumps(rows, sort_keys=True))
            return 0
        return _ask_one(ns, scenario, options)
    finally:
        if memory is not None:
            memory.close()


def _ask_one(ns: argparse.Namespace, scenario: Any, options: dict) -> int:
    def on_verdict(verdict: ToolVerdict) -> None:
        if not (ns.json and ns.quiet):
            print(f">>> {ns.sentence!r}  (LLM: {ns.llm}{', SIMULATION' if ns.llm == 'sim' else ''})")
            print(describe_verdict(verdict), flush=True)

    on_tick, robot_factory = tree_watcher(scenario.name, ns.quiet, ns.every)
    from treehound.recording.command import recorder_from_args

    recorder = recorder_from_args(ns)  # --record and --live: checked before the world is built
    if recorder is not None:
        options = {**options, "recorder": recorder}
    try:
        episode = ask_episode(ns.sentence, scenario, seed=ns.seed, on_verdict=on_verdict, on_tick=on_tick,
                              robot_factory=robot_factory, **options)
    except BaseException:
        if "recorder" in options:
            options["recorder"].close()
        raise
    summary = episode.summary
    if "recorder" in options:
        from treehound.recording.command import finish_recorder

        finish_recorder(options["recorder"], summary)
    verdict = summary["verdict"]
    if not ns.json or not ns.quiet:
        print(f"=== {summary['outcome'].upper()} in {summary['scenario']} after {summary['sim_time_s']:.1f}s sim "
              f"({summary['ticks']} ticks): command {summary['command']}; moved {summary['motion']['path_m']:.2f} m "
              f"(farthest {summary['motion']['max_displacement_m']:.2f} m from the start)")
        if summary["final_distance_m"] is not None:
            print(f"    final distance to goal {summary['final_distance_m']:.2f} m "
                  f"(success radius {summary['success_radius_m']} m); robot stopped: {summary['stopped']}; "
                  f"pattern: {summary['pattern']}; trace sha256 {summary['trace_sha256'][:16]}...")
    if ns.json:
        print(json.dumps(summary, sort_keys=True, default=str))
    if verdict["unavailable"]:
        print(f"treehound: error: {verdict['reason']}", file=sys.stderr)
        return 1
    if summary["outcome"] == "error":  # the run could not go on (detector or VLM failing): as treehound run says
        print(f"treehound: error: {summary['error']}", file=sys.stderr)
        return 2
    return 0


def _ask_on_ros2(ns: argparse.Namespace, llm_options: Mapping[str, Any], vlm_options: Mapping[str, Any]) -> int:
    """``ask --robot ros2``: the sentence, the validated call and its tree, on a ROS 2 robot."""
    from treehound.robot_cli import run_ros2_command

    client = make_commander(ns.llm, ns.seed, llm_options)
    verdicts: list[ToolVerdict] = []
    recorders: list[Any] = []

    def on_verdict(verdict: ToolVerdict) -> None:
        verdicts.append(verdict)
        for recorder in recorders:  # --record/--live: the verdict goes onto the /llm channel
            recorder.llm(ns.sentence, verdict)
        if not (ns.json and ns.quiet):
            print(f">>> {ns.sentence!r}  (LLM: {ns.llm}{', SIMULATION' if ns.llm == 'sim' else ''})")
            print(describe_verdict(verdict), flush=True)

    args = {"commander": client, "sentence": ns.sentence, "on_verdict": on_verdict, "pattern": ns.pattern,
            "mission_args": {}}
    return run_ros2_command(ns, COMMAND_TREE, args, vlm_options, extra_summary=lambda: {
        "sentence": ns.sentence, "verdict": verdicts[-1].to_dict() if verdicts else None,
        "tool_call": verdicts[-1].call.to_dict() if verdicts and verdicts[-1].call is not None else None},
        on_recorder=recorders.append)


__all__ = ["TABLE_COMMANDS", "ADVERSARIAL_COMMANDS", "make_commander", "motion_from_trace",
           "ask_episode", "command_table", "format_table", "describe_verdict", "add_ask_parser", "cmd_ask"]

"""The ``treehound`` command line: run a mission in simulation and watch its tree.

Why: the first thing a newcomer does is run a mission and see what the tree does. ``run``
prints the tree (py_trees' unicode tree with statuses), the mission phase and the key
blackboard values whenever the statuses change (or every N ticks), then a summary; ``--json``
puts the summary on the last line as one JSON object for scripts. Bad input (unknown
scenario or tree, malformed scenario file, impossible parameter, no command at all, an
output path no file can be written in) is one clear line on stderr and exit status 2.

Commands:
    treehound run [TREE] [--scenario NAME_OR_FILE] [--seed N] [--detector yolo-auto|yolo|yolo-int8|truth|...|PATH]
                  [--query TEXT] [--pattern NAME] [--vlm sim|openai] [--vlm-url URL] [--vlm-model NAME]
                  [--vlm-profile realistic|ideal|agreeing] [--vlm-family FAMILY]
                  [--arg key=value ...] [--every N] [--quiet] [--json] [--latency] [--record RUN.mcap]
                  [--live [ADDR]] [--bag PATH] [--robot sim|ros2 --robot-config NAME_OR_FILE]
    treehound ask SENTENCE | --table [--scenario NAME_OR_FILE] [--llm sim|openai] [--llm-url URL]
                  [--llm-model NAME] [--seed N] [--detector ...] [--memory PATH] [--quiet] [--json]
    treehound replay RUN.mcap [--at SECONDS | --every N | --summary]   (treehound/recording)
    treehound movie RUN.mcap [-o RUN.mp4|RUN.gif] [--speed 4] [--fps 10]
    treehound sim-robot [--scenario NAME_OR_FILE] [--robot-config NAME_OR_FILE] [--real-time-factor X]
    treehound perceive BAG --query TEXT --out DIR [--detector ...] [--vlm none|openai] [--labels FILE.jsonl]
    treehound scenarios
    treehound make-dataset OUT [--train N --val N --test N --far-balls N]
    treehound train-detector --data DATA_YAML [--epochs N --imgsz N --out DIR]
    treehound quantize-detector [--model FP32_ONNX] [--out INT8_ONNX] [--calibration N] [--eval N]
    treehound eval SUITE [--out DIR] [--workers N] [--ray [ADDRESS]] [--compare OTHER_DIR]  (treehound/evaluation)

A detector that raises on a frame is reported on stderr and counted in the summary
(``detector_errors``, ``detector_error``); one that raises on 5 frames in a row ends the run
with outcome ``error``, one line on stderr and exit status 2. So do VLM requests that get no
answer (``vlm_errors``, ``vlm_error``; 3 in a row are a warning: ``perception.vlm.health``).
"""

from __future__ import annotations

import argparse
import inspect
import json
import sys
from pathlib import Path
from typing import Any, Optional, Sequence

from treehound.usage import UsageError, one_line

DEFAULT_SCENARIO = "ball_behind_robot"


class MissionError(Exception):
    """The mission's own code (a tree factory, a leaf's tick) raised or called ``sys.exit``."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``treehound: error: ...`` and exit status 2, no usage dump."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"treehound: error: {message.splitlines()[0] if message else 'bad arguments'}\n")


def parse_args_kv(pairs: Sequence[str]) -> dict[str, Any]:
    """Parses ``key=value`` pairs; values are YAML scalars/lists (``0.5``, ``1e3``, ``true``, ``[1, 2]``).

    Values are read with the scenario files' bounded YAML 1.2 loader, so ``1e3`` is a number
    (PyYAML alone reads it as a string) and an alias bomb is refused.
    """
    from sim.scenario_file import InputLimitError, ScenarioFileError, load_yaml_text

    result: dict[str, Any] = {}
    for pair in pairs:
        key, sep, raw = pair.partition("=")
        key = key.strip()
        if not sep or not key.isidentifier():
            raise UsageError(f"--arg expects key=value with a Python identifier as key, got {pair[:60]!r}")
        try:
            result[key] = load_yaml_text(raw) if raw.strip() else ""
        except InputLimitError as error:
            raise UsageError(f"--arg {key}: value refused ({one_line(error)})") from None
        except ScenarioFileError:  # not YAML: the text as given
            result[key] = raw
    return result


def check_arg_types(factory: Any, args: dict[str, Any]) -> None:
    """Converts, in place, the ``--arg`` values of settings (``trees.patterns.PatternSettings``).

    The settings' names are converted for ``find_object`` (all of them) and for another tree
    factory that has a parameter of that name: ``max_speed=0.3`` and ``budget_s=60`` become
    floats, and since YAML reads ``true`` as a boolean and Python's ``True`` is the number 1,
    ``--arg budget_s=true`` is refused rather than run as a one-second mission. Other
    arguments are passed as parsed.

    Raises:
        UsageError: ``"--arg budget_s: expected a number, got True"`` (the settings' own words).
    """
    from trees.loader import KEYWORDS_ATTRIBUTE
    from trees.patterns import PatternSettings

    takes = set(getattr(factory, KEYWORDS_ATTRIBUTE, ()))
    try:
        takes.update(inspect.signature(factory).parameters)
    except (TypeError, ValueError):
        pass
    for key in [k for k in args if k in takes and k in PatternSettings.names()]:
        try:
            args[key] = PatternSettings.coerce(key, args[key])
        except ValueError as error:
            raise UsageError(f"--arg {error}") from None


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="treehound", description="Behaviour-tree missions in MuJoCo.")
    sub = parser.add_subparsers(dest="command")
    run = sub.add_parser("run", help="run a mission in a simulated scenario and print its tree")
    run.add_argument("tree", nargs="?", default=None,
                     help="'package.module:function' or 'file.py:function' (default: trees.missions:find_object)")
    run.add_argument("--scenario", default=DEFAULT_SCENARIO, help="a registered name or a .yaml/.json file")
    run.add_argument("--seed", type=int, default=0)
    run.add_argument("--detector", default=None, help="yolo-auto (default: the shipped model on the fastest backend "
                     "that agrees with fp32 here, measured once and cached), yolo (fp32, onnxruntime), yolo-int8, "
                     "yolo-openvino, yolo-openvino-int8, yolo-opencv, truth (simulated ground truth), or a "
                     ".onnx/.pt model path")
    run.add_argument("--query", default=None, help="describe the object for the VLM, e.g. 'red ball' "
                     "(default: the scenario's query, if it has one)")
    run.add_argument("--pattern", default=None, help="sequential (default), parallel, adaptive, yolo_only, vlm_only")
    run.add_argument("--vlm", default="sim", choices=["sim", "openai"],
                     help="the VLM backend: the simulated VLM, or an OpenAI-compatible server")
    run.add_argument("--vlm-url", default=None, help="server base URL (default: $TREEHOUND_VLM_URL or $OPENAI_BASE_URL)")
    run.add_argument("--vlm-model", default=None, help="served model name (default: $TREEHOUND_VLM_MODEL)")
    run.add_argument("--vlm-profile", default=None, choices=["realistic", "ideal", "agreeing"],
                     help="the simulated VLM: realistic (default: deterministic per view, correlated errors, "
                          "native answer formats), ideal (exact boxes, independent errors) or agreeing "
                          "(realistic, but says yes to whatever it is asked about)")
    run.add_argument("--vlm-family", default=None, metavar="FAMILY",
                     help="the simulated VLM's answer format: canonical, qwen2.5-vl, qwen2-vl, qwen3-vl, "
                          "gemini, paligemma (realistic profile only)")
    run.add_argument("--memory", default=None, metavar="PATH",
                     help="spatial memory file (SQLite; created when missing): recall where the object was "
                          "verified before, go there first, remember a verified success (needs --query)")
    run.add_argument("--arg", action="append", default=[], metavar="KEY=VALUE", help="keyword argument for the tree")
    run.add_argument("--every", type=int, default=0, metavar="N",
                     help="print the tree every N ticks (default: whenever the statuses change)")
    run.add_argument("--quiet", action="store_true", help="print only the summary")
    run.add_argument("--json", action="store_true", help="print the summary as one JSON object on the last line")
    run.add_argument("--save", default=None, metavar="DIR", help="save the top-down path and the last frame as PNGs")
    from treehound.ask import add_ask_parser
    from treehound.robot_cli import add_robot_arguments, add_sim_robot_parser

    add_robot_arguments(run)

    add_ask_parser(sub)  # treehound ask "follow the ball" | --table (treehound/ask.py)
    run.add_argument("--latency", action="store_true",
                     help="print per-stage latency (median and p95 wall ms) after the summary")
    sub.add_parser("scenarios", help="list the registered scenarios")
    from treehound.detector_cli import add_detector_parsers

    add_detector_parsers(sub)  # make-dataset, train-detector, quantize-detector (treehound/detector_cli.py)
    from treehound.evaluation.command import add_parser as add_eval_parser

    add_eval_parser(sub)
    run.add_argument("--record", default=None, metavar="FILE.mcap",
                     help="record the run as MCAP for Foxglove (camera, boxes, poses, tree, models, log)")
    from treehound.recording.command import add_live_argument, add_parsers as add_recording_parsers

    from treehound.ros2_bag import add_bag_argument

    add_live_argument(run)  # --live [ADDR]: the same channels to Foxglove while it runs
    add_bag_argument(run)  # --bag PATH: the run as a ROS 2 bag (treehound/ros2_bag.py)
    add_recording_parsers(sub)  # treehound replay FILE.mcap | treehound movie FILE.mcap (treehound/recording)
    from treehound.perceive import add_perceive_parser

    add_perceive_parser(sub)  # treehound perceive BAG --query ... --out DIR (treehound/perceive.py)
    add_sim_robot_parser(sub)  # treehound sim-robot: the MuJoCo world as a ROS 2 robot (treehound/robot_cli.py)
    parser.commands = list(sub.choices)  # type: ignore[attr-defined]
    return parser


def _cmd_scenarios() -> int:
    from sim.scenarios import get_scenario, scenario_names

    for name in scenario_names():
        scenario = get_scenario(name)
        print(f"{name:22s} {scenario.description}")
    return 0


def _cmd_run(ns: argparse.Namespace) -> int:
    from sim.episode import MISSION_DETECTOR, run_episode
    from sim.scenarios import get_scenario
    from treehound.watch import tree_watcher, warnings_on_stderr
    from trees.loader import DEFAULT_TREE, resolve

    warnings_on_stderr()  # a VLM failing request after request is said while the mission runs

    tree = ns.tree or DEFAULT_TREE
    if ns.every < 0:
        raise UsageError(f"--every must be >= 0, got {ns.every}")
    if ns.seed < 0:
        raise UsageError(f"--seed must be >= 0, got {ns.seed}")
    if ns.save is not None:
        from treehound.cli_checks import check_output_dir

        check_output_dir(Path(ns.save), "--save")  # before the mission runs, not after
    scenario = get_scenario(ns.scenario)
    try:
        factory = resolve(tree)  # fail fast on a bad spec, before the world is built
    except SystemExit as stop:
        raise MissionError(f"{tree}: importing the tree called sys.exit({stop.code!r})") from None
    args = parse_args_kv(ns.arg)
    check_arg_types(factory, args)
    if ns.query is not None:
        args["query"] = ns.query
    if ns.pattern is not None:
        args["pattern"] = ns.pattern
    from perception.params import require_query
    from trees.missions import find_object

    if "query" in args and (ns.query is not None or factory is find_object):  # ValueError: one line, exit 2
        require_query(args["query"], name="--query" if ns.query is not None else "--arg query")
    if factory is find_object:
        from trees.patterns import PatternSettings

        PatternSettings.from_mapping(args)  # a bad pattern or value is bad input, before the world is built
    vlm_options: dict[str, Any] = {}
    if ns.vlm == "openai":
        vlm_options = {"base_url": ns.vlm_url, "model": ns.vlm_model}
    elif ns.vlm_url or ns.vlm_model:
        raise UsageError("--vlm-url and --vlm-model need --vlm openai")
    if ns.vlm != "sim" and (ns.vlm_profile or ns.vlm_family):
        raise UsageError("--vlm-profile and --vlm-family are settings of the simulated VLM (--vlm sim)")
    if ns.vlm_profile:
        vlm_options["profile"] = ns.vlm_profile
    if ns.vlm_family:
        from perception.vlm.families import FAMILIES

        if ns.vlm_family not in FAMILIES:
            raise UsageError(f"unknown --vlm-family {ns.vlm_family!r} (known: {', '.join(FAMILIES)})")
        if ns.vlm_profile == "ideal" and ns.vlm_family != "canonical":
            raise UsageError("the ideal simulated VLM answers in the canonical format only")
        vlm_options["family"] = ns.vlm_family
    from treehound.robot_cli import check_robot_flags, run_ros2_command
    from treehound.ros2_bag import bag_option, close_bag

    bag = bag_option(ns)  # checked before the world is built; refuses --robot ros2

    if ns.robot == "ros2":  # the same mission on a ROS 2 robot over DDS (treehound/robot_cli.py)
        return run_ros2_command(ns, tree, args, vlm_options)
    check_robot_flags(ns)
    detector = ns.detector or MISSION_DETECTOR
    on_tick, robot_factory = tree_watcher(scenario.name, ns.quiet, ns.every)
    if bag is not None:
        on_tick, robot_factory = bag.attach(on_tick, robot_factory)

    memory = None
    if ns.memory is not None:
        from perception.memory import SpatialMemory

        if "query" not in args and scenario.query is None:
            raise UsageError("--memory needs a query (only VLM-verified sightings are remembered): add --query")
        memory = SpatialMemory(ns.memory)  # MemoryFileError (bad file) is reported as bad input
    from treehound.recording.command import recorder_from_args

    recorder = recorder_from_args(ns)  # --record and --live: checked before the world is built
    from perception.memory import MemoryFileError
    from perception.yolo import ModelError
    from sim.scenarios import ScenarioError
    from trees.loader import TreeLoadError

    try:
        episode = run_episode(scenario, tree=tree, seed=ns.seed, detector=detector, args=args, on_tick=on_tick,
                              robot_factory=robot_factory, close=ns.save is None, vlm=ns.vlm,
                              vlm_options=vlm_options, memory=memory, recorder=recorder, depth=not ns.no_depth)
    except (UsageError, ScenarioError, TreeLoadError, MemoryFileError, ModelError):
        raise
    except SystemExit as stop:
        raise MissionError(f"the mission {tree} called sys.exit({stop.code!r})") from None
    except ValueError:
        raise  # an impossible parameter rejected by a component: reported as bad input
    except Exception as error:
        # The tree's factory or one of its leaves raised: the user's code, reported in one line.
        raise MissionError(f"the mission {tree} raised {type(error).__name__}: {one_line(error)}") from None
    finally:
        if memory is not None:
            memory.close()
        close_bag(bag)
        if recorder is not None and "episode" not in locals():
            recorder.close()
    summary = episode.summary
    if recorder is not None and summary["outcome"] == "error":
        from treehound.recording.command import finish_recorder

        finish_recorder(recorder, summary)  # a run that could not go on is the one worth replaying
    if summary["outcome"] == "error":
        raise UsageError(summary["error"])
    if summary["detector_errors"]:
        print(f"treehound: warning: the detector raised on {summary['detector_errors']} frame(s); first: "
              f"{summary['detector_error']}", file=sys.stderr)
    if ns.save:
        from treehound.pictures import save_pictures_or_warn

        save_pictures_or_warn(episode, Path(ns.save))  # a failed write is a warning: the summary is kept
    if recorder is not None:
        from treehound.recording.command import finish_recorder

        finish_recorder(recorder, summary)
    if not ns.json or not ns.quiet:
        print(f"=== {summary['outcome'].upper()} in {summary['scenario']} after {summary['sim_time_s']:.1f}s sim "
              f"({summary['ticks']} ticks, {summary['real_time_factor']}x real time)")
        if summary.get("search_result"):
            explored = summary["exploration"]
            print(f"    {summary['search_result']}: {explored['views']} views, {explored['seen_m2']} m2 seen")
        if summary["final_distance_m"] is not None:
            print(f"    final distance to goal {summary['final_distance_m']:.2f} m "
                  f"(success radius {summary['success_radius_m']} m), bearing {summary['final_bearing_deg']:+.1f} deg")
        print(f"    robot stopped: {summary['stopped']}; detector calls: {summary['detector_calls']}; "
              f"pattern: {summary['pattern']}; VLM calls: {summary['vlm_calls']} "
              f"({summary['vlm_rejections']} answers rejected, {summary['vlm_errors']} failed); "
              f"trace sha256 {summary['trace_sha256'][:16]}...")
        if "memory_recalled" in summary:
            recalled = summary["memory_recalled"]
            print("    memory: " + (f"recalled {recalled['description']!r} at {recalled['position'][:2]}"
                                    if recalled else "nothing recalled")
                  + f"; marked stale {summary['memory_marked_stale'] or 'none'}; "
                  f"remembered {[o['position'][:2] for o in summary['memory_remembered']] or 'nothing'}")
            effect = summary.get("memory_effect")
            if effect:
                print(f"    memory did: {effect['local_search']}"
                      + (f" after {effect['local_search_s']:.1f}s (lost at most {effect['time_lost_s']:.1f}s)"
                         if effect["time_lost_s"] else "")
                      + f"; records written {effect['records_written']}")
        for message in summary.get("memory_errors", []):
            print(f"    memory: WRITE FAILED: {message}")
    for message in summary.get("memory_errors", []):
        print(f"treehound: warning: memory write failed: {message}", file=sys.stderr)
    if ns.latency and "latency_ms" in summary:
        from perception.latency import format_table

        print(f"    per-stage latency (wall ms; VLM time-to-answer in robot ms); detector "
              f"{summary['detector_fps']} FPS at its median")
        print(format_table(summary["latency_ms"]))
    if ns.json:
        print(json.dumps(summary, sort_keys=True))
    return 0 if summary["outcome"] in ("success", "failure", "timeout", "false_success") else 1


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of the ``treehound`` console script.

    Returns:
        The exit status: 0 on a completed command, 2 on bad input.
    """
    parser = _build_parser()
    ns = parser.parse_args(argv)
    from perception.memory import MemoryFileError
    from sim.scenarios import ScenarioError
    from trees.loader import TreeLoadError

    try:
        if ns.command == "run":
            return _cmd_run(ns)
        if ns.command == "ask":
            from treehound.ask import cmd_ask

            return cmd_ask(ns)
        if ns.command == "scenarios":
            return _cmd_scenarios()
        if ns.command in ("make-dataset", "train-detector", "quantize-detector", "bench-detector"):
            from treehound.detector_cli import run_detector_command

            return run_detector_command(ns)
        if ns.command in ("replay", "movie"):
            from treehound.recording.command import cmd_movie, cmd_replay

            return (cmd_replay if ns.command == "replay" else cmd_movie)(ns)
        if ns.command == "sim-robot":
            from treehound.robot_cli import cmd_sim_robot

            return cmd_sim_robot(ns)
        if ns.command == "perceive":
            from treehound.perceive import cmd_perceive

            return cmd_perceive(ns)
        if ns.command == "eval":
            from treehound.evaluation.command import run as run_eval

            return run_eval(ns)
        parser.error("no command given (one of: " + ", ".join(parser.commands) + "; 'treehound --help' explains them)")
    except (UsageError, ScenarioError, TreeLoadError, MemoryFileError, MissionError) as error:
        print(f"treehound: error: {one_line(error)}", file=sys.stderr)
        return 2
    except (ValueError, OverflowError) as error:  # an impossible parameter rejected by a component
        print(f"treehound: error: {one_line(error)}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

"""One settings source: a setting given as text on the command line, in a suite or as a Python
keyword becomes the same value and is refused with the same words; nobody restates a default."""

from __future__ import annotations

import inspect

import pytest

from tests.test_patterns import BlindRobot, Detector
from treehound.cli import check_arg_types, main, parse_args_kv
from trees.missions import find_object
from trees.patterns import PatternSettings

VANTAGE = [(1.0, 0.0)]


def _budget(**args) -> float:
    return find_object(BlindRobot(), Detector(), vantage_points=VANTAGE, **args).root.duration_s


def _suite(tmp_path, args: dict):
    from treehound.evaluation.suite import suite_from_dict

    return suite_from_dict({"name": "s", "worlds": [{"scenario": "ball_in_view"}], "args": args}, base=tmp_path)


def test_text_from_the_cli_a_suite_and_a_keyword_gives_the_same_value(tmp_path):
    cli = parse_args_kv(["budget_s=60", "max_speed=0.3"])
    check_arg_types(find_object, cli)
    assert cli == {"budget_s": 60.0, "max_speed": 0.3} and isinstance(cli["budget_s"], float)
    (episode, *_) = _suite(tmp_path, {"budget_s": "60"}).episodes()
    assert _budget(**cli) == _budget(**dict(episode.args)) == _budget(budget_s="60") == _budget(budget_s=60) == 60.0
    assert PatternSettings.from_mapping({"max_speed": "0.3"}).max_speed == 0.3
    assert PatternSettings.from_mapping({"budget_s": " 1e3 "}).budget_s == 1000.0


@pytest.mark.parametrize("value, shown", [("true", "True"), ("[1, 2]", "[1, 2]"), ("fast", "'fast'")])
def test_a_bad_value_has_one_wording_everywhere(tmp_path, capsys, value, shown):
    from treehound.evaluation.suite import SuiteError

    words = f"budget_s: expected a number, got {shown}"
    assert main(["run", "--arg", f"budget_s={value}"]) == 2
    assert capsys.readouterr().err.strip() == f"treehound: error: --arg {words}"
    parsed = parse_args_kv([f"budget_s={value}"])["budget_s"]
    with pytest.raises(SuiteError) as suite_error:
        _suite(tmp_path, {"budget_s": parsed})
    assert str(suite_error.value) == f"patterns/args: {words}"
    with pytest.raises(ValueError) as keyword_error:
        _budget(budget_s=parsed)
    assert str(keyword_error.value) == words


def test_range_checks_and_unknown_names_are_the_settings_own():
    for route in (lambda: _budget(budget_s="-5"), lambda: PatternSettings.from_mapping({"budget_s": -5})):
        with pytest.raises(ValueError, match=r"^budget_s must be in \[1, 86400\] s, got -5"):
            route()
    with pytest.raises(ValueError, match=r"^unknown setting 'max_sped' \(known: pattern, search, seen_range_m, vlm_seen_range_m, budget_s, "):
        _budget(max_sped=0.3)
    assert PatternSettings.from_mapping({"query": "red ball"}) == PatternSettings()  # not strict: others ignored
    with pytest.raises(ValueError, match="unknown pattern 'telepathy'"):
        PatternSettings.from_mapping({"pattern": "telepathy"})


def test_a_user_tree_gets_its_other_arguments_as_parsed():
    def tree(robot, budget_s: float = 9.0, colour: str = "red", speed: float = 1.0):
        raise AssertionError("not called")

    args = parse_args_kv(["budget_s=12", "colour=true", "speed=fast"])
    check_arg_types(tree, args)
    assert args == {"budget_s": 12.0, "colour": True, "speed": "fast"}
    with pytest.raises(Exception, match=r"--arg budget_s: expected a number, got True"):
        check_arg_types(tree, {"budget_s": True})


def test_no_caller_restates_a_default():
    from treehound.ask import ask_episode
    from trees.approach import approach
    from trees.commander import command_mission, dispatch
    from trees.memory import explore_near_first, go_there, memory_first
    from trees.missions import perceive
    from trees.search import scan_and_move, search
    from trees.verify import check_candidate

    params = inspect.signature(find_object).parameters
    assert not set(params) & set(PatternSettings.names())
    assert params["settings"].default is None
    assert tuple(find_object.keyword_names) == PatternSettings.names()
    renamed = {"stop_short_m": "memory_stop_short_m", "local_budget_s": "memory_local_budget_s",
               "local_radius_m": "memory_goal_radius_m"}
    defaults = PatternSettings()
    for function in (ask_episode, approach, command_mission, dispatch, explore_near_first, go_there, memory_first,
                     perceive, scan_and_move, search, check_candidate):
        for name, param in inspect.signature(function).parameters.items():
            setting = renamed.get(name, name)
            if setting in PatternSettings.names():  # a value of its own (go_there's 0.5 m/s) is not a restatement
                assert param.default != getattr(defaults, setting), (function.__name__, name)

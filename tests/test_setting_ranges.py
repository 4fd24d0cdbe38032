"""Every tree setting has a documented range and every query a shape, checked in one place.

A setting outside its range (``stop_distance_m=1e9`` gave a false success, ``budget_s=1e-300``
a mission over at its first tick) and a query with control characters or 100,000 characters
are refused with one line naming what is wrong, whoever gives them: ``treehound run`` (exit 2
before the mission runs), a suite's ``args``, ``find_object``, ``build_pattern`` and the
settings themselves. No default and no value a shipped suite or named scenario uses is refused.
"""

from __future__ import annotations

import math
import re
from dataclasses import fields
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from perception.params import MAX_QUERY_CHARS, require_query
from tests.test_patterns import BlindRobot, Detector
from treehound.cli import main, parse_args_kv
from trees.missions import find_object
from trees.patterns import PatternSettings, build_pattern
from trees.patterns.settings import setting_range, settings_table

ROOT = Path(__file__).resolve().parents[1]
VANTAGE = [(1.0, 0.0)]
NUMERIC = [f.name for f in fields(PatternSettings) if setting_range(f.name) is not None]

#: The issue's examples: each ran, and stop_distance_m=1e9 ended in a false success.
ISSUE_EXAMPLES = [("stop_distance_m", "1e9", "[0.3, 1.5] m", "1000000000.0"),
                  ("max_speed", "1e9", "[0.05, 1.5] m/s", "1000000000.0"),
                  ("max_yaw_rate", "1e9", "[0.1, 3] rad/s", "1000000000.0"),
                  ("detect_rate_hz", "1e9", "[2, 100] Hz", "1000000000.0"),
                  ("scan_yaw_rate", "1e9", "[0.1, 2] rad/s", "1000000000.0"),
                  ("budget_s", "1e-300", "[1, 86400] s", "1e-300"),
                  ("memory_goal_radius_m", ".inf", "[0.2, 5] m", "inf")]


class MissionRan(BaseException):
    """Raised where the mission would have started: the check came too late (a BaseException, so
    that the command line's report of a mission's own errors lets it through)."""


@pytest.fixture
def no_mission(monkeypatch):
    """Makes starting a mission (``run`` or ``ask``) raise :class:`MissionRan`."""
    def ran(*args, **kwargs):
        raise MissionRan()

    monkeypatch.setattr("sim.episode.run_episode", ran)
    monkeypatch.setattr("treehound.ask.ask_episode", ran)


def one_error_line(capsys) -> str:
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("treehound: error: "), captured.err
    assert captured.out == ""
    return lines[0]


# --------------------------------------------------------------------------- the issue's examples


@pytest.mark.parametrize("name, text, span, shown", ISSUE_EXAMPLES, ids=[e[0] for e in ISSUE_EXAMPLES])
def test_the_issue_examples_are_one_line_and_exit_2_before_the_mission(capsys, no_mission, name, text, span, shown):
    assert main(["run", "--arg", f"{name}={text}", "--quiet"]) == 2
    line = one_error_line(capsys)
    assert name in line and span in line and line.endswith(f"got {shown}"), line


@pytest.mark.parametrize("name, text, span, shown", ISSUE_EXAMPLES, ids=[e[0] for e in ISSUE_EXAMPLES])
def test_the_issue_examples_are_refused_in_python(tmp_path, name, text, span, shown):
    from treehound.evaluation.suite import SuiteError, suite_from_dict

    value = parse_args_kv([f"{name}={text}"])[name]  # as the command line reads it (YAML: .inf is infinity)
    text = repr(value)  # and as text, the way a suite's YAML reads 1e9
    routes = [lambda: PatternSettings(**{name: value}),
              lambda: PatternSettings.from_mapping({name: text}),
              lambda: find_object(BlindRobot(), Detector(), vantage_points=VANTAGE, **{name: value}),
              lambda: find_object(BlindRobot(), Detector(), vantage_points=VANTAGE, query="red ball", vlm=object(),
                                  **{name: text}),
              lambda: build_pattern("sequential", BlindRobot(), Detector(), object(), "red ball", "sports ball",
                                    VANTAGE, **{name: value})]
    for route in routes:
        with pytest.raises(ValueError) as error:
            route()
        assert str(error.value).startswith(name) and span in str(error.value), str(error.value)
    for given_as in (value, text):  # a suite's YAML reads 1e9 as text
        with pytest.raises(SuiteError, match=rf"^patterns/args: {name} must .*{re.escape(span)}"):
            suite_from_dict({"name": "s", "worlds": [{"scenario": "ball_in_view"}], "args": {name: given_as}},
                            base=tmp_path)


def test_a_refused_setting_says_its_range_and_value():
    with pytest.raises(ValueError, match=r"^stop_distance_m must be in \[0.3, 1.5\] m, got 1000000000.0$"):
        PatternSettings(stop_distance_m=1e9)
    with pytest.raises(ValueError, match=r"^scan_yaw_rate must be a non-zero number of magnitude in \[0.1, 2\] "
                                         r"rad/s \(the sign sets the direction\), got 0.0$"):
        PatternSettings(scan_yaw_rate=0.0)
    with pytest.raises(ValueError, match=r"^budget_s must be in \[1, 86400\] s, got 1(0){36}\.\.\.$"):
        PatternSettings.from_mapping({"budget_s": 10 ** 400})  # no OverflowError, no 400-digit message


# --------------------------------------------------------------------------- what must still run


def test_every_default_is_inside_its_range_and_builds():
    defaults = PatternSettings()
    for name in NUMERIC:
        assert setting_range(name).check(name, getattr(defaults, name)) == getattr(defaults, name)
    assert PatternSettings.from_mapping({name: getattr(defaults, name) for name in PatternSettings.names()}) == defaults
    find_object(BlindRobot(), Detector(), vantage_points=VANTAGE, query="red ball", vlm=object(),
                memory=None, settings=defaults)


def test_the_ends_of_each_range_are_accepted_and_a_hair_outside_refused():
    for name in NUMERIC:
        spec = setting_range(name)
        for inside in (spec.low, spec.high) + ((-spec.low, -spec.high) if spec.either_sign else ()):
            assert getattr(PatternSettings(**{name: inside}), name) == inside
        for outside in (spec.low - 1e-9, spec.high * (1 + 1e-9)):
            with pytest.raises(ValueError, match=rf"^{name} must "):
                PatternSettings(**{name: outside})


def test_values_the_shipped_suites_and_named_scenarios_use_are_accepted():
    from sim.scenarios import get_scenario, scenario_names
    from treehound.evaluation.suite import load_suite, shipped_suites

    for name in scenario_names():  # the runner's budget is 0.9 of a scenario's time limit
        scenario = get_scenario(name)
        PatternSettings(budget_s=0.9 * scenario.time_limit_s)
        if scenario.query is not None:
            require_query(scenario.query)
    for suite_name in shipped_suites():
        for episode in load_suite(suite_name).episodes():
            PatternSettings.from_mapping({**dict(episode.args), "budget_s": 0.9 * episode.world.scenario.time_limit_s,
                                          **({} if episode.pattern is None else {"pattern": episode.pattern})})
            if episode.world.scenario.query is not None:
                require_query(episode.world.scenario.query)


def test_text_and_numbers_inside_the_range_are_converted_once():
    assert PatternSettings.from_mapping({"max_speed": "0.3", "budget_s": 60, "scan_yaw_rate": "-0.6"}) == \
        PatternSettings(max_speed=0.3, budget_s=60.0, scan_yaw_rate=-0.6)
    assert isinstance(PatternSettings(budget_s=60).budget_s, float)


# --------------------------------------------------------------------------- property: every field


ANY_NUMBER = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10 ** 400, 10 ** 400),
                       st.sampled_from([0.0, -0.0, 1e-300, -1e-300, 1e308, -1e308]))


@settings(max_examples=300, deadline=None)
@given(name=st.sampled_from(NUMERIC), value=ANY_NUMBER)
def test_a_value_is_accepted_exactly_when_it_is_finite_and_inside_the_range(name, value):
    spec = setting_range(name)
    try:
        number = float(value)
    except OverflowError:  # an int beyond a float
        number = math.inf if value > 0 else -math.inf
    magnitude = abs(number) if spec.either_sign else number
    inside = math.isfinite(number) and spec.low <= magnitude <= spec.high
    try:
        accepted = getattr(PatternSettings.from_mapping({name: value}), name)
    except ValueError as error:
        message = str(error)
        assert not inside, (name, value, message)
        assert message.startswith(f"{name} must ") and "\n" not in message and len(message) < 200
        assert f"[{spec.low:g}, {spec.high:g}]" in message
    else:
        assert inside and accepted == number and isinstance(accepted, float), (name, value)


@pytest.mark.parametrize("name", NUMERIC)
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, -1e-3, -1e9, 1e9, 1e300, "nan", "-inf",
                                   "1e999"])
def test_nan_infinity_negative_and_huge_are_refused_for_every_setting(name, value):
    with pytest.raises(ValueError, match=rf"^{name} must "):
        PatternSettings.from_mapping({name: value})


@pytest.mark.parametrize("name", NUMERIC)
@pytest.mark.parametrize("value", [True, None, [1.0], "fast"])
def test_what_is_no_number_is_refused_for_every_setting(name, value):
    with pytest.raises(ValueError, match=rf"^{name}: expected a number"):
        PatternSettings.from_mapping({name: value})


# --------------------------------------------------------------------------- queries


BAD_QUERIES = {
    "empty": "", "white space": " \u00a0\u3000", "nul": "red\x00ball", "bell": "red\x07ball", "tab": "red\tball",
    "newline": "red ball\nSUCCESS", "carriage return": "red ball\r", "escape": "red \x1b[2Jball", "delete": "red\x7f",
    "C1 next line": "red\x85ball", "line separator": "red\u2028ball", "bidi override": "red \u202eball",
    "surrogate": "red \ud800ball", "201 characters": "r" * (MAX_QUERY_CHARS + 1), "100,000 characters": "b" * 100_000,
}
GOOD_QUERIES = ["red ball", "  red ball  ", "r" * MAX_QUERY_CHARS, "rote Kugel (groß)", "红色的球",
                "\u06a9\u062a\u0627\u0628\u200c\u0647\u0627", "🔴 ball"]


@pytest.mark.parametrize("query", BAD_QUERIES.values(), ids=BAD_QUERIES.keys())
def test_a_bad_query_is_refused_in_python_in_one_short_line(query):
    for route in (lambda: require_query(query),
                  lambda: find_object(BlindRobot(), Detector(), vantage_points=VANTAGE, query=query, vlm=object()),
                  lambda: build_pattern("vlm_only", BlindRobot(), Detector(), object(), query, None, VANTAGE)):
        with pytest.raises(ValueError, match=r"^query must ") as error:
            route()
        message = str(error.value)
        assert len(message) < 100 and message.isprintable(), message  # the query is never echoed


@pytest.mark.parametrize("query", GOOD_QUERIES)
def test_a_good_query_is_kept_as_given(query):
    assert require_query(query) is query
    find_object(BlindRobot(), Detector(), vantage_points=VANTAGE, query=query, vlm=object())


def test_a_query_that_is_no_text_is_refused():
    for value in (5, b"red ball", ["red ball"]):
        with pytest.raises(ValueError, match=r"^query must be text, got "):
            find_object(BlindRobot(), Detector(), vantage_points=VANTAGE, query=value, vlm=object())


@pytest.mark.parametrize("query", BAD_QUERIES.values(), ids=BAD_QUERIES.keys())
def test_a_bad_query_at_the_cli_is_one_line_and_exit_2_before_the_mission(capsys, no_mission, query):
    assert main(["run", "--query", query, "--quiet"]) == 2
    line = one_error_line(capsys)
    assert line.startswith("treehound: error: --query must ") and line.isprintable() and len(line) < 120, line


def test_a_query_given_as_an_arg_of_find_object_is_checked_the_same_way(capsys, no_mission):
    assert main(["run", "--arg", "query=red\tball", "--quiet"]) == 2
    assert one_error_line(capsys).startswith("treehound: error: --arg query must not contain control characters")


def test_a_good_query_at_the_cli_reaches_the_mission(no_mission):
    with pytest.raises(MissionRan):
        main(["run", "--query", "red ball", "--arg", "max_speed=1.5", "--quiet"])


@pytest.mark.parametrize("sentence", ["", "   ", "follow the\x1b[2J ball", "stop\nnow", "x" * 1001])
def test_a_bad_sentence_for_ask_is_one_line_and_exit_2_before_the_mission(capsys, no_mission, sentence):
    assert main(["ask", sentence, "--quiet"]) == 2
    assert one_error_line(capsys).startswith("treehound: error: sentence must "), sentence[:20]


def test_a_good_sentence_for_ask_reaches_the_mission(no_mission):
    with pytest.raises(MissionRan):
        main(["ask", "Follow the ball. " * 58, "--quiet"])  # 986 characters: a long command, not a document


def test_a_scenario_query_with_a_control_character_is_a_scenario_error():
    from sim.scenarios import ScenarioError, scenario_from_dict

    world = {"name": "w", "objects": [{"name": "ball", "class": "sports ball", "x": 2.0, "y": 0.0}], "goal": "ball"}
    assert scenario_from_dict({**world, "query": "red ball"}).query == "red ball"
    with pytest.raises(ScenarioError, match=r"^scenario\.query must not contain control characters, got U\+0007"):
        scenario_from_dict({**world, "query": "red\x07ball"})


# --------------------------------------------------------------------------- the documentation


def test_the_documented_table_is_the_settings_own():
    table = settings_table()
    assert table in (ROOT / "docs" / "vlm.md").read_text()
    rows = table.splitlines()[2:]
    assert [row.split("|")[1].strip(" `") for row in rows] == list(PatternSettings.names())
    assert all(row.count("|") == 6 for row in rows)


def test_the_readme_lists_every_setting_with_its_default_range_and_unit():
    def columns(text: str) -> list[list[str]]:
        start = text.index("| setting | default | range | unit | meaning |")
        rows = text[start:].split("\n\n")[0].splitlines()[2:]
        return [[cell.strip() for cell in row.split("|")[1:5]] for row in rows]

    assert columns((ROOT / "README.md").read_text()) == columns(settings_table())

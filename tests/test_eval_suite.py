"""Suite files: the schema, its errors (one line, exit 2), expansion into episodes, the shipped suites."""

from __future__ import annotations

import textwrap

import pytest
import yaml

from treehound.cli import main
from treehound.evaluation.suite import DEFAULT_PROFILE, SuiteError, load_suite, shipped_suites, suite_from_dict

MINIMAL = {"name": "tiny", "worlds": [{"scenario": "ball_in_view"}]}


def test_minimal_suite_takes_the_defaults():
    suite = suite_from_dict(MINIMAL)
    (spec,) = suite.episodes()
    assert spec.tree == "trees.missions:find_object" and spec.pattern == "sequential"
    assert spec.detector == "yolo-auto" and spec.vlm_profile == DEFAULT_PROFILE and spec.seed == 0
    assert spec.run_vlm_options() == {}  # "default" passes no profile: runs before profiles exist
    assert spec.world.family == "scenario" and spec.coordinates()["has_goal"] is True


def test_expansion_is_the_cross_product_with_stable_keys():
    data = {"name": "x", "worlds": [{"scenario": "ball_in_view"}, {"scenario": "no_ball", "family": "empty"},
                                    {"generate": {"seeds": {"start": 5, "stop": 8}, "arena": 6}}],
            "seeds": [0, 1], "patterns": ["sequential", "parallel"], "detectors": ["truth"],
            "vlm_profiles": ["default", "realistic"]}
    episodes = suite_from_dict(data).episodes()
    assert len(episodes) == 5 * 2 * 2 * 1 * 2
    keys = [e.key for e in episodes]
    assert len(set(keys)) == len(keys)
    assert keys == [e.key for e in suite_from_dict(data).episodes()]  # same file, same keys (resume)
    realistic = next(e for e in episodes if e.vlm_profile == "realistic")
    assert realistic.run_vlm_options() == {"profile": "realistic"}
    assert {e.world.family for e in episodes} == {"scenario", "empty", "generated"}
    assert [e.world.world_seed for e in episodes if e.world.family == "generated"][::8] == [5, 6, 7]


def test_a_changed_world_is_a_different_episode():
    a = suite_from_dict({"name": "x", "worlds": [{"generate": {"seeds": [3], "arena": 6}}]}).episodes()[0]
    b = suite_from_dict({"name": "x", "worlds": [{"generate": {"seeds": [3], "arena": 7}}]}).episodes()[0]
    assert a.world.id == b.world.id and a.key != b.key


def test_overrides_replace_the_profiles_and_detectors():
    suite = suite_from_dict({**MINIMAL, "vlm_profiles": ["realistic", "ideal"], "detectors": ["yolo", "truth"]})
    assert len(suite.episodes()) == 4
    one = suite.with_overrides(vlm_profile="default", detector="truth")
    assert [(e.vlm_profile, e.detector) for e in one.episodes()] == [("default", "truth")]


def test_file_worlds_are_relative_to_the_suite(tmp_path):
    (tmp_path / "w.yaml").write_text(yaml.safe_dump({"name": "mine", "objects": [], "goal": None}))
    (tmp_path / "s.yaml").write_text(yaml.safe_dump({"name": "s", "worlds": [{"file": "w.yaml"}]}))
    (spec,) = load_suite(str(tmp_path / "s.yaml")).episodes()
    assert spec.world.id == "file:w.yaml" and spec.world.scenario.name == "mine"


@pytest.mark.parametrize("data, message", [
    ({"worlds": [{"scenario": "ball_in_view"}]}, "'name' is a required property"),
    ({"name": "x"}, "'worlds' is a required property"),
    ({"name": "x", "worlds": []}, "worlds: [] should be non-empty"),
    ({"name": "x", "worlds": [{"scenario": "ball_in_view", "file": "a.yaml"}]}, "exactly one of"),
    ({"name": "x", "worlds": [{"family": "f"}]}, "exactly one of"),
    ({**MINIMAL, "patterns": "sequential"}, "patterns: 'sequential' is not of type 'array'"),
    ({**MINIMAL, "colour": 3}, "unknown field(s) colour"),
    ({"name": "x", "worlds": [{"generate": {"seeds": [1], "arenas": 5}}]}, "unknown field(s) arenas"),
    ({"name": "x", "worlds": [{"generate": {"arena": 5}}]}, "'seeds' is a required property"),
    ({"name": "x", "worlds": [{"generate": {"seeds": [-1]}}]}, "worlds[0].generate.seeds"),
    ({"name": "x", "worlds": [{"generate": {"seeds": {"start": 4, "stop": 2}}}]}, "stop (2) must be > start"),
    ({"name": "x", "worlds": [{"generate": {"seeds": [1], "goal": 1.5}}]}, "worlds[0].generate.goal"),
    ({"name": "x", "worlds": [{"generate": {"seeds": [1], "colours": ["red", "mauve"]}}]}, "unknown mauve"),
    ({"name": "x", "worlds": [{"generate": {"seeds": [1], "arena": 5, "goal_distance": 12}}]}, "impossible"),
    ({"name": "x", "worlds": [{"scenario": "no_such_world"}]}, "worlds[0]: unknown scenario 'no_such_world'"),
    ({"name": "x", "worlds": [{"file": "missing.yaml"}]}, "scenario file not found"),
    ({"name": "x", "worlds": [{"scenario": "ball_in_view"}, {"scenario": "ball_in_view"}]}, "listed twice"),
    ({**MINIMAL, "limits": {"wall_s": 0}}, "limits.wall_s"),
    ({"name": "bad name", "worlds": [{"scenario": "ball_in_view"}]}, "name"),
])
def test_bad_suites_name_the_field(data, message):
    with pytest.raises(SuiteError) as info:
        suite_from_dict(data)
    text = str(info.value)
    assert message in text and "\n" not in text


@pytest.mark.parametrize("content, message", [
    (None, "suite not found"),
    ("name: [unclosed", "malformed suite file"),
    ("- just\n- a list\n", "is not of type 'object'"),
    ("name: x\nworlds:\n  - scenario: ball_in_view\npatterns: 7\n", "patterns"),
])
def test_cli_reports_a_bad_suite_in_one_line_exit_2(tmp_path, capsys, content, message):
    path = tmp_path / "suite.yaml"
    if content is not None:
        path.write_text(textwrap.dedent(content))
    assert main(["eval", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("treehound: error:") and message in err and "\n" not in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("argv, message", [
    (["--workers", "0"], "--workers must be >= 1"),
    (["--wall-limit", "-1"], "--wall-limit must be in (0, 86400] seconds"),
    (["--compare", "/nonexistent/run"], "--compare: no records"),
])
def test_cli_rejects_bad_options(tmp_path, capsys, argv, message):
    assert main(["eval", "smoke", "--out", str(tmp_path / "o")] + argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err


def test_shipped_suites_parse_and_name_the_realistic_profile():
    assert {"smoke", "generalise", "hard"} <= set(shipped_suites())
    smoke, generalise, hard = (load_suite(n) for n in ("smoke", "generalise", "hard"))
    assert 10 <= len(smoke.episodes()) <= 14
    patterns = {"sequential", "parallel", "adaptive", "yolo_only", "vlm_only"}
    assert set(generalise.patterns) == patterns
    assert sum(w.scenario.goal is not None for w in generalise.worlds) >= 100
    assert {"far", "small", "occluded", "crowded", "near_wall"} <= {w.family for w in hard.worlds}
    for suite in (smoke, generalise, hard):
        assert suite.vlm_profiles == ("realistic",)


def test_max_worlds_keeps_the_first_worlds_of_each_item_in_proportion():
    generalise = load_suite("generalise")
    few = generalise.with_overrides(max_worlds=6)
    ids = [w.id for w in few.worlds]
    assert ids == [f"gen:colour:{s}" for s in range(1000, 1005)] + ["gen:colour_nogoal:1100"]
    whole = {e.key for e in generalise.episodes()}
    assert {e.key for e in few.episodes()} <= whole  # a later full run resumes from these
    with pytest.raises(SuiteError):
        generalise.with_overrides(max_worlds=0)


def test_the_documented_suite_example_parses(tmp_path):
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parent.parent / "docs" / "evaluation.md").read_text()
    block = re.search(r"```yaml\n(name: mine\n.*?)```", text, re.S)
    assert block, "docs/evaluation.md lost its suite example"
    (tmp_path / "my_world.yaml").write_text(yaml.safe_dump({"name": "my_world", "objects": []}))
    suite = suite_from_dict(yaml.safe_load(block.group(1)), base=tmp_path)
    assert len(suite.worlds) == 52 and len(suite.episodes()) == 52 * 2 * 2
    assert {w.family for w in suite.worlds} == {"scenario", "file", "cluttered"}

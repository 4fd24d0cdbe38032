"""Suite input that is not clean: refused in one line on stderr with exit status 2, quickly,
before any episode runs (and before any world is generated where a count is the problem).

Suite files go through the scenario files' bounded loader (size, nodes, aliases, depth,
YAML 1.2 floats); seeds, worlds, episodes, generated-world knobs, limits and ``--workers``
are bounded; every detector, simulated-VLM profile and option, tree and argument is checked
as the episodes would check it; the run folder is checked before work starts.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import textwrap
import time

import pytest

from sim.scenarios.generated import WorldError, WorldKnobs, generate_world
from treehound.cli import main
from treehound.evaluation.suite import SuiteError, load_suite

#: Seconds a refusal may take (generous: the host is shared; a refusal takes milliseconds).
FAST_S = 5.0
HEAD = "name: s\nworlds:\n  - scenario: ball_in_view\ndetectors: [truth]\nvlm_profiles: [default]\n"


@pytest.fixture(scope="module", autouse=True)
def warm():
    """Imports what a refusal may touch, so the timings below measure the checks, not imports."""
    import sim.episode  # noqa: F401
    import trees.missions  # noqa: F401


def refused(tmp_path, capsys, text: str, message: str, *options: str, name: str = "suite.yaml") -> str:
    """Runs ``eval`` on a suite of ``text`` and asserts one line on stderr naming ``message``,
    exit status 2, within :data:`FAST_S`, and no run folder."""
    path = tmp_path / name
    if text is not None:
        path.write_text(text)
    out = tmp_path / "out"
    start = time.perf_counter()
    code = main(["eval", str(path), "--out", str(out), "--quiet", "--no-plots", "--workers", "1", *options])
    elapsed = time.perf_counter() - start
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(lines) == 1, lines
    assert lines[0].startswith("treehound: error: ") and message in lines[0], lines[0]
    assert elapsed < FAST_S and not out.exists()
    return lines[0]


def bomb(levels: int = 9) -> str:
    """A "billion laughs" value: nine levels of ten aliases stand for 10**9 strings."""
    items = ["&a [" + ", ".join(['"lol"'] * 10) + "]"]
    for level in range(1, levels):
        prev, name = chr(ord("a") + level - 1), chr(ord("a") + level)
        items.append(f"&{name} [" + ", ".join([f"*{prev}"] * 10) + "]")
    return "[" + ", ".join(items) + "]"


# --------------------------------------------------------------------------- the bounded loader

def test_a_50_mb_suite_is_refused_before_it_is_read(tmp_path, capsys):
    path = tmp_path / "big.yaml"
    with open(path, "wb") as handle:  # sparse: 50 MB on paper, nothing on disk
        handle.write(HEAD.encode())
        handle.truncate(50 * 1024 * 1024)
    refused(tmp_path, capsys, None, "more than the limit of 262144 bytes", name="big.yaml")


def test_a_suite_just_over_the_size_limit_is_refused(tmp_path, capsys):
    refused(tmp_path, capsys, HEAD + "# padding\n" * 30_000, "more than the limit of 262144 bytes")


@pytest.mark.parametrize("where", ["description: {}\n", "args: {{query: {}}}\n"])
def test_an_alias_bomb_in_a_description_or_an_argument_is_refused(tmp_path, capsys, where):
    refused(tmp_path, capsys, HEAD + where.format(bomb()), "suite file too large: more than 20000 YAML nodes")


def test_arguments_nested_5000_deep_are_refused(tmp_path, capsys):
    refused(tmp_path, capsys, HEAD + "args: {x: " + "[" * 5000 + "]" * 5000 + "}\n",
            "suite file nested deeper than 32 levels")


def test_1e3_is_a_number_as_in_a_scenario_file(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(HEAD + "limits: {wall_s: 1e3}\nargs: {budget_s: 2.5e1}\n")
    suite = load_suite(str(path))
    assert suite.wall_s == 1000.0 and suite.args == {"budget_s": 25.0}


# --------------------------------------------------------------------------- counts and knobs

@pytest.mark.parametrize("text, message", [
    (HEAD + "seeds: {start: 0, stop: 1000000000000}\n", "seeds: 1000000000000 seeds, more than the limit of 10000"),
    ("name: s\nworlds:\n  - generate: {seeds: {start: 0, stop: 1000000000000}}\n",
     "worlds[0].generate.seeds: 1000000000000 seeds, more than the limit of 10000"),
    ("name: s\nworlds:\n" + "".join(f"  - generate: {{seeds: {{start: {i}0000, stop: {i + 1}0000}}}}\n"
                                     for i in range(1, 3)), "20000 worlds, more than the limit of 10000"),
    ("name: s\nworlds:\n" + "".join(f"  - scenario: {n}\n" for n in ("ball_in_view", "ball_far", "no_ball"))
     + "seeds: {start: 0, stop: 10000}\npatterns: [sequential, parallel, adaptive, vlm_only]\n",
     "= 120000 episodes, more than the limit of 100000"),
    ("name: s\nworlds:\n  - generate: {seeds: [0], distractors: [1000000000, 1000000000]}\n",
     "distractors: expected values in [0, 40], got [1000000000, 1000000000]"),
    ("name: s\nworlds:\n  - generate: {seeds: [0], arena: [1.0e+9, 1.0e+9]}\n",
     "arena: expected values in [3, 40], got [1000000000.0, 1000000000.0]"),
    ("name: s\nworlds:\n  - generate: {seeds: [0], arena: 1" + "0" * 400 + "}\n", "arena: expected finite"),
    ("name: s\nworlds:\n  - generate: {seeds: [0], success_radius_m: .nan}\n",
     "worlds[0].generate.success_radius_m: NaN is not a value"),
])
def test_counts_and_knobs_beyond_their_bounds_are_refused(tmp_path, capsys, text, message):
    refused(tmp_path, capsys, text, message)


def test_the_generator_bounds_its_knobs_for_python_callers_too():
    start = time.perf_counter()
    for knobs, message in ((WorldKnobs(arena=(1e9, 1e9)), r"arena: expected values in \[3, 40\]"),
                           (WorldKnobs(distractors=(10 ** 9, 10 ** 9)), r"distractors: expected values in \[0, 40\]"),
                           (WorldKnobs(obstacles=(1.5, 2)), "obstacles: expected"),
                           (WorldKnobs(time_limit_s=float("nan")), r"time_limit_s: expected a number in \(0, 86400\]")):
        with pytest.raises(WorldError, match=message):
            generate_world(0, knobs)
    assert time.perf_counter() - start < FAST_S


# --------------------------------------------------------------------------- limits and options

@pytest.mark.parametrize("text, options, message", [
    (HEAD + "limits: {wall_s: .nan}\n", (), "limits.wall_s: NaN is not a value"),
    (HEAD + "limits: {wall_s: .inf}\n", (), "limits.wall_s"),
    (HEAD + "limits: {memory_mb: 1}\n", (), "limits.memory_mb must be 0 (no limit) or in [256, 1048576] MB"),
    (HEAD, ("--workers", "1000000"), "--workers must be at most"),
    (HEAD, ("--wall-limit", "inf"), "--wall-limit must be in (0, 86400] seconds"),
    (HEAD, ("--memory-mb", "10"), "--memory-mb must be 0 (no limit) or in [256"),
])
def test_limits_and_workers_beyond_their_bounds_are_refused(tmp_path, capsys, text, options, message):
    refused(tmp_path, capsys, text, message, *options)


def test_a_memory_limit_above_the_hosts_hard_limit_is_refused(tmp_path):
    hard = 16 * 1024 ** 3
    path = tmp_path / "s.yaml"
    path.write_text(HEAD + "limits: {memory_mb: 32768}\n")
    out = tmp_path / "out"

    def lower_the_hard_limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (hard, hard))

    done = subprocess.run([sys.executable, "-m", "treehound", "eval", str(path), "--out", str(out), "--quiet",
                           "--workers", "1"], capture_output=True, text=True, timeout=300,
                          preexec_fn=lower_the_hard_limit, env={**os.environ, "MUJOCO_GL": "egl"})
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1, done.stderr[-2000:]
    assert "limits.memory_mb 32768 MB is above this host's hard address-space limit of 16384 MB" in lines[0]
    assert not out.exists()


# --------------------------------------------------------------------------- references

@pytest.mark.parametrize("text, options, message", [
    (HEAD.replace("[truth]", "[truth, nope]"), (), "detectors[1]: unknown detector 'nope'"),
    (HEAD.replace("[truth]", "[missing.onnx]"), (), "detectors[0]: detector model not found: missing.onnx"),
    (HEAD, ("--detector", "nope"), "--detector: unknown detector 'nope'"),
    (HEAD.replace("[default]", "[default, nope]"), (), "vlm_profiles[1]: unknown simulated VLM profile 'nope'"),
    (HEAD, ("--vlm-profile", "nope"), "--vlm-profile: unknown simulated VLM profile 'nope'"),
    (HEAD + "vlm_options: {miss_rat: 0.1}\n", (), "unknown simulated VLM option 'miss_rat'"),
    (HEAD + "vlm_options: {miss_rate: 2}\n", (), "SimulatedVlm miss_rate must be in [0, 1], got 2"),
    (HEAD + "vlm_options: {miss_rate: often}\n", (), "SimulatedVlm miss_rate must be a number, got 'often'"),
    (HEAD.replace("[default]", "[ideal]") + "vlm_options: {family: qwen2.5-vl}\n", (),
     "ideal simulated VLM answers in the canonical format only"),
    (HEAD + "trees: ['os:getcwd']\n", (), "trees[0]: os:getcwd is a built-in function, not a mission factory"),
    (HEAD + "trees: ['collections:OrderedDict']\n", (), "trees[0]: collections:OrderedDict is the class"),
    (HEAD + "trees: ['no.such.module:tree']\n", (), "trees[0]: no module named 'no.such.module'"),
    (HEAD + "trees: ['json:dumps']\npatterns: [null]\n", (), "trees[0]: cannot call json:dumps"),
    (HEAD + "args: {max_sped: 0.3}\n", (), "patterns/args: unknown setting 'max_sped'"),
    (HEAD + "args: {robot: 1}\n", (), "args.robot: the episode wires its robot"),
])
def test_unknown_references_are_refused_before_any_episode(tmp_path, capsys, text, options, message):
    refused(tmp_path, capsys, text, message, *options)


def test_a_tree_without_a_pattern_parameter_needs_patterns_null(tmp_path, capsys):
    (tmp_path / "mine.py").write_text(textwrap.dedent("""
        import py_trees

        def tree(robot):
            return py_trees.behaviours.Success(name="done")
    """))
    text = HEAD + f"trees: ['{tmp_path / 'mine.py'}:tree']\n"
    refused(tmp_path, capsys, text, "has no parameter 'pattern'")
    (spec,) = load_suite(_write(tmp_path, text + "patterns: [null]\n")).episodes()
    assert spec.pattern is None


def _write(tmp_path, text: str) -> str:
    path = tmp_path / "ok.yaml"
    path.write_text(text)
    return str(path)


# --------------------------------------------------------------------------- the run folder

@pytest.mark.parametrize("where", ["file", "under_file", "devnull", "results_dir"])
def test_the_run_folder_is_checked_before_work_starts(tmp_path, capsys, where):
    suite = _write(tmp_path, HEAD)
    (tmp_path / "a_file").write_text("x")
    (tmp_path / "run" / "episodes.jsonl").mkdir(parents=True)
    out = {"file": tmp_path / "a_file", "under_file": tmp_path / "a_file" / "run", "devnull": "/dev/null",
           "results_dir": tmp_path / "run"}[where]
    start = time.perf_counter()
    assert main(["eval", suite, "--out", str(out), "--quiet", "--no-plots"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("treehound: error: --out ") and time.perf_counter() - start < FAST_S


def test_python_callers_get_the_same_bounds(tmp_path):
    from treehound.evaluation.backends import run_suite
    from treehound.evaluation.suite import suite_from_dict

    suite = suite_from_dict({"name": "s", "worlds": [{"scenario": "ball_in_view"}], "detectors": ["truth"]})
    with pytest.raises(SuiteError, match="workers must be >= 1"):
        run_suite(suite, tmp_path / "o", workers=0, progress=False)
    with pytest.raises(SuiteError, match=r"wall_s must be in \(0, 86400\]"):
        run_suite(suite, tmp_path / "o", workers=1, wall_s=float("nan"), progress=False)
    with pytest.raises(SuiteError, match="vlm_profile: unknown simulated VLM profile 'nope'"):
        suite.with_overrides(vlm_profile="nope")
    assert not (tmp_path / "o").exists()

"""Running suites: resume, workers that raise, die, hang or run out of memory, and the same
trace hashes from the process pool and from a local Ray instance."""

from __future__ import annotations

import json
import textwrap

import pytest

from treehound.cli import main
from treehound.evaluation.backends import RESULTS_FILE, read_records, run_pool, run_suite
from treehound.evaluation.suite import load_suite, suite_from_dict

BAD_TREES = textwrap.dedent("""
    import os, signal, time

    def raises(robot, **_):
        raise RuntimeError("the tree broke on purpose")

    def killed(robot, **_):
        os.kill(os.getpid(), signal.SIGKILL)

    def hangs(robot, **_):
        time.sleep(600)

    def hog(robot, **_):
        return bytearray(64 * 1024 ** 3)
""")


def tiny(trees=("trees.missions:find_object",), seeds=(0, 1), patterns=("sequential",)) -> dict:
    return {"name": "tiny", "worlds": [{"scenario": "ball_in_view"}], "seeds": list(seeds), "trees": list(trees),
            "patterns": list(patterns), "detectors": ["truth"], "vlm_profiles": ["default"]}


def test_a_rerun_skips_what_is_done_and_a_torn_line_is_rerun(tmp_path):
    suite = suite_from_dict(tiny())
    assert run_suite(suite, tmp_path, workers=2, progress=False) == (2, 0)
    records = read_records(tmp_path / RESULTS_FILE)
    assert sorted(r["seed"] for r in records) == [0, 1]
    assert all(r["outcome"] == "success" and r["summary"]["trace_sha256"] for r in records)
    assert run_suite(suite, tmp_path, workers=2, progress=False) == (0, 2)
    # A run killed while writing leaves a torn last line: that episode runs again, the other is kept.
    path = tmp_path / RESULTS_FILE
    lines = path.read_text().splitlines()
    path.write_text(lines[0] + "\n" + lines[1][: len(lines[1]) // 2])
    assert run_suite(suite, tmp_path, workers=1, progress=False) == (1, 1)
    again = {r["seed"]: r for r in read_records(path)}
    assert {r["summary"]["trace_sha256"] for r in again.values()} == {r["summary"]["trace_sha256"] for r in records}
    line = json.loads(path.read_text().splitlines()[-1])
    assert {"key", "suite", "world", "seed", "pattern", "wall_s", "versions", "summary"} <= set(line)
    assert line["versions"]["python"] and line["versions"]["mujoco"]


def test_workers_that_raise_die_hang_or_run_out_of_memory_become_error_lines(tmp_path):
    trees_file = tmp_path / "bad_trees.py"
    trees_file.write_text(BAD_TREES)
    data = tiny(trees=[f"{trees_file}:{name}" for name in ("raises", "killed", "hangs", "hog")]
                + ["trees.missions:find_object"], seeds=[0], patterns=[None])
    data["limits"] = {"wall_s": 20, "memory_mb": 4096}
    suite = suite_from_dict(data)
    records: list[dict] = []
    run_pool(suite.episodes(), workers=2, wall_s=suite.wall_s, memory_mb=suite.memory_mb, on_record=records.append)
    by_tree = {r["tree"].rsplit(":", 1)[1]: r for r in records}
    assert len(records) == 5
    assert by_tree["raises"]["outcome"] == "error"
    assert "RuntimeError: the tree broke on purpose" in by_tree["raises"]["error"]
    assert "killed by SIGKILL" in by_tree["killed"]["error"]
    assert "hung" in by_tree["hangs"]["error"] and "wall limit" in by_tree["hangs"]["error"]
    assert "out of memory" in by_tree["hog"]["error"]
    assert by_tree["find_object"]["outcome"] == "success"  # the suite went on


def test_cli_writes_report_and_plots_and_exits_1_on_error_lines(tmp_path, capsys):
    trees_file = tmp_path / "bad_trees.py"
    trees_file.write_text(BAD_TREES)
    suite_file = tmp_path / "s.yaml"
    suite_file.write_text(json.dumps(tiny(trees=[f"{trees_file}:raises", "trees.missions:find_object"], seeds=[0])))
    out = tmp_path / "run"
    assert main(["eval", str(suite_file), "--out", str(out), "--workers", "2", "--quiet"]) == 1
    report = (out / "report.md").read_text()
    assert "| sequential | 2 | 100 % (1/1) |" in report and "RuntimeError" in report
    assert (out / "success.png").is_file() and (out / "time_to_goal.png").is_file()
    assert main(["eval", str(suite_file), "--out", str(out), "--compare", str(out), "--quiet"]) == 1
    assert "ran 0, skipped 2" in capsys.readouterr().out
    assert "## Compared with" in (out / "report.md").read_text()


@pytest.fixture(scope="module")
def local_ray():
    ray = pytest.importorskip("ray")
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False,
             runtime_env={"env_vars": {"MUJOCO_GL": "egl"}})
    yield ray
    ray.shutdown()


def test_pool_and_ray_give_the_same_trace_hashes_on_smoke(tmp_path, local_ray):
    # The smoke suite's worlds and patterns; the ground-truth detector and the default VLM keep it short.
    suite = load_suite("smoke").with_overrides(vlm_profile="default", detector="truth")
    run_suite(suite, tmp_path / "pool", workers=2, progress=False)
    run_suite(suite, tmp_path / "ray", workers=2, use_ray=True, ray_shutdown=False, progress=False)
    pool = {r["key"]: r for r in read_records(tmp_path / "pool" / RESULTS_FILE)}
    ray = {r["key"]: r for r in read_records(tmp_path / "ray" / RESULTS_FILE)}
    assert set(pool) == set(ray) == {spec.key for spec in suite.episodes()}
    assert {r["backend"] for r in ray.values()} == {"ray"}
    assert all(r["outcome"] != "error" for r in list(pool.values()) + list(ray.values()))
    assert {k: r["summary"]["trace_sha256"] for k, r in pool.items()} == \
        {k: r["summary"]["trace_sha256"] for k, r in ray.items()}
    assert {r["outcome"] for r in pool.values()} >= {"success", "failure"}


def test_a_ray_task_that_dies_is_an_error_line(tmp_path, local_ray):
    trees_file = tmp_path / "bad_trees.py"
    trees_file.write_text(BAD_TREES)
    suite = suite_from_dict(tiny(trees=[f"{trees_file}:killed"], seeds=[0], patterns=[None]))
    run_suite(suite, tmp_path, workers=2, use_ray=True, ray_shutdown=False, progress=False)
    (record,) = read_records(tmp_path / RESULTS_FILE)
    assert record["outcome"] == "error" and "SIGKILL" in record["error"] and record["backend"] == "ray"


def test_ctrl_c_keeps_what_is_done_and_the_same_command_resumes(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    suite_file = tmp_path / "s.yaml"
    suite_file.write_text(json.dumps(tiny(seeds=[0, 1, 2, 3])))
    out = tmp_path / "run"
    argv = [sys.executable, "-m", "treehound", "eval", str(suite_file), "--out", str(out), "--workers", "1", "--no-plots"]
    # A shell without job control starts background jobs with SIGINT ignored, and Python keeps an
    # ignored SIGINT: this test would then pass or fail by how the suite was launched. A terminal's
    # foreground job has the default handler, so the driver is started with that one.
    as_in_a_terminal = [sys.executable, "-c", "import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
                        "from treehound.cli import main; sys.exit(main())", *argv[3:]]
    proc = subprocess.Popen(as_in_a_terminal, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    deadline = time.monotonic() + 240
    while not read_records(out / RESULTS_FILE) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the whole process group
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "resume" in err
    kept = read_records(out / RESULTS_FILE)
    assert 1 <= len(kept) < 4 and all(r["outcome"] == "success" for r in kept)
    done = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and f"skipped {len(kept)} already in the file" in done.stdout
    assert sorted(r["seed"] for r in read_records(out / RESULTS_FILE)) == [0, 1, 2, 3]

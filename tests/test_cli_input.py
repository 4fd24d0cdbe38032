"""Command-line input that must be one line on stderr and exit status 2, never a traceback, with nothing lost.

Output paths are tried for real before the work (``/proc`` takes no files, even from root, whom
``os.access`` always answers yes), a write that fails afterwards is reported and leaves no half
file, ``movie`` writes exactly the file named in a format named by its extension, its rates and
frame count are bounded, ``replay --at`` is a time within the run, a cut MCAP file is refused.

Commands that could exhaust memory on code without the bounds run in a child process
limited to 2 GB of address space; write failures are made real with a file-size limit
(``RLIMIT_FSIZE``: a write past it fails with ``EFBIG``, as on a full disk).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.recorded_run import recorded_run

resource = pytest.importorskip("resource")

NO_PROC = not Path("/proc/self").is_dir()


def treehound(*args: str, address_space: int = 0, file_size: int = 0,
              timeout: float = 120) -> subprocess.CompletedProcess:
    """``python -m treehound ARGS`` in a child process, optionally under resource limits (bytes)."""
    def limit() -> None:
        if address_space:
            resource.setrlimit(resource.RLIMIT_AS, (address_space, address_space))
        if file_size:
            resource.setrlimit(resource.RLIMIT_FSIZE, (file_size, file_size))

    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    return subprocess.run([sys.executable, "-m", "treehound", *args], capture_output=True, text=True,
                          timeout=timeout, preexec_fn=limit, env=env)


def one_error_line(proc: subprocess.CompletedProcess, words: str) -> None:
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert len(lines) == 1 and lines[0].startswith("treehound: error: ") and words in lines[0], proc.stderr[-2000:]


def in_process(capsys, *args: str) -> str:
    """``treehound ARGS`` in this process; asserts exit status 2 and one line; returns it."""
    from treehound.cli import main

    assert main(list(args)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("treehound: error: "), err
    return err[0]


# --------------------------------------------------------------------------- no command

def test_no_command_is_one_line_on_stderr_and_exit_2():
    proc = treehound()
    one_error_line(proc, "no command given")
    assert proc.stdout == ""
    for command in ("run", "replay", "movie", "eval"):
        assert command in proc.stderr


# --------------------------------------------------------------------------- replay

@pytest.mark.parametrize("length", [10, 100])
def test_replay_of_a_cut_mcap_file_is_refused(tmp_path, capsys, length):
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(recorded_run().path.read_bytes()[:length])
    assert "not a readable MCAP recording" in in_process(capsys, "replay", str(cut))


@pytest.mark.parametrize("at, words", [
    ("-5", "--at must be a finite robot time >= 0"),
    ("nan", "--at must be a finite robot time >= 0"),
    ("inf", "--at must be a finite robot time >= 0"),
    ("1e308", "after the run's last tick"),
    ("60", "after the run's last tick"),
])
def test_replay_at_outside_the_run_is_refused(capsys, at, words):
    assert words in in_process(capsys, "replay", str(recorded_run().path), f"--at={at}")


# --------------------------------------------------------------------------- movie

def test_movie_to_a_device_is_refused_and_writes_nothing_beside_it():
    full = Path("/dev/full")
    if not full.exists() or Path("/dev/full.gif").exists():
        pytest.skip("needs /dev/full and no /dev/full.gif")
    try:
        one_error_line(treehound("movie", str(recorded_run().path), "-o", str(full), "--speed", "30", "--fps", "2"),
                       "not a regular file")
    finally:
        left = Path("/dev/full.gif").exists()
        Path("/dev/full.gif").unlink(missing_ok=True)
    assert not left


@pytest.mark.parametrize("name, words", [("movie.txt", "unsupported format '.txt'"),
                                         ("movie", "no file extension")])
def test_movie_with_another_extension_is_refused_and_nothing_written(tmp_path, capsys, name, words):
    line = in_process(capsys, "movie", str(recorded_run().path), "-o", str(tmp_path / name), "--speed", "30")
    assert words in line and "use .mp4 or .gif" in line
    assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif(NO_PROC, reason="needs /proc")
@pytest.mark.parametrize("name", ["x.mp4", "x.gif"])
def test_movie_in_a_folder_that_takes_no_files_is_refused(capsys, name):
    assert "cannot create files in /proc" in in_process(capsys, "movie", str(recorded_run().path),
                                                        "-o", f"/proc/{name}", "--speed", "30")


@pytest.mark.parametrize("options, words", [
    (["--fps", "1e9"], "--fps must be in [1, 60]"),
    (["--fps", "nan"], "--fps must be in [1, 60]"),
    (["--speed", "1e-9"], "--speed must be in [0.01, 10000]"),
    (["--speed", "0.01", "--fps", "60"], "a .mp4 holds at most 20000"),
    (["--speed", "0.05", "-o", "{tmp}/slow.gif"], "a .gif holds at most 600"),
])
def test_movie_rates_and_frame_counts_are_bounded(tmp_path, options, words):
    options = [o.replace("{tmp}", str(tmp_path)) for o in options]
    if "-o" not in options:
        options += ["-o", str(tmp_path / "run.mp4")]
    proc = treehound("movie", str(recorded_run().path), *options, address_space=2 << 30, timeout=60)
    one_error_line(proc, words)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name", ["run.mp4", "run.gif"])
def test_movie_that_cannot_be_written_whole_fails_and_leaves_no_file(tmp_path, name):
    proc = treehound("movie", str(recorded_run().path), "-o", str(tmp_path / name), file_size=64 << 10)
    one_error_line(proc, "writing failed")
    assert list(tmp_path.iterdir()) == []  # neither the movie nor its temporary file


# --------------------------------------------------------------------------- run --save

@pytest.mark.skipif(NO_PROC, reason="needs /proc")
def test_run_save_where_no_file_can_be_made_is_refused_before_the_mission():
    proc = treehound("run", "--scenario", "ball_in_view", "--detector", "truth", "--quiet", "--json",
                     "--save", "/proc/treehound-pictures")
    one_error_line(proc, "--save /proc/treehound-pictures: cannot create files in /proc")
    assert proc.stdout == ""  # no mission ran


def test_run_save_that_fails_after_the_mission_keeps_the_summary(tmp_path):
    proc = treehound("run", "--scenario", "ball_in_view", "--detector", "truth", "--quiet", "--json",
                     "--save", str(tmp_path / "pictures"), file_size=4 << 10)
    assert proc.returncode == 0, proc.stderr[-2000:]
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary["outcome"] == "success" and summary["pictures"] == []
    assert "File too large" in summary["pictures_error"]
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("treehound: warning: --save") and "pictures not written" in lines[0]
    assert list((tmp_path / "pictures").iterdir()) == []  # no half-written picture


# --------------------------------------------------------------------------- make-dataset

def test_make_dataset_under_a_file_is_refused(tmp_path, capsys):
    (tmp_path / "a_file").write_text("")
    line = in_process(capsys, "make-dataset", str(tmp_path / "a_file" / "ds"), "--train", "1", "--val", "0",
                      "--test", "0")
    assert "is a file, not a directory" in line


@pytest.mark.skipif(NO_PROC, reason="needs /proc")
def test_make_dataset_where_no_file_can_be_made_is_refused(capsys):
    line = in_process(capsys, "make-dataset", "/proc/treehound-dataset", "--train", "1", "--val", "0", "--test", "0")
    assert "cannot create files in /proc" in line


def test_make_dataset_that_cannot_write_an_image_says_which(tmp_path):
    proc = treehound("make-dataset", str(tmp_path / "ds"), "--train", "1", "--val", "0", "--test", "0",
                     file_size=4 << 10)
    one_error_line(proc, "writing failed")
    assert "0.png: File too large" in proc.stderr
    assert not (tmp_path / "ds" / "images" / "train" / "0.png").exists()

"""The wheel holds every package and every data file the code loads at run time.

Why: an editable install reads the checkout, so a package missing from the wheel (as
``trees.patterns`` once was) or a world file left out stays invisible to every other test.
This builds the wheel from a copy of the sources (a stale ``build/`` in the checkout cannot
leak into it) and compares its contents with the source tree. CI also installs that wheel
into a fresh venv outside the checkout and runs a mission from it.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
ROOMS = ("treehound", "sim", "ros2", "trees", "behaviours", "robot_api", "perception")
#: Data the code opens by path at run time: worlds, suites, detector models and their reports.
DATA_SUFFIXES = (".yaml", ".onnx", ".json")
_SKIP = shutil.ignore_patterns(".git", ".venv", "build", "dist", "*.egg-info", "__pycache__", "*.pyc", "tests",
                               "bench", "docs", "runs", "datasets", "train_runs", "eval-*", ".hypothesis",
                               ".pytest_cache", "*.pt")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    src = tmp_path_factory.mktemp("src") / "treehound"
    shutil.copytree(ROOT, src, ignore=_SKIP)
    out = tmp_path_factory.mktemp("wheel")
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                           "-w", str(out), str(src)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    built, = out.glob("treehound-*.whl")
    return built


@pytest.fixture(scope="module")
def wheel_names(wheel) -> set[str]:
    with zipfile.ZipFile(wheel) as archive:
        return set(archive.namelist())


def _source_files() -> list[Path]:
    return [p for room in ROOMS if (ROOT / room).is_dir() for p in (ROOT / room).rglob("*")
            if p.is_file() and "__pycache__" not in p.parts]


def test_every_module_of_every_room_is_in_the_wheel(wheel_names):
    modules = [p.relative_to(ROOT).as_posix() for p in _source_files() if p.suffix == ".py"]
    assert len(modules) > 100
    missing = sorted(m for m in modules if m not in wheel_names)
    assert not missing, f"left out of the wheel: {missing}"


def test_every_world_suite_and_model_is_in_the_wheel(wheel_names):
    data = [p.relative_to(ROOT).as_posix() for p in _source_files() if p.suffix in DATA_SUFFIXES]
    assert any(d.endswith(".onnx") for d in data) and any("worlds/" in d for d in data)
    missing = sorted(d for d in data if d not in wheel_names)
    assert not missing, f"left out of the wheel: {missing}"


def test_the_wheel_has_the_command_and_no_tests(wheel, wheel_names):
    with zipfile.ZipFile(wheel) as archive:
        entry = archive.read(next(n for n in wheel_names if n.endswith("entry_points.txt"))).decode()
    command = next(line for line in entry.splitlines() if line.startswith("treehound"))
    module = command.split("=", 1)[1].strip().split(":")[0]
    assert module.replace(".", "/") + ".py" in wheel_names
    assert not any(n.startswith(("tests/", "bench/")) for n in wheel_names)

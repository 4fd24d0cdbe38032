"""Shared fixtures: headless rendering, a clean blackboard for every test, and the held-out
detections of the shipped detector in both precisions (rendered once per session).

The suite runs under pytest-xdist with ``--dist loadscope`` (see pyproject.toml): each module
goes whole to one worker, so a session fixture used by one module is still built once."""

from __future__ import annotations

import os
import tempfile

os.environ.setdefault("MUJOCO_GL", "egl")
# yolo-auto measures the detector's backends once per machine and caches the choice: the tests
# (and the commands they start, which inherit this) share one cache of their own, not the user's.
os.environ.setdefault("TREEHOUND_CACHE_DIR", os.path.join(tempfile.gettempdir(), f"treehound-tests-{os.getuid()}"))

import py_trees  # noqa: E402
import pytest  # noqa: E402


#: A worker's peak memory is about 0.7 GB (torch and the sentence model, MuJoCo, onnxruntime);
#: this leaves room for the episodes' child processes.
WORKER_MEMORY_BYTES = 2 * 1024 ** 3


@pytest.hookimpl(hookwrapper=True)
def pytest_xdist_auto_num_workers(config):
    """``-n auto``: xdist's count of cores, but no more workers than memory holds.

    Each worker loads torch, so a many-core host with little memory per core would swap.
    """
    outcome = yield
    try:  # MemAvailable counts the page cache the kernel would give back; MemFree does not
        with open("/proc/meminfo") as meminfo:
            available_kb = next(int(line.split()[1]) for line in meminfo if line.startswith("MemAvailable:"))
    except (OSError, ValueError, StopIteration):
        return
    outcome.force_result(max(1, min(outcome.get_result(), available_kb * 1024 // WORKER_MEMORY_BYTES)))


@pytest.fixture(scope="session")
def detector_choice_made():
    """yolo-auto's choice for this machine, measured if the tests' cache has none: a run that
    fails on bad input says one line, not the note that a first measurement prints before it."""
    from sim.detector_choice import resolve_auto

    return resolve_auto()


@pytest.fixture(autouse=True)
def clean_blackboard():
    py_trees.blackboard.Blackboard.storage.clear()
    yield
    py_trees.blackboard.Blackboard.storage.clear()


#: Held-out seeds, disjoint from every dataset split. 1000 frames (747 balls): a small sample
#: flatters or punishes a model by chance (for the fp32 model the first 200 frames give ball
#: recall 0.902, the next 800 give 0.946).
HELD_OUT_SEEDS = range(900_000, 901_000)


@pytest.fixture(scope="session")
def held_out_detections():
    """``{"fp32": per-frame detections, "int8": ..., "truths": per-frame (label, box)}`` on the held-out frames.

    Each frame is rendered once and both models see it: the two precisions are compared on the
    very same pixels, and the suite pays for one rendering of 1000 frames, not two. The mAP
    protocol: a very low threshold and per-class NMS, so AP sees the whole ranking.
    """
    from perception.yolo import DEFAULT_MODEL, INT8_MODEL, YoloOnnxDetector
    from sim.dataset import CLASS_NAMES, render_labelled

    detectors = {"fp32": YoloOnnxDetector(DEFAULT_MODEL, conf_threshold=0.001, agnostic_nms=False),
                 "int8": YoloOnnxDetector(INT8_MODEL, conf_threshold=0.001, agnostic_nms=False)}
    result: dict = {name: [] for name in detectors}
    result["truths"] = []
    for seed in HELD_OUT_SEEDS:
        frame = render_labelled(seed)
        for name, detector in detectors.items():
            result[name].append(detector.detect(frame.rgb))
        result["truths"].append([(CLASS_NAMES[c], box) for c, box in frame.boxes])
    return result

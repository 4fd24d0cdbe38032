"""``treehound movie``: a recorded run becomes a video OpenCV decodes to the expected frames and size."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from tests.recorded_run import cli, recorded_run
from treehound.recording import topics
from treehound.recording.movie import CAMERA_SCALE, PANEL_WIDTH, frame_times, running_branch, write_movie
from treehound.recording.reader import Recording


@pytest.fixture(scope="module")
def recording():
    return Recording.open(recorded_run().path)


def _decode(path) -> tuple[int, tuple[int, int]]:
    capture = cv2.VideoCapture(str(path))
    count, size = 0, None
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        count += 1
        size = (frame.shape[1], frame.shape[0])
    capture.release()
    return count, size


def test_frame_times_cover_the_run_at_the_speed():
    assert frame_times(0.1, 15.0, speed=4.0, fps=10.0)[:3] == pytest.approx([0.1, 0.5, 0.9])
    assert len(frame_times(0.1, 15.0, speed=4.0, fps=10.0)) == 38  # 14.9 s / 0.4 s, plus the first
    assert frame_times(2.0, 2.0, speed=4.0, fps=10.0) == [2.0]
    with pytest.raises(ValueError, match="speed must be > 0"):
        frame_times(0.0, 1.0, speed=0.0, fps=10.0)


def test_running_branch_follows_running_children():
    shape = {"name": "root", "children": [
        {"name": "a", "children": []},
        {"name": "b", "children": [{"name": "b1", "children": []}, {"name": "b2", "children": []}]}]}
    # iterate() order is post-order: a, b1, b2, b, root
    assert running_branch(shape, "SSRRR") == ["root", "b", "b2"]
    assert running_branch(shape, "S---S") == ["root"]


def test_movie_decodes_to_the_expected_frames_and_size(recording, tmp_path):
    out = tmp_path / "run.mp4"
    status, text = cli(["movie", str(recording.path), "-o", str(out)])
    assert status == 0 and "wrote" in text
    ticks = recording.topic(topics.TREE)
    expected = len(frame_times(ticks[0].t, ticks[-1].t, speed=4.0, fps=10.0))
    camera = cv2.imdecode(np.frombuffer(recording.topic(topics.CAMERA)[0].data.data, np.uint8),
                          cv2.IMREAD_COLOR)
    width = camera.shape[1] * CAMERA_SCALE + PANEL_WIDTH
    height = max(camera.shape[0] * CAMERA_SCALE, PANEL_WIDTH + 120)
    assert _decode(out) == (expected, (width, height))


def test_gif_when_asked_for(recording, tmp_path):
    pil = pytest.importorskip("PIL.Image")
    report = write_movie(recording, tmp_path / "run.gif", speed=30.0, fps=2.0)
    with pil.open(report["path"]) as gif:
        assert gif.n_frames == report["frames"] == len(frame_times(0.1, recording.topic(topics.TREE)[-1].t, 30.0, 2.0))
        assert gif.size == (report["width"], report["height"])

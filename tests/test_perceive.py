"""``treehound perceive``: the mission's perception over a ROS 2 bag the simulator wrote.

Why: the command must find the target a live run finds, score the detector against the bag's
truth as its held-out figures predict, write a Foxglove MCAP, and refuse bad input in one line.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

pytest.importorskip("rosbags")

from tests.sim_bag import typestore, write_sim_bag  # noqa: E402
from treehound.cli import main  # noqa: E402

#: docs/detector.md: on the held-out frames, with the missions' settings, ball recall 0.932 at precision 0.941.
HELD_OUT_RECALL, HELD_OUT_PRECISION = 0.932, 0.941


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    root = tmp_path_factory.mktemp("perceive")
    bag = root / "ball_in_view"
    made = write_sim_bag(bag, seconds=12.0, wz=0.5)
    out = root / "out"
    assert main([ "perceive", str(bag), "--query", "red ball", "--out", str(out), "--frames"]) == 0
    return {"root": root, "bag": bag, "out": out, "made": made,
            "summary": json.loads((out / "summary.json").read_text())}


def test_finds_a_sports_ball_track_that_is_a_true_object(run):
    s = run["summary"]
    assert s["frames"] == {"in_bag": run["made"]["frames"], "detected": run["made"]["frames"]}
    assert s["target"]["label"] == "sports ball" and s["target"]["hits"] >= 3
    assert all(t["label"] == "sports ball" for t in s["tracks"])
    assert s["target_scores"]["true_object"] is True
    assert s["detections_per_class"]["sports ball"] > 0
    assert s["latency_ms"]["detector"]["n"] == s["frames"]["detected"]


def test_detector_scores_against_the_bags_truth(run):
    scores = run["summary"]["detector_scores"]
    ball = scores["per_class"]["sports ball"]
    assert scores["frames"] >= 100 and ball["ground_truth"] >= 15
    # ball_in_view's ball is near and whole, easier than the held-out worlds' (far balls under
    # 16 px among them): the figures must be at least what the held-out set predicts, less 0.05.
    assert ball["recall"] >= HELD_OUT_RECALL - 0.05
    assert ball["precision"] >= HELD_OUT_PRECISION - 0.05
    assert scores["overall"]["precision"] >= 0.9 and scores["overall"]["recall"] >= 0.9


def test_mcap_has_camera_and_annotations(run):
    from mcap.reader import make_reader

    with open(run["out"] / "perceive.mcap", "rb") as f:
        reader = make_reader(f)
        counts: dict[str, int] = {}
        for _, channel, _ in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    assert run["summary"]["recording_error"] is None
    assert counts["/camera/image"] == run["made"]["frames"]
    assert counts["/camera/annotations"] == run["made"]["frames"]
    assert counts["/tree"] >= run["made"]["frames"] and counts["/summary"] == 1
    assert len(list((run["out"] / "frames").glob("*.png"))) == run["made"]["frames"]


def test_sqlite_bag_and_user_labels(run, tmp_path):
    bag = tmp_path / "sqlite"
    write_sim_bag(bag, seconds=1.0, storage="sqlite3", depth=False, truth=False)
    from ros2.bag import open_bag

    frames = open_bag(bag).frames
    labels = tmp_path / "labels.jsonl"
    labels.write_text("\n".join(json.dumps({"stamp": f.stamp, "boxes": []}) for f in frames) + "\n")
    out = tmp_path / "out"
    assert main(["perceive", str(bag), "--query", "ball", "--labels", str(labels), "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["truth_source"] == "labels" and s["depth"].startswith("none")
    assert s["detector_scores"]["frames"] == len(frames) and s["detector_scores"]["overall"]["ground_truth"] == 0


def _no_camera_bag(path: Path) -> Path:
    from rosbags.rosbag2 import StoragePlugin, Writer

    from perception.types import Pose2D, Twist
    from ros2 import convert

    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=typestore())
        writer.write(conn, 1, convert.odometry_message(Pose2D(0, 0, 0), Twist(), 0.0).serialize())
    return path


@pytest.fixture(scope="module")
def bad(run):
    root = run["root"]
    two = root / "two"
    write_sim_bag(two, seconds=0.3, extra_camera=True, truth=False)
    corrupt = root / "corrupt"
    shutil.copytree(run["bag"], corrupt)
    data = next(corrupt.glob("*.mcap"))
    raw = data.read_bytes()
    data.write_bytes(raw[:200] + b"\x00" * 64 + raw[len(raw) // 2:])
    (root / "text.mcap").write_text("not a bag\n")
    (root / "afile").write_text("x")
    (root / "bad.jsonl").write_text('{"stamp": 1.0, "boxes": []}\n{"stamp": 2.0, "boxes": [{"label": "x"}]}\n')
    return {"two": two, "corrupt": corrupt, "nocam": _no_camera_bag(root / "nocam"), "root": root}


@pytest.mark.parametrize("case, words", [
    ("missing", "no such bag"), ("text", "not a readable ROS 2 bag"), ("corrupt", "not a readable ROS 2 bag"),
    ("nocam", "no camera topic"), ("unknown", "image topics: /camera/image_raw/compressed"),
    ("two", "several camera topics"), ("labels", "line 2"), ("out_file", "is a file"),
])
def test_bad_input_is_one_line_and_exit_2(run, bad, case, words, capsys):
    root = bad["root"]
    bag, extra = str(run["bag"]), []
    out = str(root / f"out_{case}")
    if case == "missing":
        bag = str(root / "nowhere")
    elif case == "text":
        bag = str(root / "text.mcap")
    elif case in ("corrupt", "nocam", "two"):
        bag = str(bad[case])
    elif case == "unknown":
        extra = ["--camera-topic", "/front/image"]
    elif case == "labels":
        extra = ["--labels", str(root / "bad.jsonl")]
    elif case == "out_file":
        out = str(root / "afile")
    capsys.readouterr()
    assert main(["perceive", bag, "--query", "red ball", "--out", out, *extra]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("treehound: error: ") and words in err, err
    assert not Path(out).is_dir() or case == "out_file"


def test_perceive_over_a_runs_bag_finds_the_track_that_run_followed(tmp_path):
    """``run --bag`` then ``perceive`` over that bag: the same detector on the same frames ends on
    the same object, in the same place in the image."""
    from behaviours import keys
    from perception.types import iou

    bag = tmp_path / "run.mcap"
    assert main(["run", "--scenario", "ball_behind_robot", "--quiet", "--bag", str(bag)]) == 0
    followed = keys.peek(keys.TARGET_TRACK)  # what the run's tree settled on, still on its blackboard
    assert followed is not None
    out = tmp_path / "out"
    assert main(["perceive", str(bag), "--query", "sports ball", "--out", str(out)]) == 0
    target = json.loads((out / "summary.json").read_text())["target"]
    assert target["label"] == followed.label == "sports ball"
    box = followed.box
    assert iou(type(box)(*target["box"]), box) >= 0.5, (target, box)
    assert abs(target["last_seen"] - followed.last_seen) <= 0.5


def test_perceive_reads_a_treehound_recording_as_a_bag(tmp_path):
    """A run recorded with ``--record`` plays like a bag: its JPEG frames with their stamps and its
    calibration; no depth, so the monocular path."""
    from behaviours import keys

    recording = tmp_path / "run.mcap"
    assert main(["run", "--scenario", "ball_behind_robot", "--quiet", "--record", str(recording)]) == 0
    followed = keys.peek(keys.TARGET_TRACK)
    out = tmp_path / "out"
    assert main(["perceive", str(recording), "--query", "sports ball", "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["camera_topic"] == "/camera/image" and s["camera_info"] == "bag"
    assert s["depth"].startswith("none") and s["frames"]["in_bag"] >= 100
    assert s["target"]["label"] == followed.label == "sports ball"

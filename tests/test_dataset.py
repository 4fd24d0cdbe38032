"""The dataset generator: labels match the segmentation render, files follow Ultralytics' format."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from perception.geometry import camera_to_pixel, world_to_camera
from sim.dataset import (CLASS_NAMES, FAR_BALL_SIDE_PX, SPLIT_SEEDS, far_ball_frames, holds_far_ball, random_world,
                         render_labelled, write_dataset)
from sim.robot import SimRobot
from sim.scene import build_mjcf
from sim.truth_detector import object_geoms


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_labels_are_tight_boxes_of_the_segmentation(seed):
    scenario, body, lighting, floor, wall = random_world(seed)
    mjcf = build_mjcf(scenario, body=body, lighting=lighting, floor_rgb=floor, wall_rgb=wall)
    frame = render_labelled(seed)
    with SimRobot(scenario, body=body, mjcf=mjcf, depth_noise=0.0) as robot:
        observation = robot.observe()
        seg = robot.segmentation(observation)
        geoms = object_geoms(robot.geom_names)
        assert np.array_equal(observation.rgb, frame.rgb), "the generator must be deterministic per seed"
        for (cls, box), name in zip(frame.boxes, frame.object_ids):
            mask = np.isin(seg, [g for g, n in geoms.items() if n == name])
            rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
            # Tight: every pixel of the object is inside the box, and the box touches them.
            assert (box.x1, box.y1, box.x2, box.y2) == (cols[0], rows[0], cols[-1] + 1, rows[-1] + 1)
            assert CLASS_NAMES[cls] == scenario.object(name).cls
        # Objects left out are the ones with only a few visible pixels.
        labelled = set(frame.object_ids)
        for obj in scenario.objects:
            if obj.name in labelled:
                continue
            mask = np.isin(seg, [g for g, n in geoms.items() if n == obj.name])
            visible = int(mask.sum())
            if visible == 0:
                continue
            rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
            side = min(rows[-1] + 1 - rows[0], cols[-1] + 1 - cols[0])
            assert visible < 25 or side < 5, f"{obj.name} has {visible} visible pixels, side {side}, but no label"


def test_label_boxes_contain_the_projected_object_centre():
    hits = 0
    for seed in range(10, 20):
        scenario, body, lighting, floor, wall = random_world(seed)
        frame = render_labelled(seed)
        mjcf = build_mjcf(scenario, body=body, lighting=lighting, floor_rgb=floor, wall_rgb=wall)
        with SimRobot(scenario, body=body, mjcf=mjcf, depth_noise=0.0) as robot:
            observation = robot.observe()
            for (cls, box), name in zip(frame.boxes, frame.object_ids):
                if box.x1 <= 0 or box.x2 >= 320 or CLASS_NAMES[cls] != "sports ball":
                    continue  # a sphere cut by the border may have its centre outside the image
                uv = camera_to_pixel(world_to_camera(robot.object_position(name), observation.camera_pose),
                                     observation.intrinsics)
                assert uv is not None and box.x1 - 1 <= uv[0] <= box.x2 + 1 and box.y1 - 1 <= uv[1] <= box.y2 + 1
                hits += 1
    assert hits > 0


def test_write_dataset_layout(tmp_path):
    data_yaml = write_dataset(tmp_path / "ds", train=3, val=1, test=1)
    data = yaml.safe_load(data_yaml.read_text())
    assert data["names"] == dict(enumerate(CLASS_NAMES))
    for split, count in (("train", 3), ("val", 1), ("test", 1)):
        images = sorted((tmp_path / "ds" / "images" / split).glob("*.png"))
        labels = sorted((tmp_path / "ds" / "labels" / split).glob("*.txt"))
        assert len(images) == len(labels) == count
        assert int(images[0].stem) == SPLIT_SEEDS[split]
        for label in labels:
            for line in label.read_text().splitlines():
                cls, cx, cy, w, h = line.split()
                assert 0 <= int(cls) < len(CLASS_NAMES)
                assert all(0.0 <= float(v) <= 1.0 for v in (cx, cy, w, h))
    # The label file of the first training image says what render_labelled says.
    frame = render_labelled(SPLIT_SEEDS["train"])
    lines = (tmp_path / "ds" / "labels" / "train" / f"{SPLIT_SEEDS['train']}.txt").read_text().splitlines()
    assert len(lines) == len(frame.boxes)


def test_far_ball_frames_are_the_first_seeds_holding_a_small_ball():
    frames = list(far_ball_frames(SPLIT_SEEDS["train"], 2))
    seeds = [f.seed for f in frames]
    assert seeds == sorted(seeds) and len(set(seeds)) == 2
    ball = CLASS_NAMES.index("sports ball")
    for frame in frames:
        assert any(c == ball and min(b.width, b.height) < FAR_BALL_SIDE_PX for c, b in frame.boxes)
    # Every seed skipped before the second one holds no far ball.
    for seed in range(SPLIT_SEEDS["train"], seeds[1]):
        assert holds_far_ball(render_labelled(seed)) == (seed in seeds)


def test_write_dataset_adds_far_ball_frames_after_the_training_seeds(tmp_path):
    write_dataset(tmp_path / "ds", train=2, val=0, test=0, far_balls=1)
    seeds = sorted(int(p.stem) for p in (tmp_path / "ds" / "images" / "train").glob("*.png"))
    assert seeds[:2] == [SPLIT_SEEDS["train"], SPLIT_SEEDS["train"] + 1]
    assert len(seeds) == 3
    assert seeds[2] == next(far_ball_frames(SPLIT_SEEDS["train"] + 2, 1)).seed
    with pytest.raises(ValueError):
        write_dataset(tmp_path / "bad", train=1, val=0, test=0, far_balls=-1)

"""Objects no detector knows: a red fire extinguisher and an orange traffic cone (SIMULATION).

Why: the seed lab's last checkpoint is walking to an object that is not a COCO class,
commanded in words. These tests show the kinds are built and seen (pixels of their own in the
segmentation), that neither the ground-truth detector nor the dataset labeller ever reports
them, that the simulated VLM names them with the colour it measures from the pixels, and that
a sentence to one goes through ``find_object`` to the VLM-only pattern and succeeds, while
``follow_object`` refuses it and a sentence naming an absent one ends stopped.
"""

from __future__ import annotations

import numpy as np
import pytest

from sim.robot import SimRobot
from sim.scenarios import OBJECT_CLASSES, UNKNOWN_KINDS, ScenarioError, scenario_definition, \
    scenario_from_dict
from sim.sim_vlm import SimulatedVlm, describe_terms
from sim.truth_detector import GroundTruthDetector
from treehound.ask import ask_episode

SCENARIO = "extinguisher_in_room"


def facing(target: str, distance: float = 2.0):
    """extinguisher_in_room with the robot ``distance`` m in front of ``target``, facing it."""
    data = scenario_definition(SCENARIO)
    obj = next(o for o in data["objects"] if o["name"] == target)
    data = {**data, "robot": {"x": obj["x"] - distance, "y": obj["y"], "yaw_deg": 0.0}}
    return scenario_from_dict(data)


def test_the_kinds_carry_no_detector_class():
    assert set(UNKNOWN_KINDS) == {"fire extinguisher", "traffic cone"}
    assert not set(UNKNOWN_KINDS) & set(OBJECT_CLASSES)
    with pytest.raises(ScenarioError, match="unknown class"):
        scenario_from_dict({"name": "x", "objects": [{"name": "a", "class": "fire hydrant", "x": 1, "y": 1}]})


@pytest.mark.parametrize("target", ["extinguisher", "cone"])
def test_built_from_primitives_seen_by_the_camera_and_never_detected(target):
    with SimRobot(facing(target), seed=0) as robot:
        parts = [n for n in robot.geom_names if n.startswith(f"obj:{target}:")]
        assert len(parts) >= 4  # body and its details (valve, handle, hose / foot, tiers, band)
        observation = robot.observe()
        seg = robot.segmentation(observation)
        ids = [i for i, n in enumerate(robot.geom_names) if n.startswith(f"obj:{target}:")]
        assert np.isin(seg, ids).sum() > 500  # in plain view
        truth = GroundTruthDetector(robot, seed=0, miss_rate=0.0)
        assert not set(UNKNOWN_KINDS) & set(truth.class_names)
        assert all(d.object_id not in ("extinguisher", "cone") for d in truth.detect_observation(observation))


def test_the_dataset_labeller_never_labels_them(monkeypatch):
    import sim.dataset as dataset

    scenario = facing("extinguisher")
    body, lighting, floor, wall = dataset.random_world(0)[1:]
    monkeypatch.setattr(dataset, "random_world", lambda seed: (scenario, body, lighting, floor, wall))
    frame = dataset.render_labelled(0)
    assert "extinguisher" not in frame.object_ids and "cone" not in frame.object_ids
    assert all(0 <= cls < len(dataset.CLASS_NAMES) for cls, _ in frame.boxes)


@pytest.mark.parametrize("words, kind", [("the red fire extinguisher", "fire extinguisher"),
                                         ("an extinguisher", "fire extinguisher"),
                                         ("the orange traffic cone", "traffic cone"), ("a cone", "traffic cone")])
def test_the_simulated_vlm_understands_their_names(words, kind):
    assert describe_terms(words)[1] == kind


@pytest.mark.parametrize("target, right, wrong", [("extinguisher", "red fire extinguisher", "blue fire extinguisher"),
                                                  ("cone", "orange traffic cone", "green traffic cone")])
def test_the_simulated_vlm_locates_them_by_the_colour_it_measures(target, right, wrong):
    import json

    with SimRobot(facing(target), seed=0) as robot:
        vlm = SimulatedVlm(robot, seed=0, profile="ideal", miss_rate=0.0, wrong_rate=0.0, hallucination_rate=0.0,
                           malformed_rate=0.0)
        observation = robot.observe()
        seen = vlm._visible(observation.rgb, None)
        assert seen[target][2] == right.split()[0]  # measured from the pixels
        for words, found in ((right, True), (wrong, False)):
            answer = json.loads(vlm._answer_locate(words, observation.rgb, np.zeros(8)))
            assert answer["found"] == found, (words, answer)


def test_a_sentence_to_a_fire_extinguisher_reaches_it_through_the_vlm_only_pattern():
    first = ask_episode("go to the red fire extinguisher", SCENARIO, seed=1)
    summary = first.summary
    assert summary["verdict"]["accepted"] and summary["command"] == "find_object"
    assert summary["tool_call"]["arguments"] == {"description": "red fire extinguisher"}
    assert summary["pattern"] == "vlm_only"  # the words name no detector class
    assert summary["outcome"] == "success" and summary["stopped"]
    assert summary["detector_calls"] == 0 and summary["vlm_calls"] > 0
    again = ask_episode("go to the red fire extinguisher", SCENARIO, seed=1)
    assert again.result.trace == first.result.trace  # deterministic per seed


def test_a_sentence_to_the_traffic_cone_succeeds_too():
    world = scenario_from_dict({**scenario_definition(SCENARIO), "name": "cone_goal", "goal": "cone",
                                "query": "orange traffic cone"})
    summary = ask_episode("find the orange traffic cone", world, seed=0, detector="truth").summary
    assert summary["pattern"] == "vlm_only" and summary["outcome"] == "success"


def test_following_a_fire_extinguisher_is_refused_and_nothing_moves():
    summary = ask_episode("follow the fire extinguisher", SCENARIO, seed=0).summary
    assert summary["command"] == "stop" and not summary["verdict"]["accepted"]
    assert summary["motion"]["max_displacement_m"] < 0.01 and summary["stopped"]


def test_a_sentence_naming_an_absent_extinguisher_ends_stopped_without_success():
    data = scenario_definition(SCENARIO)
    world = scenario_from_dict({**data, "name": "no_extinguisher", "goal": None, "time_limit_s": 60.0,
                                "objects": [o for o in data["objects"] if o["name"] != "extinguisher"]})
    summary = ask_episode("go to the red fire extinguisher", world, seed=0).summary
    assert summary["pattern"] == "vlm_only"
    assert summary["outcome"] in ("failure", "timeout") and summary["stopped"]

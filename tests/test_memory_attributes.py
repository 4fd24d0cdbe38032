"""Memory recall respects attributes: kind, colour and size must agree before similarity counts.

With only "red ball" remembered, the sentence model puts "blue ball" at 0.76, "purple ball"
at 0.73 and "green cup" at 0.45 (its threshold is 0.4), and a mission for the blue ball
drove to the red one first. Asserted here: the description rule itself, recall with both
embedders (the packaged sentence model and the lexical fallback), the Recall leaf, and a
memory-first mission in the simulated world, read from its trace.
"""

from __future__ import annotations

import math

import pytest

from behaviours import keys
from behaviours.recall import Recall
from perception.memory import SpatialMemory, attribute_conflict
from perception.text_similarity import LexicalEmbedder, SentenceEmbedder, sentence_model_available
from perception.vocabulary import described_attributes

EMBEDDERS = ["lexical", pytest.param("sentence", marks=pytest.mark.skipif(
    not sentence_model_available(), reason="the optional sentence model (treehound[memory]) is not installed"))]
_MODELS: dict = {}


def _embedder(name: str):
    if name not in _MODELS:
        _MODELS[name] = LexicalEmbedder() if name == "lexical" else SentenceEmbedder()
    return _MODELS[name]


@pytest.fixture(params=EMBEDDERS)
def red_ball_only(request, tmp_path):
    """A memory holding one verified sighting: "red ball"."""
    with SpatialMemory(tmp_path / "memory.db", embedder=_embedder(request.param)) as memory:
        memory.remember("sports ball", "red ball", (2.4, -2.2, 0.15), 10.0, "vlm_verified", 0.9)
        yield memory


# --------------------------------------------------------------------------- the rule


def test_a_description_is_read_as_its_heads_kind_colours_and_sizes():
    red = described_attributes("the small red balls")
    assert (red.kind, red.colours, red.sizes) == ("sports ball", {"red"}, {"small"})
    assert described_attributes("crimson sphere").kind == "sports ball"
    assert described_attributes("crimson sphere").colours == {"red"}
    assert described_attributes("coffee mug").kind == "cup"
    assert described_attributes("red fire extinguisher").kind == "fire extinguisher"
    shirt = described_attributes("the person in the blue shirt")
    assert (shirt.kind, shirt.colours, shirt.other_colours) == ("person", frozenset(), {"blue"})
    # "orange" ends a head as the fruit, and is a colour before a noun.
    assert described_attributes("an orange").kind == "orange"
    assert (described_attributes("orange traffic cone").kind, described_attributes("orange ball").colours) == \
        ("traffic cone", {"orange"})


@pytest.mark.parametrize("record, query, why", [
    ("red ball", "blue ball", "colour: blue asked, red remembered"),
    ("red ball", "purple ball", "colour: purple asked, red remembered"),
    ("red ball", "green cup", "kind: cup asked, sports ball remembered"),
    ("red ball", "red cup", "kind: cup asked, sports ball remembered"),
    ("small red ball", "large red ball", "size: large asked, small remembered"),
    ("red ball", "red and white ball", "colour: red, white asked, red remembered"),
    ("person in the blue shirt", "person in the red shirt", "colour: red asked, blue remembered"),
])
def test_attributes_both_name_must_agree(record, query, why):
    assert attribute_conflict(record, query) == why


@pytest.mark.parametrize("record, query", [
    ("red ball", "the red ball"), ("red ball", "red sports ball"), ("red sports ball", "red ball"),
    ("the red ball", "red ball"), ("red ball", "crimson sphere"), ("red ball", "the red football"),
    ("red ball", "ball"),            # the query names no colour: the kind is enough
    ("ball", "blue ball"),           # the record names none: the memory does not know its colour
    ("red and white ball", "red ball"), ("red ball", "small red ball"), ("white cup", "coffee mug"),
    ("brown suitcase", "travel bag"), ("red thing", "red ball"),
])
def test_agreeing_attributes_and_attributes_only_one_side_names_do_not_refuse(record, query):
    assert attribute_conflict(record, query) == ""


# --------------------------------------------------------------------------- recall, both embedders


@pytest.mark.parametrize("query", ["blue ball", "purple ball", "green cup"])
def test_the_issues_three_queries_recall_nothing(red_ball_only, query):
    assert red_ball_only.latest_verified(query) is None
    assert red_ball_only.query_text(query, now=20.0) == []
    assert red_ball_only.similarities(query)["red ball"] > 0.0 or query == "green cup"  # raw similarity is kept


@pytest.mark.parametrize("query", ["red ball", "the red ball", "red sports ball", "red balls"])
def test_the_red_ball_is_still_recalled(red_ball_only, query):
    hit = red_ball_only.latest_verified(query)
    assert hit is not None and hit.observation.description == "red ball"
    assert red_ball_only.query_text(query, now=20.0, k=1)[0].observation.id == hit.observation.id


@pytest.mark.parametrize("embedder", EMBEDDERS)
@pytest.mark.parametrize("stored", ["the red ball", "red sports ball"])
def test_red_ball_recalls_other_wordings_of_it(tmp_path, embedder, stored):
    with SpatialMemory(tmp_path / "memory.db", embedder=_embedder(embedder)) as memory:
        seen = memory.remember("sports ball", stored, (1.0, 1.0, 0.1), 5.0, "vlm_verified", 0.9)
        hit = memory.latest_verified("red ball")
        assert hit is not None and hit.observation.id == seen.id


@pytest.mark.parametrize("embedder", EMBEDDERS)
def test_a_newer_ball_of_another_colour_does_not_shadow_the_one_asked_for(tmp_path, embedder):
    with SpatialMemory(tmp_path / "memory.db", embedder=_embedder(embedder)) as memory:
        red = memory.remember("sports ball", "red ball", (1.0, 1.0, 0.1), 5.0, "vlm_verified", 0.9)
        memory.remember("sports ball", "blue ball", (3.0, 1.0, 0.1), 50.0, "vlm_verified", 0.9)
        memory.remember("cup", "red cup", (4.0, 1.0, 0.1), 60.0, "vlm_verified", 0.9)
        assert memory.latest_verified("the red ball").observation.id == red.id
        assert [h.observation.description for h in memory.query_text("red ball", now=70.0)] == ["red ball"]


def test_the_recall_leaf_finds_nothing_for_the_blue_ball(red_ball_only):
    import py_trees

    recall = Recall(red_ball_only, "blue ball", label="sports ball")
    recall.setup()
    recall.tick_once()
    assert recall.status == py_trees.common.Status.FAILURE
    assert py_trees.blackboard.Blackboard.storage[keys.GOAL_POINT.name] is None


# --------------------------------------------------------------------------- a mission


@pytest.mark.parametrize("embedder", EMBEDDERS)
def test_a_blue_ball_mission_does_not_drive_to_the_remembered_red_ball_first(tmp_path, embedder):
    """red_among_distractors asked for its blue ball, with only the red ball remembered there."""
    from sim.episode import run_episode
    from sim.scenarios import scenario_definition
    from sim.scenarios.validate import scenario_from_dict

    world = dict(scenario_definition("red_among_distractors"), name="blue_after_red", goal="blue", query="blue ball")
    scenario = scenario_from_dict(world)
    red, blue = scenario.object("red"), scenario.object("blue")
    with SpatialMemory(tmp_path / "memory.db", embedder=_embedder(embedder)) as memory:
        memory.remember("sports ball", "red ball", (red.x, red.y, 0.15), 10.0, "vlm_verified", 0.9)
        episode = run_episode(scenario, seed=0, detector="truth", memory=memory)
    summary = episode.summary
    assert summary["memory_recalled"] is None, summary["memory_recalled"]
    assert summary["outcome"] == "success" and summary["stopped"], summary
    path = [tuple(float(v) for v in line.split()[-3:-1]) for line in episode.result.trace[1:]]
    # On main the robot went for the red ball's place first: within 1.57 m of it, 55.1 s to success.
    assert min(math.hypot(x - red.x, y - red.y) for x, y in path) > 2.5
    assert math.hypot(path[-1][0] - blue.x, path[-1][1] - blue.y) < 1.5

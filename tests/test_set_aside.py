"""A reached candidate is judged within a bounded number of views, then set aside.

The VLM-only pattern backs off and looks again while a candidate is undecided. Backing off into
something gives no new viewpoint, and a model asked again from one place says the same thing,
so on a crowded world the robot stood beside a look-alike for the rest of its budget. These
tests hold the mend: the ledger's set-aside candidates, the judged places that include them,
the leaf that sets the sighting aside, and the pattern leaving a look-alike it cannot decide.
"""

from __future__ import annotations

import numpy as np
import py_trees

from behaviours import keys
from behaviours.set_aside import SetAsideSighting
from perception.types import Box, VlmSighting
from perception.vlm.opinions import Opinion, OpinionLedger, Viewpoint

S = py_trees.common.Status


def _opinion(match: bool, x: float = 0.0) -> Opinion:
    return Opinion(match, 0.9, "", Viewpoint(x, 0.0, 20.0, 2.0))


def _judged_places_reader() -> py_trees.blackboard.Client:
    blackboard = py_trees.blackboard.Client(name="reader")
    for key in keys.JUDGED_PLACES:
        blackboard.register_key(key=key.name, access=py_trees.common.Access.WRITE)
    blackboard.set(keys.REJECTED_POINTS.name, ())
    blackboard.set(keys.EMPTY_SIGHTINGS.name, ())
    return blackboard


def test_a_candidate_set_aside_is_not_the_target_nor_gone_back_to_until_its_second_look():
    ledger = OpinionLedger()
    leaning_yes, leaning_no, fresh = (2.0, 0.0, 0.1), (-2.0, 0.0, 0.1), (0.0, 3.0, 0.1)
    ledger.add(None, leaning_yes, _opinion(True))
    ledger.add(None, leaning_no, _opinion(False))
    assert ledger.unfinished(2, 2) == [(leaning_yes, 1, 0)]
    for point in (leaning_yes, leaning_no, fresh):  # ``fresh`` has no opinion yet: created, set aside
        ledger.set_aside(None, point)
        assert ledger.verdict(None, point, 1, 2) is False
    assert ledger.unfinished(2, 2) == [] and ledger.second_looks() == []
    assert ledger.set_aside_points() == [leaning_yes, leaning_no, fresh]
    # When the first pass ends each gets one more look, with its opinions kept: one more "no"
    # than it has (at least the usual two) rejects it, more "yes" than "no" confirms it.
    assert ledger.reopen_rejected(2) == [leaning_yes, leaning_no, fresh]
    assert ledger.set_aside_points() == [] and ledger.second_looks() == [leaning_yes, leaning_no, fresh]
    assert ledger.reopen_rejected(2) == []  # once only
    assert ledger.verdict(None, leaning_yes, 1, 2) is True
    ledger.add(None, leaning_no, _opinion(True, x=1.0))
    assert ledger.verdict(None, leaning_no, 1, 2) is None  # 1 yes / 1 no
    ledger.add(None, leaning_no, _opinion(False, x=2.0))
    assert ledger.verdict(None, leaning_no, 1, 2) is False  # 1 yes / 2 no
    ledger.set_aside(None, fresh)  # set aside again on its second look: for good
    assert ledger.reopen_rejected(2) == [] and fresh in ledger.set_aside_points()
    ledger.new_run()  # a new run judges afresh all but the rejected and the set aside
    assert ledger.set_aside_points() == [fresh] and ledger.verdict(None, leaning_yes, 1, 2) is None
    assert ledger.verdict(None, leaning_no, 1, 2) is False


def test_a_candidate_rejected_in_one_run_keeps_its_opinions_and_gets_the_next_runs_second_look():
    # A memory-first mission's local search rejects the candidate at the recalled place on two
    # wrong "no"s; the full search that follows is a new run of the pattern.
    ledger = OpinionLedger()
    rejected, undecided = (1.0, -3.0, 0.1), (-2.0, 1.0, 0.1)
    ledger.add(None, rejected, _opinion(False))
    ledger.add(None, rejected, _opinion(False, x=1.0))
    ledger.add(None, undecided, _opinion(True))
    assert ledger.verdict(None, rejected, 2, 2) is False
    ledger.new_run()
    assert ledger.verdict(None, rejected, 2, 2) is False  # still rejected, as /rejected_points says
    assert ledger.verdict(None, undecided, 2, 2) is None and ledger.opinions(None, undecided) == []  # afresh
    assert ledger.reopen_rejected(2) == [rejected]  # the new run's second look covers it
    assert ledger.second_looks() == [rejected]


def test_the_judged_places_include_the_candidates_set_aside():
    ledger = OpinionLedger()
    blackboard = _judged_places_reader()
    aside = (1.0, 1.0, 0.1)
    ledger.add(None, aside, _opinion(False))
    assert keys.read_judged_places(blackboard, ledger) == ()
    ledger.set_aside(None, aside)
    assert keys.read_judged_places(blackboard, ledger) == (aside,)
    assert keys.read_judged_places(blackboard) == ()  # without the ledger, only the blackboard's


def test_the_leaf_sets_the_sighting_aside_and_runs_until_the_search_takes_over():
    py_trees.blackboard.Blackboard.clear()
    ledger = OpinionLedger()
    writer = py_trees.blackboard.Client(name="writer")
    writer.register_key(key=keys.VLM_SIGHTING.name, access=py_trees.common.Access.WRITE)
    leaf = SetAsideSighting(ledger)
    writer.set(keys.VLM_SIGHTING.name, None)
    leaf.tick_once()
    assert leaf.status is S.FAILURE and ledger.set_aside_points() == []
    point = (1.5, -0.5, 0.1)
    writer.set(keys.VLM_SIGHTING.name, VlmSighting("red ball", Box(10, 10, 30, 30), 3.0, point, None))
    leaf.tick_once()
    assert leaf.status is S.RUNNING and ledger.set_aside_points() == [point]
    assert ledger.verdict(None, point, 1, 2) is False
    assert "set aside" in leaf.feedback_message


def test_vlm_only_sets_aside_a_candidate_it_cannot_decide_and_searches_on():
    from sim.episode import run_episode
    from sim.robot import SimRobot
    from treehound.evaluation.suite import load_suite

    # Hard crowded 2308 with the detector patterns' seen range: the VLM sights the yellow ball,
    # the close-up look wrongly says "no", and something behind the robot stops every back-off,
    # so no look from farther is from a new viewpoint. Before the bound, the robot stood there
    # for the rest of its budget; it must leave within a bounded number of rounds and search on.
    # Set aside past half its budget, it gets its second look from another view at once.
    world = next(w for w in load_suite("hard").worlds if w.id == "gen:crowded:2308")
    robots, path, views, set_aside_at = [], [], [], []

    def factory(scenario, seed):
        robots.append(SimRobot(scenario, seed=seed))
        return robots[-1]

    def on_tick(tick, root):
        pose = robots[0].pose()
        path.append((robots[0].now(), pose.x, pose.y))
        if not set_aside_at and any(isinstance(n, SetAsideSighting) and n.status is S.RUNNING
                                    for n in root.iterate()):
            set_aside_at.append(robots[0].now())
        goal = keys.peek(keys.NEXT_VIEW)
        if goal is not None and (not views or views[-1][1] != goal):
            views.append((robots[0].now(), goal))

    episode = run_episode(world.scenario, tree="trees.missions:find_object", detector="yolo-int8", vlm="sim",
                          vlm_options={"profile": "realistic"},
                          args={"pattern": "vlm_only", "vlm_seen_range_m": 3.0}, robot_factory=factory,
                          on_tick=on_tick)
    goal = world.scenario.goal_object
    times, xy = np.array([p[0] for p in path]), np.array([p[1:] for p in path])
    longest, start = 0.0, 0  # the longest the robot stayed within 0.5 m of one spot
    for end in range(len(path)):
        while np.hypot(*(xy[end] - xy[start])) > 0.5:
            start += 1
        longest = max(longest, times[end] - times[start])
    assert longest < 45.0, f"parked {longest:.0f} s in one place"
    point = (goal.x, goal.y)  # what was set aside: the ball, undecided on one "no"
    assert set_aside_at and sum(t > set_aside_at[0] for t, _ in views) >= 1, "the search went on after it"
    # Halfway through the budget it got its second look (behaviours.next_view.LATE_LOOKS_SHARE),
    # from another view, and that one decided: the ball is verified, nothing else is.
    assert any(t > set_aside_at[0] and goal_view.face is not None
               and np.hypot(goal_view.face[0] - point[0], goal_view.face[1] - point[1]) < 0.5
               for t, goal_view in views), "no second look at it"
    (verified,) = keys.peek(keys.VERIFIED_POINTS, ())
    assert np.hypot(verified[0] - goal.x, verified[1] - goal.y) < 0.5
    assert episode.summary["outcome"] == "success" and episode.summary["stopped"]

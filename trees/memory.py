"""Memory-first missions: recall, go to the last known place while looking, else search.

Why: a robot that verified an object before should not search blindly for it again. This
module wraps any verifying mission pattern (``trees.patterns``), built once, in the
memory-first plan::

    MemoryFirst (sequence)
      Recall (failure is fine)   the best remembered place of the query, from any evidence tier
                                 (perception.memory: verified > the VLM's words > a detector
                                 track of its class, by recency too) -> /goal_point
      SearchAndNote (parallel: ends as the search does)
       LocalThenFullSearch       runs the pattern twice at most (behaviours.local_search_first):
        <pattern>                  1. a local search at /goal_point, in its own time budget
                                      (the mission's budget starts after it):
                                      only candidates near the place count (/local_search), and
                                      the explore step is GoThere: GoToPoint (at the recalled
                                      approach's speed, stop short, face it)
                                      -> look for a moment (or the place seen on the map on the
                                      way) -> MarkStale -> NotHere (fail);
                                   2. if that fails, the pattern afresh, exploring everywhere,
                                      with the mission's whole budget from its start
       NoteSightings             every detector track that lasted, and what the VLM named each
                                 candidate -> memory, with its tier (behaviours.note_sightings)
      Remember                   the verified target's world point -> memory

The pattern's explore step holds both ways of exploring (:func:`explore_near_first`)::

    ExploreNearFirst (selector)
      NearRecalled: SearchingLocally? -> GoThere
      Everywhere:   not SearchingLocally? -> the pattern's own explore step

Perception runs all the way, so the object is checked and approached as soon as it comes
into view. The candidate at the recalled place is approached faster than a blind one
(``AtRecalledPlace?`` picks ``ServoToRecalled``, at ``memory_approach_speed`` on a braking
curve) and asked about on the way in (``AskAhead``; ``AskedAhead?`` stops and asks at 1.5 m if
no opinion came), never with fewer opinions. If the local search hands over, the full search
looks first where it left doubt (``behaviours.next_view``): a second look, from another side,
at a candidate the VLM rejected at the recalled place, then the candidates it passed by on the
way (``/passed_candidates``). When memory holds nothing for the query there is no local
search: the mission is the plain pattern (plus NoteSightings and Remember). Every success
is verified by the VLM before it is remembered as verified: a recalled detector track or VLM
name is a place to look first, never an answer.

A sighting is marked stale only when the robot got there and looked at the place without
finding it (and the VLM rejected nothing there, see ``behaviours.recall``): a leg that timed
out, or a local budget that ran out, says nothing about whether the object is still there.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Optional, Union

import py_trees

from behaviours import keys
from behaviours.ask_ahead import AskAhead
from behaviours.drive_to import DriveTo
from behaviours.local_search_first import LocalSearchFirst
from behaviours.note_sightings import NoteSightings
from behaviours.place_seen import RecalledPlaceSeen
from behaviours.recall import MarkStale, Recall
from behaviours.remember import Remember
from behaviours.remembered_doubt import RememberedDoubt
from behaviours.searching_locally import SearchingLocally
from behaviours.wait import SimWait
from robot_api.robot import Robot
from trees.verify import CONFIRM_VOTES, REJECT_VOTES

if TYPE_CHECKING:  # a type only: importing the store loads the text embedder's dependencies
    from perception.memory import SpatialMemory
    from trees.patterns.context import PatternContext


class DeferredMemory:
    """A spatial memory file that is opened when the mission is set up, not when it is built.

    Why: opening the store creates or migrates the file and loads the text embedder (torch);
    building a tree must do neither (a tree is built to be printed, checked or refused, and a
    bad argument must not leave a new database behind). The leaves that use the memory
    (Recall, MarkStale, Remember) call it only when ticked, after :class:`MemoryFirst`'s
    ``setup()`` has opened it; any attribute read opens it too, so it is a drop-in store.

    Args:
        path: the memory file.
    """

    def __init__(self, path: Union[str, Path]) -> None:
        self.path = Path(path)
        self._store: Optional["SpatialMemory"] = None

    @property
    def is_open(self) -> bool:
        return self._store is not None

    def open(self) -> "SpatialMemory":
        """The store, opened on the first call (``perception.memory.MemoryFileError`` for a bad file)."""
        if self._store is None:
            from perception.memory import SpatialMemory

            self._store = SpatialMemory(self.path)
        return self._store

    def close(self) -> None:
        """Closes the store if it was opened."""
        if self._store is not None:
            self._store.close()

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__") or name in ("path", "_store"):
            raise AttributeError(name)
        return getattr(self.open(), name)

    def __len__(self) -> int:
        return len(self.open())


def open_later(memory: "SpatialMemory | DeferredMemory | str | Path") -> "SpatialMemory | DeferredMemory":
    """``memory`` itself when it is a store already, else a :class:`DeferredMemory` for the path."""
    if isinstance(memory, (str, Path)):
        return DeferredMemory(memory)
    return memory


class MemoryFirst(py_trees.composites.Sequence):
    """The memory-first plan's root: a sequence with memory that opens the store in ``setup()``.

    Args:
        name: the node's name.
        memory: the sequence's memory (py_trees' meaning: resume at the running child).
        children: Recall, the local-then-full search, Remember.
        store: the spatial memory (a :class:`DeferredMemory` is opened here).
    """

    def __init__(self, name: str = "MemoryFirst", memory: bool = True, children: Optional[list] = None,
                 store: Any = None) -> None:
        super().__init__(name=name, memory=memory, children=children)
        self.store = store

    def setup(self, **kwargs: Any) -> None:
        if isinstance(self.store, DeferredMemory):
            self.store.open()


def go_there(robot: Robot, memory: "SpatialMemory | DeferredMemory", stop_short_m: float, go_timeout_s: float = 40.0,
             max_speed: float = 0.5, max_yaw_rate: Optional[float] = None, look_s: float = 2.0,
             seen_dwell_s: float = 0.6) -> py_trees.behaviour.Behaviour:
    """The local explore step: drive to the recalled place, look at it, mark it stale, give up.

    Only candidates near the place count in the local search, and from ``stop_short_m``
    away, facing it, all of them are in view: looking means standing still for ``look_s``
    (several detector frames), not turning round. With an exploration map the look ends
    sooner: once the map has had the place in sight for ``seen_dwell_s`` with no candidate
    taken up (``RecalledPlaceSeen``), on the way there. The full search that follows starts
    with a full turn from there, which finds an object moved only a little, and keeps the map
    of what the local search saw.

    Args:
        robot: the robot.
        memory: the spatial memory (MarkStale writes it).
        stop_short_m: GoToPoint stops this far from the recalled point.
        go_timeout_s: robot seconds GoToPoint may take.
        max_speed: GoToPoint speed, m/s.
        max_yaw_rate: GoToPoint yaw rate, rad/s (default: the setting's, ``trees.patterns.PatternSettings``).
        look_s: robot seconds to look at the place.
        seen_dwell_s: robot seconds the place must stay seen on the exploration map (a line
            of sight within the seen range) for the look to end there, wherever the drive is.

    Returns:
        A sequence that never succeeds: it ends in FAILURE ("not here") unless something
        above pre-empts it because a target was selected.
    """
    if max_yaw_rate is None:
        from trees.patterns.settings import setting_default

        max_yaw_rate = setting_default("max_yaw_rate")
    go_and_look = py_trees.composites.Sequence(name="GoAndLook", memory=True, children=[
        DriveTo(robot, keys.GOAL_POINT, stop_distance_m=stop_short_m, facing_rad=math.radians(6),
                max_speed=max_speed, max_yaw_rate=max_yaw_rate, goal_clear_radius_m=0.6, timeout_s=go_timeout_s,
                name="GoToPoint"),
        SimWait(robot, look_s, name="LookThere")])
    # The place seen on the map with nothing taken up there ends the look as soon as it is so,
    # however far the drive has gone: the full search starts from where the robot stands.
    looked = py_trees.composites.Selector(name="SeenOrThere", memory=False, children=[
        RecalledPlaceSeen(robot, dwell_s=seen_dwell_s), go_and_look])
    return py_trees.composites.Sequence(name="GoThere", memory=True, children=[
        looked,
        MarkStale(memory, robot),
        py_trees.behaviours.Failure(name="NotHere"),
    ])


def memory_perception(robot: Robot, memory: "SpatialMemory | DeferredMemory", query: str, label: str,
                      vlm: Any) -> Callable[["PatternContext"], list[py_trees.behaviour.Behaviour]]:
    """The leaves a memory-first mission keeps beside its pattern's perception (``build_pattern(beside=...)``).

    * :class:`behaviours.remembered_doubt.RememberedDoubt`: the places where memory knows the
      VLM named something else, whose candidates are taken up last;
    * :class:`behaviours.ask_ahead.AskAhead` (patterns whose candidates are a detector's): at the
      recalled place the mid-range question is asked without stopping.

    Args:
        robot: the robot.
        memory: the spatial memory.
        query: the user's words.
        label: the detector class of the object.
        vlm: the VLM client.

    Returns:
        A function from the pattern's context (its ledger) to the leaves.
    """
    def leaves(context: "PatternContext") -> list[py_trees.behaviour.Behaviour]:
        out: list[py_trees.behaviour.Behaviour] = [RememberedDoubt(memory, query, label)]
        if context.ask_on_the_way and vlm is not None:  # the pattern's candidate check lets it ask ahead
            out.append(AskAhead(robot, vlm, query, context.ledger, votes=CONFIRM_VOTES, votes_to_reject=REJECT_VOTES))
        return out
    return leaves


def explore_near_first(robot: Robot, memory: "SpatialMemory | DeferredMemory", stop_short_m: float,
                       max_yaw_rate: Optional[float] = None, max_speed: float = 0.5
                       ) -> Callable[[py_trees.behaviour.Behaviour], py_trees.behaviour.Behaviour]:
    """The explore wrapper of a memory-first pattern (``PatternContext.explore``).

    Args:
        robot: the robot.
        memory: the spatial memory (MarkStale writes it).
        stop_short_m: see :func:`go_there`.
        max_yaw_rate: see :func:`go_there`.
        max_speed: the drive to the recalled place, m/s (see :func:`go_there`).

    Returns:
        A function from the pattern's own explore step to a selector that goes to the
        remembered place during the local search and explores as the pattern does otherwise.
    """
    def wrap(own: py_trees.behaviour.Behaviour) -> py_trees.behaviour.Behaviour:
        return py_trees.composites.Selector(name="ExploreNearFirst", memory=False, children=[
            py_trees.composites.Sequence(name="NearRecalled", memory=False, children=[
                SearchingLocally(), go_there(robot, memory, stop_short_m=stop_short_m, max_speed=max_speed,
                                             max_yaw_rate=max_yaw_rate)]),
            py_trees.composites.Sequence(name="Everywhere", memory=False, children=[
                py_trees.decorators.Inverter(name="NotLocally", child=SearchingLocally()), own]),
        ])
    return wrap


def memory_first(robot: Robot, memory: "SpatialMemory | DeferredMemory", query: str, label: str,
                 pattern: py_trees.behaviour.Behaviour, local_budget_s: float,
                 local_radius_m: float, full_budget_s: Optional[float] = None) -> py_trees.behaviour.Behaviour:
    """Builds the memory-first plan around one pattern.

    Args:
        robot: the robot.
        memory: the spatial memory (read by Recall, written by Remember); a
            :class:`DeferredMemory` is opened when the plan is set up.
        query: the user's words.
        label: the detector class of the object (recall and remember use it).
        pattern: the pattern's root (a ``trees.composition.PatternRun``), built with
            :func:`explore_near_first` as its explore wrapper.
        local_budget_s: robot seconds the local search may take.
        local_radius_m: during the local search only candidates this near the place count.
        full_budget_s: robot seconds the full search may take from its start (the mission's
            budget: the local search's time is never counted against it).

    Returns:
        The plan's root (without an overall ceiling; the caller adds one).
    """
    recall = py_trees.decorators.FailureIsSuccess(name="RecallIfAny", child=Recall(memory, query, label=label,
                                                                                   robot=robot))
    find = LocalSearchFirst(pattern, robot, local_budget_s, local_radius_m, full_budget_s=full_budget_s)
    # Ticked after the search in the same tick, the watcher sees that tick's frame and answers;
    # the search alone decides how the pair ends.
    search_and_note = py_trees.composites.Parallel(
        name="SearchAndNote", policy=py_trees.common.ParallelPolicy.SuccessOnSelected(children=[find]),
        children=[find, NoteSightings(memory, robot, label)])
    return MemoryFirst(children=[recall, search_and_note, Remember(memory, robot, query, label)], store=memory)

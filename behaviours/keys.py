"""Every blackboard key of treehound, declared once: its type and the one leaf that writes it.

Why: the blackboard is the only channel between leaves. Declaring the keys in one module
(rather than as string literals scattered through leaves) documents the data flow, keeps
exactly one writer per key, and lets the text renderer show the key values a person needs.
"""

from __future__ import annotations

from dataclasses import dataclass

from perception.geometry import near_any


@dataclass(frozen=True)
class Key:
    """A declared blackboard key.

    Args:
        name: the absolute blackboard path.
        type_name: the Python type stored there (documentation).
        writer: the one behaviour class that writes it.
        doc: what it means.
    """

    name: str
    type_name: str
    writer: str
    doc: str


OBSERVATION = Key("/observation", "perception.types.Observation", "Detect",
                  "the frame the latest detections were made on")
DETECTIONS = Key("/detections", "tuple[perception.types.Detection, ...]", "Detect",
                 "detections in /observation, all classes")
DETECTOR_CALLS = Key("/detector_calls", "int", "Detect", "how many frames were run through the detector")
DETECTOR_REUSED = Key("/detector_frames_reused", "int", "Detect",
                      "of those, frames identical to the one before that reused its boxes (no forward pass)")
DETECTOR_HEALTH = Key("/detector_health", "behaviours.detect.DetectorHealth", "Detect",
                      "frames on which the detector raised, how many in a row now, the first message, and "
                      "whether the run cannot go on")
CLEARANCE = Key("/obstacle_clearance", "perception.obstacles.ClearanceLimit", "Detect",
                "whether the latest detector frame has depth for the obstacle rule; without it, the forward "
                "speed the driving leaves are capped at (a monocular robot)")
TARGET_TRACK = Key("/target_track", "perception.types.TargetTrack | None", "SelectTarget",
                   "the Kalman-smoothed target, None when no target is tracked")
VANTAGE = Key("/vantage", "behaviours.vantage.VantageGoal | None", "NextVantage",
              "index and point of the vantage point being visited (None before the first and when none is left)")
VANTAGES_LEFT = Key("/vantages_left", "int", "VantageVisited", "vantage points not yet visited")
SEEN_MAP = Key("/seen_map", "perception.exploration.SeenMap", "MapSeen",
               "free, occupied and seen cells of the floor around the robot, from the frames so far (odometry frame)")
NEXT_VIEW = Key("/next_view", "perception.exploration.ViewGoal | None", "ChooseNextView",
                "the place to look from next and the way there (None before the first and once everything is seen)")
EXPLORATION = Key("/exploration", "perception.exploration.explorer.ExplorationReport | None", "ChooseNextView",
                  "views looked from, area seen, and whether every reachable place has been seen")

VLM_SIGHTING = Key("/vlm_sighting", "perception.types.VlmSighting | None", "LocateWithVlm",
                   "the latest grounded VLM locate answer (None until one)")
VERDICT = Key("/verdict", "perception.types.Verdict | None", "VerifyTarget", "the latest VLM verdict on a target")
VERIFIED_POINTS = Key("/verified_points", "tuple[tuple[float, float, float], ...]", "VerifyTarget",
                      "world points of targets the VLM confirmed")
REJECTED_POINTS = Key("/rejected_points", "tuple[tuple[float, float, float], ...]", "VerifyTarget",
                      "world points of candidates the VLM rejected: never selected again this mission")
VLM_NAMED = Key("/vlm_named", "tuple[perception.types.NamedSighting, ...]", "VerifyTarget",
                "what the VLM named each candidate it was asked about, where it was (what a memory keeps)")
EMPTY_SIGHTINGS = Key("/empty_sightings", "tuple[tuple[float, float, float], ...]", "ApproachSighting",
                      "world points of VLM sightings found empty on arrival: never approached again this mission")
VLM_CLEARANCE = Key("/vlm_frame_clearance", "perception.obstacles.ClearanceLimit", "LocateWithVlm",
                    "/obstacle_clearance of the latest frame the VLM was asked about (what a tree without a "
                    "detector, vlm_only, knows of its frames)")
MISSION_PHASE = Key("/mission_phase", "str", "PhaseTransition",
                    "the adaptive mission's phase, kept by its transitions state machine")

MEMORY_HIT = Key("/memory_hit", "perception.memory.MemoryHit | None", "Recall",
                 "the remembered sighting the mission went back to (None: memory had nothing)")
GOAL_POINT = Key("/goal_point", "tuple[float, float] | None", "Recall",
                 "world point the memory mission drives to (DriveTo): where the recalled object was")
MEMORY_MARKED_STALE = Key("/memory_marked_stale", "tuple[int, ...]", "MarkStale",
                          "ids of remembered sightings found gone and marked stale this mission")
MEMORY_REMEMBERED = Key("/memory_remembered", "tuple[perception.memory.MemoryRecord, ...]", "Remember",
                        "the observations this mission wrote to memory")
MEMORY_NOTED = Key("/memory_noted", "tuple[perception.memory.MemoryRecord, ...]", "NoteSightings",
                   "what this mission remembered of what it saw on the way: detector tracks that lasted, the VLM's "
                   "names for candidates")
MEMORY_LOCAL_SEARCH = Key("/memory_local_search", "behaviours.local_search_first.LocalSearchReport | None",
                          "LocalSearchFirst", "how the search at the recalled place ended and how long it took "
                          "(None: there was none, or it is still on)")
DOUBTED_PLACES = Key("/doubted_places", "tuple[tuple[float, float, float], ...]", "RememberedDoubt",
                     "places memory knows hold something else than the query: candidates there are taken up last")
PASSED_CANDIDATES = Key("/passed_candidates", "tuple[tuple[float, float, float], ...]", "SelectTarget",
                        "candidates of the target class a memory-first mission's local search saw away from the "
                        "recalled place and passed by: the full search looks at them first")
FIRM_DOUBTS = Key("/firm_doubts", "tuple[tuple[float, float, float], ...]", "RememberedDoubt",
                  "the doubted places memory has firm evidence on: something else named there from two viewpoints, "
                  "or verified: while doubts are deferred, candidates there are passed by")
DOUBTS_DEFERRED = Key("/doubts_deferred", "bool", "ChooseNextView",
                      "while True, the full search passes by candidates at firmly doubted places (the first pass "
                      "of its views, at most half its budget): a known distractor costs no questions while the "
                      "rest is unseen")
DEFERRED_CANDIDATES = Key("/deferred_candidates", "tuple[tuple[float, float, float], ...]", "SelectTarget",
                          "candidates at firmly doubted places the full search passed by while doubts were deferred: "
                          "looked at once they are released")
ASKING_AHEAD = Key("/asking_ahead", "int | None", "AskAhead",
                   "the track id of the candidate a question asked on the way in is out about (None: none is out)")
LOCAL_SEARCH = Key("/local_search", "behaviours.local_search_first.LocalArea | None", "LocalSearchFirst",
                   "while a memory-first mission searches at the recalled place: that place and how near it a "
                   "candidate must be (None otherwise)")

#: The places a mission never goes back to: candidates the VLM rejected, sightings found empty.
JUDGED_PLACES: tuple[Key, ...] = (REJECTED_POINTS, EMPTY_SIGHTINGS)
#: What the frames a tree saw leave its obstacle rule, per perception leaf, the detector's first
#: (each perception leaf states it of its own frames: one writer per key).
CLEARANCE_KEYS: tuple[Key, ...] = (CLEARANCE, VLM_CLEARANCE)

ALL_KEYS: tuple[Key, ...] = (OBSERVATION, DETECTIONS, DETECTOR_CALLS, DETECTOR_REUSED, DETECTOR_HEALTH, CLEARANCE,
                             TARGET_TRACK,
                             VANTAGE, VANTAGES_LEFT, SEEN_MAP, NEXT_VIEW, EXPLORATION,
                             VLM_SIGHTING, VLM_CLEARANCE, VERDICT, VERIFIED_POINTS, REJECTED_POINTS, VLM_NAMED,
                             EMPTY_SIGHTINGS,
                             MISSION_PHASE,
                             MEMORY_HIT, GOAL_POINT, MEMORY_MARKED_STALE, MEMORY_REMEMBERED, MEMORY_NOTED,
                             MEMORY_LOCAL_SEARCH, DOUBTED_PLACES, FIRM_DOUBTS, PASSED_CANDIDATES, DOUBTS_DEFERRED,
                             DEFERRED_CANDIDATES, ASKING_AHEAD, LOCAL_SEARCH)


def register(client, key: Key, write: bool = False) -> None:
    """Registers ``key`` on a py_trees blackboard client with read or write access.

    Args:
        client: a ``py_trees.blackboard.Client``.
        key: the declared key.
        write: True for the key's declared writer, False for readers.
    """
    import py_trees

    access = py_trees.common.Access.WRITE if write else py_trees.common.Access.READ
    client.register_key(key=key.name, access=access)



def read(client, key: Key, default=None):
    """Reads ``key`` through ``client``, or ``default`` while nobody has written it yet."""
    # One look-up, not exists() then get(): each goes through the client's access checks, and
    # leaves read several keys every tick.
    try:
        return client.get(key.name)
    except KeyError:
        return default


def read_judged_places(client, ledger=None, camera_xy=None) -> tuple[tuple[float, float, float], ...]:
    """Every place in :data:`JUDGED_PLACES`, read through ``client`` (registered for both keys),
    but for the candidates ``ledger`` (a ``perception.vlm.opinions.OpinionLedger``, or None)
    is looking at again after their rejection (``OpinionLedger.second_looks``; with
    ``camera_xy``, the camera's planar position, only those it now sees from another side),
    and with the candidates it set aside undecided (``OpinionLedger.set_aside_points``)."""
    places = tuple(read(client, REJECTED_POINTS, ())) + tuple(read(client, EMPTY_SIGHTINGS, ()))
    if ledger is None:
        return places
    looks = ledger.second_looks(camera_xy)
    if looks:
        places = tuple(p for p in places if not near_any(p, looks, ledger.radius_m))
    return places + tuple(ledger.set_aside_points())


def peek(key: Key, default=None):
    """Reads ``key`` from outside the tree (a report, the text view, a recorder, a picture).

    Only a declared :class:`Key` can be read, so outside code sees what :data:`ALL_KEYS`
    declares. It is one dictionary look-up: the driver reads the detector's health every tick
    and the text view and the recorder read every key every tick, and a py_trees client's
    per-call access checks would add nothing to a reader that may read them all.
    """
    import py_trees

    return py_trees.blackboard.Blackboard.storage.get(key.name, default)


def clear() -> None:
    """Forgets every value on the blackboard: a new run starts with nothing left by the last one."""
    import py_trees

    py_trees.blackboard.Blackboard.storage.clear()

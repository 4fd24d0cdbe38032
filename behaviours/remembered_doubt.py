"""RememberedDoubt: what memory knows holds something else is taken up last.

Why: a robot that searched this room before has had the VLM name the balls it looked at
("purple sports ball", "white sports ball"; ``behaviours.note_sightings``). A search for the
red ball that stops and asks about each of them again spends two questions on every
distractor before it gets to the red one. Memory's words are evidence, not a verdict: the
model's passing answer may be wrong (the red ball called orange once, from afar), and the red
ball may have been put down where the purple one was. So they change only the *order* in
which candidates are taken up, never an opinion: this leaf publishes the places
(``/doubted_places``), and the target selection passes them by on the way to a remembered
place, and prefers any other candidate in view over them during the search. A doubted
candidate alone in view is taken up and judged as always, but where the evidence is firm
(``/firm_doubts``: something else named there from two viewpoints, or verified there) the
search first looks everywhere else it has not seen, for at most half its budget
(``ChooseNextView``, ``/doubts_deferred``): a ball twice called purple is very likely the
purple ball, and one passing word is not enough to keep the robot from a ball it may be.

(Putting memory's words into the opinion ledger as one "no" was tried first: the true target,
misnamed once in an earlier mission, was then rejected by a single wrong "no" close up, and a
mission that succeeds blind failed.)
"""

from __future__ import annotations

from typing import Optional

import py_trees

from behaviours import keys
from perception.memory import MemoryFileError, MemoryRecord, SpatialMemory


#: Viewpoints that must have named something else at a place for the doubt to be firm.
FIRM_VIEWS = 2


class RememberedDoubt(py_trees.behaviour.Behaviour):
    """Publishes the places memory knows hold something else (``SpatialMemory.known_others``).

    Blackboard:
        writes ``/doubted_places`` (any evidence) and ``/firm_doubts`` (from
        :data:`FIRM_VIEWS` viewpoints, or verified).

    Parameters:
        memory: the spatial memory.
        query: the user's words.
        label: the detector class of the object.

    Returns:
        RUNNING always (kept beside perception); memory is read once, on the first tick.
    """

    def __init__(self, memory: SpatialMemory, query: str, label: str, name: str = "RememberedDoubt") -> None:
        super().__init__(name=name)
        self.memory = memory
        self.query = query
        self.label = label
        self._others: Optional[list[MemoryRecord]] = None
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.DOUBTED_PLACES, write=True)
        keys.register(self.blackboard, keys.FIRM_DOUBTS, write=True)

    def setup(self, **kwargs) -> None:
        self.blackboard.set(keys.DOUBTED_PLACES.name, (), overwrite=True)
        self.blackboard.set(keys.FIRM_DOUBTS.name, (), overwrite=True)

    def update(self) -> py_trees.common.Status:
        if self._others is None:  # read once a mission: memory does not change its mind mid-run
            firm: list[MemoryRecord] = []
            try:
                self._others = self.memory.known_others(self.query, self.label)
                firm = self.memory.known_others(self.query, self.label, min_views=FIRM_VIEWS)
            except MemoryFileError as error:
                self._others = []
                self.feedback_message = f"memory unreadable ({error}); nothing doubted"
            self.blackboard.set(keys.DOUBTED_PLACES.name, tuple(o.position for o in self._others), overwrite=True)
            self.blackboard.set(keys.FIRM_DOUBTS.name, tuple(o.position for o in firm), overwrite=True)
            if self._others:
                self.feedback_message = (f"{len(self._others)} places memory knows hold something else "
                                         f"({len(firm)} firmly): taken up last")
        return py_trees.common.Status.RUNNING

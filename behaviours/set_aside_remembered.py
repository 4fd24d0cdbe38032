"""SetAsideRemembered: look last where memory says something else is.

Why: a robot that searched this room before has had the VLM name the balls it looked at
("purple sports ball", "white sports ball"; ``behaviours.note_sightings``). A search for the
red ball that stops and asks about each of them again spends two questions a distractor; a
memory that always pays sets those places aside in the pattern's opinion ledger at the start
of each run, so they are not taken up while anything else is unseen. They are not ruled
out: when the search has looked everywhere, the ledger's set-aside candidates get their look
(``OpinionLedger.reopen_rejected``), since the object may have been put down where another was.
"""

from __future__ import annotations

from typing import Optional

import py_trees

from perception.memory import MemoryFileError, SpatialMemory
from perception.vlm.opinions import OpinionLedger


class SetAsideRemembered(py_trees.behaviour.Behaviour):
    """Sets aside, in the pattern's ledger, the places memory knows hold another object.

    Blackboard:
        none (the ledger is the pattern's, shared with its verify and select leaves).

    Parameters:
        memory: the spatial memory (``SpatialMemory.known_others``).
        ledger: the pattern's opinion ledger.
        query: the user's words.
        label: the detector class of the object.

    Returns:
        RUNNING always (kept beside perception); the places are set aside on the first tick of
        each run of the pattern (a new run forgets the ledger's candidates).
    """

    def __init__(self, memory: SpatialMemory, ledger: OpinionLedger, query: str, label: str,
                 name: str = "SetAsideRemembered") -> None:
        super().__init__(name=name)
        self.memory = memory
        self.ledger = ledger
        self.query = query
        self.label = label
        self._places: Optional[list[tuple[float, float, float]]] = None
        self._applied = False

    def new_run(self) -> None:
        self._applied = False

    def update(self) -> py_trees.common.Status:
        if not self._applied:
            if self._places is None:  # read once a mission: memory does not change its mind mid-run
                try:
                    self._places = self.memory.known_others(self.query, self.label)
                except MemoryFileError as error:
                    self._places = []
                    self.feedback_message = f"memory unreadable ({error}); nothing set aside"
            for point in self._places:
                self.ledger.set_aside(None, point)
            self._applied = True
            if self._places:
                self.feedback_message = f"{len(self._places)} places memory knows hold something else: looked at last"
        return py_trees.common.Status.RUNNING

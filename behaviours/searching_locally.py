"""SearchingLocally?: whether a memory-first mission is searching at the remembered place.

Why: a pattern's explore step differs by run — go to the remembered place and look there,
or scan and move everywhere — and the one tree holds both; this condition picks the branch
(``trees.memory.explore_near_first``).
"""

from __future__ import annotations

import py_trees

from behaviours import keys


class SearchingLocally(py_trees.behaviour.Behaviour):
    """SUCCESS while ``/local_search`` is set (``LocalSearchFirst`` sets it for the local run).

    Blackboard:
        reads ``/local_search``.

    Returns:
        SUCCESS during a local search, FAILURE otherwise.
    """

    def __init__(self, name: str = "SearchingLocally?") -> None:
        super().__init__(name=name)
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.LOCAL_SEARCH)

    def update(self) -> py_trees.common.Status:
        local = keys.read(self.blackboard, keys.LOCAL_SEARCH) is not None
        return py_trees.common.Status.SUCCESS if local else py_trees.common.Status.FAILURE

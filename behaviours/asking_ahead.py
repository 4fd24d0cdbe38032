"""AskingAhead?: is a question about the candidate already out (``behaviours.ask_ahead``)?

Why: while :class:`behaviours.ask_ahead.AskAhead` waits for the VLM's answer about the
candidate at a remembered place, the candidate check must neither stop the robot nor ask the
same question a second time.
"""

from __future__ import annotations

import py_trees

from behaviours import keys


class AskingAhead(py_trees.behaviour.Behaviour):
    """SUCCESS while ``/asking_ahead`` is True.

    Blackboard:
        reads ``/asking_ahead``.

    Returns:
        SUCCESS while a question asked ahead is pending, FAILURE otherwise.
    """

    def __init__(self, name: str = "AskingAhead?") -> None:
        super().__init__(name=name)
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.ASKING_AHEAD)

    def update(self) -> py_trees.common.Status:
        pending = bool(keys.read(self.blackboard, keys.ASKING_AHEAD, False))
        return py_trees.common.Status.SUCCESS if pending else py_trees.common.Status.FAILURE

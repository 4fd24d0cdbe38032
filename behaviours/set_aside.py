"""SetAsideSighting: give up on the VLM's sighting after the looks the pattern allows it.

Why: a candidate looked at from every place the robot could reach without a verdict (backing
off into a wall gives no new viewpoint, and a model asked again from one place says the same
thing) would otherwise hold the robot beside it until the budget ends; the issue's rule is
that a reached candidate is judged within a bounded number of views. It is set aside in the
pattern's opinion ledger, whose judged places the locate leaf then holds against it, so the
sighting is dropped and the search above takes over.
"""

from __future__ import annotations

import py_trees

from behaviours import keys
from perception.vlm.opinions import OpinionLedger


class SetAsideSighting(py_trees.behaviour.Behaviour):
    """Sets the VLM sighting's candidate aside undecided in the pattern's ledger.

    Blackboard:
        reads ``/vlm_sighting``.

    Parameters:
        ledger: the pattern's opinion ledger (shared with the verify and locate leaves).

    Returns:
        RUNNING: the sighting is set aside and the locate leaf drops it on the next tick, so
        the search above pre-empts this branch (FAILURE when there is no sighting with a
        world point to set aside: nothing to give up on).
    """

    def __init__(self, ledger: OpinionLedger, name: str = "SetAsideSighting") -> None:
        super().__init__(name=name)
        self.ledger = ledger
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.VLM_SIGHTING)

    def update(self) -> py_trees.common.Status:
        sighting = keys.read(self.blackboard, keys.VLM_SIGHTING)
        if sighting is None or sighting.world_point is None:
            self.feedback_message = "no sighting to set aside"
            return py_trees.common.Status.FAILURE
        self.ledger.set_aside(None, sighting.world_point)
        x, y = sighting.world_point[0], sighting.world_point[1]
        self.feedback_message = f"set aside undecided at ({x:.2f}, {y:.2f}); searching on"
        return py_trees.common.Status.RUNNING

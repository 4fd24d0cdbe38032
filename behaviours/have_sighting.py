"""HaveSighting: is there a grounded VLM sighting with a world point?

Why a condition: the sighting is what a detector-less mission drives to; asked first, it
pre-empts exploring as soon as the VLM has placed the object.
"""

from __future__ import annotations

import py_trees

from behaviours import keys


class HaveSighting(py_trees.behaviour.Behaviour):
    """SUCCESS while a grounded VLM sighting with a world point exists.

    Blackboard:
        reads ``/vlm_sighting``.

    Parameters:
        none.

    Returns:
        SUCCESS while ``/vlm_sighting`` holds a sighting with a world point, else FAILURE.
    """

    def __init__(self, name: str = "HaveSighting?") -> None:
        super().__init__(name=name)
        self.blackboard = self.attach_blackboard_client(name=name)
        keys.register(self.blackboard, keys.VLM_SIGHTING)

    def update(self) -> py_trees.common.Status:
        sighting = keys.read(self.blackboard, keys.VLM_SIGHTING)
        ok = sighting is not None and sighting.world_point is not None
        return py_trees.common.Status.SUCCESS if ok else py_trees.common.Status.FAILURE

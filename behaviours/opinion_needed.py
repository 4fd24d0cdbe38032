"""OpinionNeeded: is the target still undecided, and would a question from here help?

Why a condition: asking the VLM again from a viewpoint it already judged buys nothing (see
``perception.vlm.opinions``), so the tree asks this first and either verifies now or goes
elsewhere first.
"""

from __future__ import annotations

import py_trees

from behaviours import keys
from perception.vlm.opinions import OpinionLedger
from perception.vlm.subject import NoSubject, current_subject
from robot_api.robot import Robot


class OpinionNeeded(py_trees.behaviour.Behaviour):
    """Whether the target is still undecided, and whether a question from here would help.

    Blackboard:
        reads ``/target_track`` (or ``/vlm_sighting``).

    Parameters:
        robot: the robot (its current frame and camera pose).
        ledger: the mission's opinions.
        votes: as the deciding :class:`VerifyTarget`'s.
        votes_to_reject: as the deciding :class:`VerifyTarget`'s.
        here: True: SUCCESS when undecided and the current viewpoint is new (ask now);
            False: SUCCESS when undecided and an opinion already came from here (go
            elsewhere first).
        source: ``"track"`` or ``"sighting"``, as :class:`VerifyTarget`'s.

    Returns:
        SUCCESS or FAILURE as above; FAILURE without a subject in the current frame.
    """

    def __init__(self, robot: Robot, ledger: OpinionLedger, votes: int = 1, votes_to_reject: int = 2,
                 here: bool = True, source: str = "track", name: str = "") -> None:
        super().__init__(name=name or ("OpinionNeededHere?" if here else "NeedsAnotherViewpoint?"))
        self.robot = robot
        self.ledger = ledger
        self.votes, self.votes_to_reject = votes, votes_to_reject
        self.here = here
        self.source = source
        self.blackboard = self.attach_blackboard_client(name=self.name)
        keys.register(self.blackboard, keys.TARGET_TRACK)
        keys.register(self.blackboard, keys.VLM_SIGHTING)

    def update(self) -> py_trees.common.Status:
        track, sighting = keys.read(self.blackboard, keys.TARGET_TRACK), keys.read(self.blackboard, keys.VLM_SIGHTING)
        subject = current_subject(track, sighting, self.robot.observe(), self.source)
        if isinstance(subject, NoSubject):
            self.feedback_message = subject.note
            return py_trees.common.Status.FAILURE
        about, viewpoint = subject.about, subject.viewpoint
        opinions = self.ledger.opinions(about[0], about[2])
        yes, no = OpinionLedger.tally(opinions)
        if opinions and self.ledger.verdict(about[0], about[2], self.votes, self.votes_to_reject) is not None:
            self.feedback_message = f"decided ({yes} yes / {no} no)"
            return py_trees.common.Status.FAILURE
        new = self.ledger.is_new(opinions, viewpoint)
        self.feedback_message = f"{yes} yes / {no} no; {'new' if new else 'used'} viewpoint"
        return py_trees.common.Status.SUCCESS if new == self.here else py_trees.common.Status.FAILURE

"""Mission phases kept by a ``transitions`` state machine, and the leaves that read and change them.

Why: the adaptive pattern uses a different strategy per phase (VLM to search, YOLO to
approach, VLM to verify). Keeping the phase in an explicit state machine, rather than
implicitly in which branch of the tree is running, makes illegal jumps impossible (a
refused trigger is reported, never applied) and leaves a history that says how the mission
went.

States and triggers::

    search  --found-->     approach
    approach --lost-->     search
    approach --arrived-->  verify
    verify  --verified-->  done
    verify  --rejected-->  search
    any other --restart--> search    (a new run of the pattern: memory-first's full search)
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import Union

import py_trees
from transitions import Machine, MachineError

from behaviours import keys



class Phase(str, Enum):
    """A mission phase. A ``str`` enum: it compares equal to its name, so the state machine,
    the blackboard and a log read the same word, while code decides on the member."""

    SEARCH = "search"
    APPROACH = "approach"
    VERIFY = "verify"
    DONE = "done"

    def __str__(self) -> str:
        return self.value

    @property
    def title(self) -> str:
        """How a person reads it (``"Search"``)."""
        return self.value.capitalize()


class Trigger(str, Enum):
    """An event that may change the phase (see the table above)."""

    FOUND = "found"
    LOST = "lost"
    ARRIVED = "arrived"
    VERIFIED = "verified"
    REJECTED = "rejected"
    RESTART = "restart"

    def __str__(self) -> str:
        return self.value


PHASES = tuple(p.value for p in Phase)
TRIGGERS = (
    {"trigger": "found", "source": "search", "dest": "approach"},
    {"trigger": "lost", "source": "approach", "dest": "search"},
    {"trigger": "arrived", "source": "approach", "dest": "verify"},
    {"trigger": "verified", "source": "verify", "dest": "done"},
    {"trigger": "rejected", "source": "verify", "dest": "search"},
    {"trigger": "restart", "source": ["approach", "verify", "done"], "dest": "search"},
)


@dataclass(frozen=True)
class PhaseChange:
    """One entry of the phase history."""

    stamp: float
    trigger: Trigger
    source: Phase
    dest: Phase


class MissionPhases:
    """The phase state machine of one mission.

    Args:
        clock: the robot's clock, to stamp the history.
    """

    def __init__(self, clock) -> None:
        self.clock = clock
        self.history: list[PhaseChange] = []
        self.refused: list[tuple[float, str, str]] = []
        self.machine = Machine(model=self, states=list(PHASES), transitions=[dict(t) for t in TRIGGERS],
                               initial="search", auto_transitions=False, ignore_invalid_triggers=False)

    def new_run(self) -> None:
        """A new run of the pattern starts in the search phase (the history keeps the restart)."""
        if self.phase != Phase.SEARCH:
            self.fire(Trigger.RESTART)

    @property
    def phase(self) -> Phase:
        return Phase(self.state)  # type: ignore[attr-defined]

    def fire(self, trigger: Union[Trigger, str]) -> bool:
        """Applies ``trigger``; returns False (and records the refusal) when it is illegal now."""
        source = self.phase
        try:
            trigger = Trigger(trigger)
            if not self.trigger(trigger.value):  # type: ignore[attr-defined]
                raise MachineError(f"{trigger} not applied")
        except (MachineError, AttributeError, ValueError):
            self.refused.append((self.clock(), trigger, source))
            return False
        self.history.append(PhaseChange(self.clock(), trigger, source, self.phase))
        return True


class InPhase(py_trees.behaviour.Behaviour):
    """SUCCESS while the mission is in ``phase``.

    Parameters:
        phases: the mission's :class:`MissionPhases`.
        phase: a :class:`Phase` (or its name).
    """

    def __init__(self, phases: MissionPhases, phase: Union[Phase, str], name: str = "") -> None:
        if phase not in PHASES:
            raise ValueError(f"unknown phase {phase!r} (known: {', '.join(PHASES)})")
        phase = Phase(phase)
        super().__init__(name=name or f"In{phase.title}?")
        self.phases = phases
        self.phase = phase

    def update(self) -> py_trees.common.Status:
        ok = self.phases.phase == self.phase
        return py_trees.common.Status.SUCCESS if ok else py_trees.common.Status.FAILURE


class PhaseTransition(py_trees.behaviour.Behaviour):
    """Fires a trigger on the phase machine and publishes the phase.

    Blackboard:
        writes ``/mission_phase``.

    Parameters:
        phases: the mission's :class:`MissionPhases`.
        trigger: a :class:`Trigger` (or its name).

    Returns:
        SUCCESS when applied, FAILURE when the machine refused it (an illegal transition).
    """

    def __init__(self, phases: MissionPhases, trigger: Union[Trigger, str], name: str = "") -> None:
        if trigger not in {t.value for t in Trigger}:
            raise ValueError(f"unknown trigger {trigger!r}")
        trigger = Trigger(trigger)
        super().__init__(name=name or f"Phase:{trigger}")
        self.phases = phases
        self.trigger = trigger
        self.blackboard = self.attach_blackboard_client(name=self.name)
        keys.register(self.blackboard, keys.MISSION_PHASE, write=True)

    def setup(self, **kwargs) -> None:
        self.blackboard.set(keys.MISSION_PHASE.name, self.phases.phase, overwrite=True)

    def new_run(self) -> None:
        # The machine has just started a new run (run_state.start_run resets it first).
        self.blackboard.set(keys.MISSION_PHASE.name, self.phases.phase, overwrite=True)

    def update(self) -> py_trees.common.Status:
        if self.phases.fire(self.trigger):
            self.blackboard.set(keys.MISSION_PHASE.name, self.phases.phase, overwrite=True)
            self.feedback_message = f"-> {self.phases.phase}"
            return py_trees.common.Status.SUCCESS
        self.feedback_message = f"refused {self.trigger} in {self.phases.phase}"
        return py_trees.common.Status.FAILURE

"""The velocity mux: the one component that calls the robot's ``command()``.

Why: a robot that moves on a mission tree, a commander's say-so and a joystick needs one
place that decides whose velocity reaches the motors, and that place must be the *only*
caller of ``command()``. Like ROS's twist_mux, every command source publishes twists to
its named input with a priority; the mux forwards the most important input that is still
publishing, and locks (an e-stop) silence inputs. Differences from twist_mux, on purpose:

* Priorities count the other way: **0 is the most important** (teleop 0, commander 1,
  mission 2).
* A lock of priority ``p`` silences every source of priority ``>= p`` (lower *or equal*
  importance): an e-stop at priority 0 silences the joystick too. twist_mux's locks only
  mask strictly lower priorities.
* When no source is active the mux forwards **zero**, rather than going quiet; a base that
  holds its last command (as :class:`sim.SimRobot` does) must not keep driving on it.
* Time is the **robot's clock** (``robot.now()``): a source is active while its latest
  twist is at most ``timeout_s`` (default 0.5 s) old in robot time, so simulated runs are
  deterministic and a paused simulation pauses the timeouts.

The mux wraps any object satisfying :class:`robot_api.robot.Robot` and satisfies it too:
``now``, ``observe`` and ``pose`` pass through, and its own ``command(twist)`` publishes to
the ``mission`` source (so code written against a bare robot still goes through it). Other
attributes of the wrapped robot (``step``, ``last_command``, ...) are reached through the
mux as well.

Leaves never call ``command()``: each takes a :class:`CommandSource` once, from
:func:`command_out`, and publishes to it. Handed the episode's mux, that is the mux's
``mission`` input; handed a bare robot (a unit test's double, a robot with no mux), it is a
private mux of its own in front of that robot, so the leaf works the same. That this module
is the only caller of ``.command(`` is checked by a test that reads every module's syntax tree.

Forwarding happens when the winning source publishes, when a lock changes, and on every
:meth:`VelocityMux.update` (the runner calls it once per tick so that a source falling
silent hands over, or the output drops to zero, without anyone publishing).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional, Sequence

from perception.params import require_finite, require_non_negative
from perception.types import Observation, Pose2D, Twist
from robot_api.robot import Robot

#: Robot seconds of silence after which a source is no longer active.
DEFAULT_TIMEOUT_S = 0.5


@dataclass(frozen=True)
class MuxSource:
    """One input of the mux.

    Args:
        name: the source's name (``teleop``, ``commander``, ``mission``).
        priority: 0 is the most important.
        timeout_s: robot seconds a twist stays valid; ``0`` never expires (use with care).
    """

    name: str
    priority: int
    timeout_s: float = DEFAULT_TIMEOUT_S

    def __post_init__(self) -> None:
        if not self.name:
            raise ValueError("a mux source needs a name")
        require_non_negative("priority", self.priority, "MuxSource")
        require_finite("timeout_s", self.timeout_s, "MuxSource")
        require_non_negative("timeout_s", self.timeout_s, "MuxSource")


@dataclass(frozen=True)
class MuxLock:
    """A lock (e-stop, pause) that silences sources of priority ``>= priority`` while engaged.

    Args:
        name: the lock's name (``estop``).
        priority: sources at this priority or less important are silenced.
        timeout_s: ``0``: engaged from :meth:`VelocityMux.engage` until :meth:`VelocityMux.release`.
            ``> 0``: a heartbeat lock, like twist_mux's: it must be *released* again (refreshed)
            at least this often, and a silent heartbeat engages it (the publisher died: stop).
    """

    name: str
    priority: int
    timeout_s: float = 0.0

    def __post_init__(self) -> None:
        if not self.name:
            raise ValueError("a mux lock needs a name")
        require_non_negative("priority", self.priority, "MuxLock")
        require_finite("timeout_s", self.timeout_s, "MuxLock")
        require_non_negative("timeout_s", self.timeout_s, "MuxLock")


#: The house's sources: the joystick always wins, then the commander, then the mission tree.
DEFAULT_SOURCES = (MuxSource("teleop", 0), MuxSource("commander", 1), MuxSource("mission", 2))
#: The house's locks: an e-stop above everything.
DEFAULT_LOCKS = (MuxLock("estop", 0),)
#: Attributes that belong to the mux itself (everything else the wrapped robot has is set on it).
_OWN_ATTRIBUTES = frozenset({"default_source", "forwarded", "switches"})
#: The source :meth:`VelocityMux.command` publishes to (what leaves reach through ``robot.command()``).
MISSION = "mission"


class VelocityMux:
    """Priorities, robot-clock timeouts and locks between command sources and one robot.

    Args:
        robot: the robot to drive (anything satisfying :class:`robot_api.robot.Robot`).
        sources: the inputs (names unique).
        locks: the locks (names unique).
        default_source: the source ``command(twist)`` publishes to.

    Attributes:
        forwarded: twists sent to the robot (a count, for figures).
        switches: ``(robot time, active source or None)`` each time the active source changed.
    """

    def __init__(self, robot: Robot, sources: Sequence[MuxSource] = DEFAULT_SOURCES,
                 locks: Sequence[MuxLock] = DEFAULT_LOCKS, default_source: str = MISSION) -> None:
        for kind, items in (("source", sources), ("lock", locks)):
            names = [i.name for i in items]
            if len(set(names)) != len(names):
                raise ValueError(f"duplicate mux {kind} names: {names}")
        self._robot = robot
        self._sources = {s.name: s for s in sources}
        self._locks = {lk.name: lk for lk in locks}
        if default_source not in self._sources:
            raise ValueError(f"default source {default_source!r} is not a source ({', '.join(self._sources)})")
        self.default_source = default_source
        self._twist: dict[str, Twist] = {}
        self._stamp: dict[str, float] = {}
        self._engaged: dict[str, bool] = {name: False for name in self._locks}
        self._refreshed: dict[str, Optional[float]] = {name: None for name in self._locks}
        self._active: Optional[str] = None
        self._output = Twist.zero()
        self.forwarded = 0
        self.switches: list[tuple[float, Optional[str]]] = []

    # ------------------------------------------------------------------ Robot protocol

    def now(self) -> float:
        return self._robot.now()

    def observe(self) -> Observation:
        return self._robot.observe()

    def pose(self) -> Pose2D:
        return self._robot.pose()

    def command(self, twist: Twist) -> None:
        """Publishes ``twist`` to the default (mission) source; the mux decides what moves."""
        self.publish(self.default_source, twist)

    def __getattr__(self, name: str) -> Any:
        # Only reached for attributes the mux lacks: the wrapped robot's extras (step, close, ...).
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(self._robot, name)

    def __setattr__(self, name: str, value: Any) -> None:
        # Settings of the wrapped robot (e.g. SimRobot.clock_start_s) go to it, not to a shadow on the mux.
        if name.startswith("_") or name in _OWN_ATTRIBUTES or not hasattr(self._robot, name):
            object.__setattr__(self, name, value)
        else:
            setattr(self._robot, name, value)

    @property
    def robot(self) -> Robot:
        """The wrapped robot."""
        return self._robot

    # ------------------------------------------------------------------ inputs

    def publish(self, source: str, twist: Twist) -> None:
        """A source publishes a twist: it is (again) active for its timeout, in robot time.

        Raises:
            KeyError: for a source the mux does not have.
        """
        if source not in self._sources:
            raise KeyError(f"unknown mux source {source!r} (known: {', '.join(self._sources)})")
        self._twist[source] = twist
        self._stamp[source] = self._robot.now()
        self.update()

    def engage(self, lock: str) -> None:
        """Engages a lock (e.g. presses the e-stop); the output drops at once if it silences the winner."""
        self._check_lock(lock)
        self._engaged[lock] = True
        self.update()

    def release(self, lock: str) -> None:
        """Releases a lock (for a heartbeat lock: refreshes it)."""
        self._check_lock(lock)
        self._engaged[lock] = False
        self._refreshed[lock] = self._robot.now()
        self.update()

    def _check_lock(self, lock: str) -> None:
        if lock not in self._locks:
            raise KeyError(f"unknown mux lock {lock!r} (known: {', '.join(self._locks) or 'none'})")

    # ------------------------------------------------------------------ state

    def lock_engaged(self, lock: str) -> bool:
        """Whether a lock silences its sources now (a silent heartbeat lock counts as engaged)."""
        self._check_lock(lock)
        spec = self._locks[lock]
        if self._engaged[lock]:
            return True
        if spec.timeout_s > 0:
            last = self._refreshed[lock]
            return last is None or self._robot.now() - last > spec.timeout_s
        return False

    def lock_priority(self) -> Optional[int]:
        """The most important engaged lock's priority, or ``None`` when none is engaged."""
        engaged = [self._locks[n].priority for n in self._locks if self.lock_engaged(n)]
        return min(engaged) if engaged else None

    def is_live(self, source: str) -> bool:
        """Whether a source has published within its timeout (robot time), locks aside."""
        spec = self._sources[source]
        if source not in self._stamp:
            return False
        return spec.timeout_s == 0 or self._robot.now() - self._stamp[source] <= spec.timeout_s + 1e-9

    def select(self) -> Optional[str]:
        """The source that should drive now: the most important live one not silenced by a lock."""
        lock = self.lock_priority()
        best: Optional[MuxSource] = None
        for spec in self._sources.values():
            if not self.is_live(spec.name) or (lock is not None and spec.priority >= lock):
                continue
            if best is None or spec.priority < best.priority:
                best = spec
        return None if best is None else best.name

    @property
    def active(self) -> Optional[str]:
        """The source whose twist the robot got last (``None``: the output is zero)."""
        return self._active

    @property
    def output(self) -> Twist:
        """The twist the robot got last."""
        return self._output

    def status(self) -> dict:
        """What the text view, the trace and the summary show."""
        return {"active": self._active, "output": [self._output.vx, self._output.wz],
                "locks": sorted(n for n in self._locks if self.lock_engaged(n)),
                "live": sorted(n for n in self._sources if self.is_live(n))}

    # ------------------------------------------------------------------ the output

    def update(self) -> Twist:
        """Re-selects and forwards: the winner's latest twist, or zero. Call once per tick.

        Returns:
            The twist sent to the robot.
        """
        winner = self.select()
        twist = self._twist[winner] if winner is not None else Twist.zero()
        if winner != self._active:
            self.switches.append((self._robot.now(), winner))
        self._active = winner
        self._output = twist
        self._robot.command(twist)
        self.forwarded += 1
        return twist


class CommandSource:
    """One named input of a mux, as a driving leaf holds it: ``publish(twist)`` and nothing else.

    Args:
        mux: the mux.
        name: the source to publish to.
    """

    def __init__(self, mux: VelocityMux, name: str = MISSION) -> None:
        if name not in mux._sources:
            raise KeyError(f"unknown mux source {name!r} (known: {', '.join(mux._sources)})")
        self.mux = mux
        self.name = name

    def publish(self, twist: Twist) -> None:
        """Publishes ``twist`` to this source; the mux decides whether it moves the robot."""
        self.mux.publish(self.name, twist)


def command_out(robot: Robot, source: str = MISSION) -> CommandSource:
    """The source a leaf publishes its twists to.

    Args:
        robot: the robot the leaf was given: a :class:`VelocityMux` (the episode's) or a bare
            robot, which gets a mux of its own (its only input is ``source``'s default one).
        source: the mux input (``mission`` for tree leaves).

    Returns:
        A :class:`CommandSource`.
    """
    mux = robot if isinstance(robot, VelocityMux) else VelocityMux(robot)
    return CommandSource(mux, source)

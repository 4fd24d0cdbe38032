"""The text view of a running mission: the tree with statuses, the phase, key blackboard values.

Why: a person watching a mission wants to see *what the robot is doing and why* at a glance.
py_trees' unicode tree shows every node's status; on top of it this adds the mission phase
(which of Search / Approach / Verify is active, as the mission object says; never guessed
from node names), whose velocity reaches the motors (the
velocity mux's active source: a joystick that took over, an e-stop holding the robot), and
the few blackboard values that explain the robot's choices (what it detects, what it
tracks, where it is heading).
"""

from __future__ import annotations

from typing import Any, Iterable, Mapping, Optional, Union

import py_trees

from behaviours import keys
from trees.mission import Mission, as_mission


def mission_phase(tree: Union[Mission, py_trees.behaviour.Behaviour]) -> str:
    """The active phase: the last of the mission's stage subtrees that is RUNNING, else the outcome.

    The mission says which subtrees carry out each phase (:attr:`Mission.stages`); a search
    that has its target is SUCCESS while the approach runs, and the approach comes after the
    search in the tree, so the later RUNNING stage wins.

    Args:
        tree: the mission (or a root built into one; a bare root has no stages).

    Returns:
        ``"Search"``, ``"Approach"``, ``"Verify"``, ``"succeeded"``, ``"failed"`` or ``"idle"``.
    """
    mission = as_mission(tree)
    root = mission.root
    if root.status == py_trees.common.Status.SUCCESS:
        return "succeeded"
    if root.status == py_trees.common.Status.FAILURE:
        return "failed"
    stage_of = {id(node): phase for phase, nodes in mission.stages.items() for node in nodes}
    phase = "idle"
    for node in root.iterate():
        if id(node) in stage_of and node.status == py_trees.common.Status.RUNNING:
            phase = stage_of[id(node)].title
    return phase


def _format(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, tuple) and value and hasattr(value[0], "label"):
        counts: dict[str, int] = {}
        for det in value:
            counts[det.label] = counts.get(det.label, 0) + 1
        return ", ".join(f"{n} x {label}" for label, n in sorted(counts.items()))
    if hasattr(value, "box") and hasattr(value, "hits"):
        b = value.box
        where = ""
        if value.world_point is not None:
            where = f" at ({value.world_point[0]:+.2f}, {value.world_point[1]:+.2f}) m"
        return (f"{value.label} box=({b.x1:.0f},{b.y1:.0f},{b.x2:.0f},{b.y2:.0f}) hits={value.hits} "
                f"seen t={value.last_seen:.1f}s{where}")
    if hasattr(value, "match") and hasattr(value, "confidence"):
        word = "yes" if value.match else "no"
        return f"{word} ({value.confidence:.2f}) \"{value.reason}\" track #{value.track_id} t={value.stamp:.1f}s"
    if hasattr(value, "description") and hasattr(value, "box"):
        where = "" if value.world_point is None else f" at ({value.world_point[0]:+.2f}, {value.world_point[1]:+.2f}) m"
        return f"{value.description} in frame t={value.stamp:.1f}s{where}"
    if hasattr(value, "stamp") and hasattr(value, "camera_pose"):
        return f"frame t={value.stamp:.1f}s"
    if isinstance(value, tuple) and len(value) == 2 and isinstance(value[0], int) and isinstance(value[1], tuple):
        return f"#{value[0]} ({value[1][0]:+.1f}, {value[1][1]:+.1f})"
    if hasattr(value, "consecutive") and hasattr(value, "first_error"):
        if not value.errors:
            return "ok"
        return f"{value.errors} error(s), {value.consecutive} in a row; first: {value.first_error}"
    if isinstance(value, tuple) and value and all(hasattr(o, "id") and hasattr(o, "position") for o in value):
        return ", ".join(f"#{o.id} ({o.position[0]:+.2f}, {o.position[1]:+.2f})" for o in value)
    if isinstance(value, tuple) and value and all(isinstance(i, int) for i in value):
        return ", ".join(f"#{i}" for i in value)
    if isinstance(value, tuple) and all(isinstance(p, tuple) and len(p) == 3 for p in value):
        return ", ".join(f"({p[0]:+.2f}, {p[1]:+.2f})" for p in value) if value else "none"
    return str(value)


_UNSET = object()


def blackboard_values(declared: Iterable[keys.Key] = keys.ALL_KEYS) -> dict[str, str]:
    """The declared keys' current values, formatted (keys not yet written are left out)."""
    values = ((key, keys.peek(key, _UNSET)) for key in declared)
    return {key.name: _format(value) for key, value in values if value is not _UNSET}


def mux_line(mux: Any) -> str:
    """The mux's state in one line: the active source, the live ones, the engaged locks.

    Args:
        mux: a :class:`robot_api.mux.VelocityMux` (anything with its ``status()``).
    """
    status = mux.status()
    vx, wz = status["output"]
    active = status["active"] or "none (zero)"
    locks = ", ".join(status["locks"]) or "none"
    live = ", ".join(status["live"]) or "none"
    return f"mux: {active}  out=({vx:+.2f} m/s, {wz:+.2f} rad/s)  live: {live}  locks: {locks}"


def render_status(tree: Union[Mission, py_trees.behaviour.Behaviour], header: str = "",
                  extra: Optional[Mapping[str, str]] = None, phase: Optional[str] = None, mux: Any = None) -> str:
    """The whole text view.

    Args:
        tree: the mission, or its root (the mission it was built into is found from it).
        header: a first line (e.g. tick count and robot time).
        extra: more ``name: value`` lines (e.g. the robot's pose and command).
        phase: the phase to show; default the mission's phase machine while it runs, else
            :func:`mission_phase`.
        mux: the velocity mux (anything with a ``status()``) whose line is shown under the
            phase; default the mission's (``Mission.mux``, set by the episode).

    Returns:
        Multi-line text.
    """
    mission = as_mission(tree)
    root = mission.root
    lines = [header] if header else []
    if phase is None and mission.phases is not None and root.status == py_trees.common.Status.RUNNING:
        phase = f"{mission.phases.phase} (state machine)"
    lines.append(f"phase: {phase or mission_phase(mission)}")
    mux = mission.mux if mux is None else mux
    if mux is not None:
        lines.append(mux_line(mux))
    lines.append(py_trees.display.unicode_tree(root, show_status=True).rstrip())
    values = blackboard_values()
    if extra:
        values.update(extra)
    if values:
        width = max(len(k) for k in values)
        lines.extend(f"  {k.ljust(width)}  {v}" for k, v in values.items())
    return "\n".join(lines)

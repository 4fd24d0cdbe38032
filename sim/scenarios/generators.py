"""Seeded scenario layouts: random "find the <colour> ball" worlds and later visits of a world.

Why: benchmarks and generalisation tests need many worlds no one wrote by hand, and spatial
memory needs the same world visited again (the robot elsewhere, or the goal moved). Every
layout comes from a seeded generator, so a seed names one world (SIMULATION).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Sequence

from sim.scenarios.schema import Scenario, ScenarioError
from sim.scenarios.validate import scenario_from_dict


def _ball(name: str, x: float, y: float, color: str = "red") -> dict:
    return {"name": name, "class": "sports ball", "color": color, "x": x, "y": y}


def seeded_colour_scenario(seed: int, with_goal: bool = True) -> Scenario:
    """A random "find the <colour> ball" world: the goal ball (unless ``with_goal`` is False)
    in a seeded colour, one to three balls of other colours, a few other objects and maybe a
    crate, the robot anywhere. The query names the goal's colour.

    Used by the pattern benchmark and the generalisation tests; layouts never repeat a named one.
    """
    import numpy as np

    rng = np.random.default_rng(10_000 + seed)
    placed: list[tuple[float, float]] = []

    def free_spot(margin: float) -> tuple[float, float]:
        for _ in range(200):
            x, y = (float(v) for v in rng.uniform(-4.2, 4.2, size=2))
            if all(math.hypot(x - px, y - py) > margin for px, py in placed):
                placed.append((x, y))
                return x, y
        raise ScenarioError("could not place an object")  # pragma: no cover - 200 tries in 80 m^2

    robot_x, robot_y = free_spot(1.0)
    objects = []
    obstacles = []
    if rng.random() < 0.5:
        cx, cy = free_spot(1.6)
        obstacles.append({"name": "crate", "x": cx, "y": cy,
                          "size": [float(rng.uniform(0.6, 1.2)), float(rng.uniform(0.6, 1.6)), 0.9]})
    palette = ["red", "blue", "green", "yellow", "purple", "orange", "white"]
    target = palette[int(rng.integers(len(palette)))]
    if with_goal:
        x, y = free_spot(1.2)
        objects.append(_ball(target, x, y, target))
    others = [c for c in palette if c != target]
    rng.shuffle(others)
    for colour in others[:int(rng.integers(1, 4))]:
        x, y = free_spot(1.2)
        objects.append(_ball(colour, x, y, colour))
    for cls, colour in (("bottle", "green"), ("cup", "white"), ("suitcase", "brown")):
        if rng.random() < 0.7:
            x, y = free_spot(0.8)
            objects.append({"name": cls, "class": cls, "color": colour, "x": x, "y": y})
    return scenario_from_dict({
        "name": f"colour_seed_{seed}" + ("" if with_goal else "_nogoal"),
        "description": "seeded layout for the pattern benchmark",
        "robot": {"x": robot_x, "y": robot_y, "yaw_deg": float(rng.uniform(-180, 180))},
        "objects": objects, "obstacles": obstacles,
        "goal": target if with_goal else None, "query": f"{target} ball", "time_limit_s": 180.0,
    })


# --------------------------------------------------------------------------- later visits (spatial memory)

def _free_spots(scenario: Scenario, rng, margin: float, away_from: Sequence[tuple[float, float]] = (),
                away_m: float = 0.0) -> tuple[float, float]:
    half_x, half_y = 0.5 * scenario.arena[0] - 0.8, 0.5 * scenario.arena[1] - 0.8
    taken = [(o.x, o.y, margin) for o in scenario.objects]
    taken += [(o.x, o.y, margin + 0.5 * math.hypot(o.size[0], o.size[1])) for o in scenario.obstacles]
    for _ in range(500):
        x, y = float(rng.uniform(-half_x, half_x)), float(rng.uniform(-half_y, half_y))
        if all(math.hypot(x - tx, y - ty) > m for tx, ty, m in taken) and \
                all(math.hypot(x - ax, y - ay) > away_m for ax, ay in away_from):
            return x, y
    raise ScenarioError(f"{scenario.name}: no free spot for a later visit")


def revisit(scenario: Scenario, seed: int, min_move_m: float = 3.0) -> Scenario:
    """The same world visited again later, the robot starting elsewhere (seeded pose).

    Args:
        scenario: the world of the first visit.
        seed: picks the new start pose.
        min_move_m: the new start is at least this far from the old one.

    Returns:
        The scenario with a new robot pose (and ``_revisit`` in its name).
    """
    import numpy as np

    rng = np.random.default_rng(20_000 + seed)
    x, y = _free_spots(scenario, rng, 1.0, [scenario.robot[:2]], min_move_m)
    return replace(scenario, name=f"{scenario.name}_revisit", robot=(x, y, float(rng.uniform(-180.0, 180.0))))


def goal_moved(scenario: Scenario, seed: int, min_move_m: float = 3.0) -> Scenario:
    """The same world after someone moved the goal object at least ``min_move_m`` (seeded place).

    Raises:
        ScenarioError: the scenario has no goal object.
    """
    import numpy as np

    goal = scenario.goal_object
    if goal is None:
        raise ScenarioError(f"{scenario.name} has no goal object to move")
    rng = np.random.default_rng(30_000 + seed)
    others = replace(scenario, objects=tuple(o for o in scenario.objects if o.name != goal.name))
    x, y = _free_spots(others, rng, 1.2, [(goal.x, goal.y), scenario.robot[:2]], min_move_m)
    moved = tuple(replace(o, x=x, y=y) if o.name == goal.name else o for o in scenario.objects)
    return replace(scenario, name=f"{scenario.name}_moved", objects=moved)

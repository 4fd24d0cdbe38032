"""Scenarios: the named test worlds, and the same thing loaded from a YAML or JSON file.

Why: a scenario test must say, in one place, where the robot starts, what stands in the
world, which object is the goal and what counts as reaching it. The registry holds the
named scenarios the test suite runs, each a YAML file in ``sim/worlds/`` read by the same
loader as a user's file; a file with the same fields lets a user add their own without
code. All of it is SIMULATION configuration.

File schema (YAML or JSON; every field but ``name`` and ``objects`` has a default)::

    name: my_scenario                # str, required
    description: "..."               # str
    arena: {width: 10.0, depth: 10.0}  # metres, walls enclose [-w/2, w/2] x [-d/2, d/2]
    robot: {x: 0.0, y: 0.0, yaw_deg: 0.0}
    objects:                         # list, required (may be empty)
      - name: ball                   # unique str
        class: sports ball           # one of OBJECT_CLASSES (COCO names), or a kind no
                                     # detector knows (UNKNOWN_KINDS: fire extinguisher, traffic cone)
        color: red                   # a name in COLORS, or [r, g, b] in [0, 1]
        x: 2.0
        y: 0.5
        size: 1.0                    # optional scale factor of the class's default size
    obstacles:                       # static boxes that block motion and sight
      - {name: crate, x: 0.0, y: 0.0, size: [1.2, 1.6, 1.0], yaw_deg: 0.0, color: [0.6, 0.5, 0.4]}
    goal: ball                       # an object's name, or null when there is no goal
    query: red ball                  # optional: the user's words for the goal (VLM missions)
    success_radius_m: 1.0            # planar base-to-goal-centre distance that counts as reached
    time_limit_s: 180.0              # robot seconds the runner allows
    teleop:                          # scripted joystick input, robot seconds from the start
      - {t: 5.0, duration_s: 2.0, vx: 0.0, wz: 0.0}   # publishes at 10 Hz on the teleop source
    estop:                           # scripted e-stop presses (the mux's estop lock)
      - {t: 8.0, duration_s: 3.0}    # engaged for duration_s: every source silenced, robot still

Ranges (checked before any world is built; see the README's "Limits and guarantees"):
arena sides in [1, 200] m; the robot at least 0.4 m inside the walls; objects at least
0.1 m inside, and their footprints at least 0.3 m from the robot's start (the disc it sweeps
turning on the spot); the goal outside every obstacle's footprint; obstacles' footprints (turned by their yaw) inside the walls and at least
0.3 m from the robot's start; yaw within +/-3600 degrees; object size factor in (0, 20];
obstacle sides in (0, largest arena side], height in (0, 10] m; success radius in
(0, 1000] m; time limit in (0, 86400] s; teleop and e-stop ``t`` in [0, time limit],
``duration_s`` in (0, 86400], joystick ``vx`` in [-2, 2] m/s and ``wz`` in [-4, 4] rad/s (the
base clamps further); at most 200 objects, 200 obstacles, 200 teleop and 200 e-stop windows; names of
1-64 letters, digits, spaces, ``_``, ``.``, ``-``. Files are read within the limits of
:mod:`sim.scenario_file` (size, YAML nodes, aliases, nesting).

The package, one concept per module: :mod:`~sim.scenarios.schema` (the types, kinds,
colours, ranges and the file's JSON Schema), :mod:`~sim.scenarios.schema_errors` (a JSON
Schema error as one line, for scenario and suite files), :mod:`~sim.scenarios.validate` (a
mapping or a file to a checked :class:`Scenario`), :mod:`~sim.scenarios.registry` (the named worlds) and
:mod:`~sim.scenarios.generators` (seeded layouts and later visits). Import from
``sim.scenarios``.
"""

from __future__ import annotations

from sim.scenarios.generators import goal_moved, revisit, seeded_colour_scenario
from sim.scenarios.registry import (NAMED_WORLDS, WORLDS_DIR, get_scenario, register_scenario, scenario_definition,
                                    scenario_names)
from sim.scenarios.schema import (ARENA_RANGE_M, COLORS, MAX_ITEMS, MAX_TEXT_CHARS, MAX_YAW_DEG, NAME_PATTERN,
                                  OBJECT_CLASSES, OBJECT_SCALE_MAX, OBSTACLE_HEIGHT_MAX_M, ROBOT_RADIUS_M, SCENE_KINDS,
                                  SUCCESS_RADIUS_MAX_M, TELEOP_MAX_VX, TELEOP_MAX_WZ, TIME_LIMIT_MAX_S, UNKNOWN_KINDS,
                                  EStopSpec, ObjectSpec, ObstacleSpec, Scenario, ScenarioError, TeleopSpec)
from sim.scenarios.validate import load_scenario_file, scenario_from_dict

__all__ = [
    "ARENA_RANGE_M", "COLORS", "MAX_ITEMS", "MAX_TEXT_CHARS", "MAX_YAW_DEG", "NAME_PATTERN", "NAMED_WORLDS",
    "OBJECT_CLASSES", "OBJECT_SCALE_MAX", "OBSTACLE_HEIGHT_MAX_M", "ROBOT_RADIUS_M", "SCENE_KINDS",
    "SUCCESS_RADIUS_MAX_M", "TELEOP_MAX_VX", "TELEOP_MAX_WZ", "TIME_LIMIT_MAX_S", "UNKNOWN_KINDS", "WORLDS_DIR",
    "EStopSpec", "ObjectSpec", "ObstacleSpec", "Scenario", "ScenarioError", "TeleopSpec", "get_scenario",
    "goal_moved", "load_scenario_file", "register_scenario", "revisit", "scenario_definition",
    "scenario_from_dict", "scenario_names", "seeded_colour_scenario",
]

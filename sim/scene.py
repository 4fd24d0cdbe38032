"""The scene builder: a scenario spec in, MuJoCo MJCF text out (SIMULATION).

Why: scenarios are data, the world is MJCF. Generating the XML from the spec keeps every
test world consistent (same robot, camera, lighting, walls) and lets the dataset generator
make thousands of random worlds with the same code.

Naming contract with the rest of ``sim``: an object's geoms are named ``obj:<name>:<i>``,
obstacles ``obstacle:<name>``, walls ``wall:<i>``, the robot's geoms ``robot:<part>``. The
ground-truth detector and the dataset labeller map segmentation ids back to objects by
these names.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Optional

from sim.scenarios import SCENE_KINDS, ObjectSpec, ObstacleSpec, Scenario


@dataclass(frozen=True)
class RobotBody:
    """Geometry of the simulated base and its camera.

    Args:
        half_length: half the body length (x), metres.
        half_width: half the body width (y).
        body_z: height of the body's centre.
        camera_x: camera position ahead of the base centre.
        camera_z: camera height above the floor.
        camera_pitch_deg: downward tilt of the camera.
        fovy_deg: vertical field of view.
        mass: kg.
    """

    half_length: float = 0.25
    half_width: float = 0.15
    body_z: float = 0.17
    camera_x: float = 0.26
    camera_z: float = 0.35
    camera_pitch_deg: float = 10.0
    fovy_deg: float = 60.0
    mass: float = 15.0


@dataclass(frozen=True)
class Lighting:
    """Lighting of a scene (the dataset generator varies it)."""

    ambient: float = 0.35
    diffuse: float = 0.6
    direction: tuple[float, float, float] = (0.3, 0.2, -1.0)


def _f(values: Iterable[float]) -> str:
    return " ".join(f"{v:.6g}" for v in values)


#: The dark parts of an extinguisher (valve, handle, hose) and the cone's reflective band.
_DARK_RGBA = "0.06 0.06 0.07 1"
_BAND_RGBA = "0.86 0.86 0.86 1"


def _extinguisher_geoms(spec: ObjectSpec, r: float, hh: float) -> str:
    """A fire extinguisher from primitives, in its body's frame (origin on the floor): a
    cylinder body in the spec's colour with a rounded shoulder, a dark valve head and handle,
    and a dark hose running from the valve down the side."""
    n, rgba = spec.name, _f((*spec.color, 1.0))
    return (f'<geom name="obj:{n}:0" type="cylinder" size="{r:.6g} {hh:.6g}" pos="0 0 {hh:.6g}" rgba="{rgba}"/>'
            f'<geom name="obj:{n}:1" type="sphere" size="{0.98 * r:.6g}" pos="0 0 {2 * hh:.6g}" rgba="{rgba}"/>'
            f'<geom name="obj:{n}:2" type="cylinder" size="{0.3 * r:.6g} {0.12 * hh:.6g}" '
            f'pos="0 0 {2 * hh + 0.95 * r:.6g}" rgba="{_DARK_RGBA}"/>'
            f'<geom name="obj:{n}:3" type="box" size="{0.9 * r:.6g} {0.12 * r:.6g} {0.05 * hh:.6g}" '
            f'pos="{0.4 * r:.6g} 0 {2 * hh + 1.15 * r:.6g}" rgba="{_DARK_RGBA}"/>'
            f'<geom name="obj:{n}:4" type="capsule" size="{0.12 * r:.6g}" '
            f'fromto="{-0.3 * r:.6g} 0 {2 * hh + 0.9 * r:.6g} {-1.15 * r:.6g} 0 {0.9 * hh:.6g}" rgba="{_DARK_RGBA}"/>')


def _cone_geoms(spec: ObjectSpec, base_r: float, height: float, tiers: int = 6) -> str:
    """A traffic cone without a mesh: a flat square foot and a stack of cylinders narrowing
    upwards in the spec's colour, one of them a white reflective band."""
    n, rgba = spec.name, _f((*spec.color, 1.0))
    foot = 0.03 * height
    geoms = [f'<geom name="obj:{n}:0" type="box" size="{1.15 * base_r:.6g} {1.15 * base_r:.6g} {foot / 2:.6g}" '
             f'pos="0 0 {foot / 2:.6g}" rgba="{rgba}"/>']
    tier_h = (height - foot) / tiers
    for i in range(tiers):
        radius = base_r * (1.0 - 0.8 * (i + 0.5) / tiers)
        colour = _BAND_RGBA if i == tiers // 2 else rgba
        geoms.append(f'<geom name="obj:{n}:{i + 1}" type="cylinder" size="{radius:.6g} {tier_h / 2:.6g}" '
                     f'pos="0 0 {foot + (i + 0.5) * tier_h:.6g}" rgba="{colour}"/>')
    return "".join(geoms)


def _object_geoms(spec: ObjectSpec) -> str:
    cls = SCENE_KINDS[spec.cls]
    rgba = _f((*spec.color, 1.0))
    s = spec.size
    shape = cls["shape"]
    if shape in ("extinguisher", "cone"):
        a, b = cls["size"][0] * s, cls["size"][1] * s
        geoms = _extinguisher_geoms(spec, a, b) if shape == "extinguisher" else _cone_geoms(spec, a, b)
        return (f'<body name="obj:{spec.name}" pos="{_f((spec.x, spec.y, 0.0))}" '
                f'euler="0 0 {math.radians(spec.yaw_deg):.6g}">{geoms}</body>')
    if shape == "sphere":
        r = cls["size"][0] * s
        return (f'<body name="obj:{spec.name}" pos="{_f((spec.x, spec.y, r))}">'
                f'<geom name="obj:{spec.name}:0" type="sphere" size="{r:.6g}" rgba="{rgba}"/></body>')
    if shape == "cylinder":
        r, hh = cls["size"][0] * s, cls["size"][1] * s
        geoms = f'<geom name="obj:{spec.name}:0" type="cylinder" size="{r:.6g} {hh:.6g}" rgba="{rgba}"/>'
        if spec.cls == "bottle":
            # A neck and cap make a bottle read as a bottle, not a can.
            geoms += (f'<geom name="obj:{spec.name}:1" type="cylinder" size="{0.4 * r:.6g} {0.3 * hh:.6g}" '
                      f'pos="0 0 {1.3 * hh:.6g}" rgba="{rgba}"/>')
        elif spec.cls == "cup":
            # A handle on the side.
            geoms += (f'<geom name="obj:{spec.name}:1" type="box" size="{0.25 * r:.6g} {0.1 * r:.6g} {0.6 * hh:.6g}" '
                      f'pos="{1.15 * r:.6g} 0 0" rgba="{rgba}"/>')
        return (f'<body name="obj:{spec.name}" pos="{_f((spec.x, spec.y, hh))}" '
                f'euler="0 0 {math.radians(spec.yaw_deg):.6g}">{geoms}</body>')
    if shape == "box":
        hx, hy, hz = (c * s for c in cls["size"])
        handle = (f'<geom name="obj:{spec.name}:1" type="box" size="{0.35 * hx:.6g} {0.15 * hy:.6g} {0.12 * hz:.6g}" '
                  f'pos="0 0 {hz * 1.1:.6g}" rgba="0.1 0.1 0.1 1"/>')
        return (f'<body name="obj:{spec.name}" pos="{_f((spec.x, spec.y, hz))}" '
                f'euler="0 0 {math.radians(spec.yaw_deg):.6g}">'
                f'<geom name="obj:{spec.name}:0" type="box" size="{_f((hx, hy, hz))}" rgba="{rgba}"/>{handle}</body>')
    raise ValueError(f"unknown shape {shape!r}")


def _obstacle_geom(spec: ObstacleSpec) -> str:
    sx, sy, sz = (0.5 * c for c in spec.size)
    return (f'<geom name="obstacle:{spec.name}" type="box" size="{_f((sx, sy, sz))}" '
            f'pos="{_f((spec.x, spec.y, sz))}" euler="0 0 {math.radians(spec.yaw_deg):.6g}" '
            f'rgba="{_f((*spec.color, 1.0))}"/>')


def camera_xyaxes(pitch_deg: float) -> str:
    """MJCF ``xyaxes`` of a camera looking along the body's +x, tilted down by ``pitch_deg``."""
    p = math.radians(pitch_deg)
    return _f((0.0, -1.0, 0.0, math.sin(p), 0.0, math.cos(p)))


def build_mjcf(scenario: Scenario, body: RobotBody = RobotBody(), lighting: Lighting = Lighting(),
               floor_rgb: Optional[tuple[tuple[float, float, float], tuple[float, float, float]]] = None,
               wall_rgb: tuple[float, float, float] = (0.78, 0.76, 0.72), timestep: float = 0.005,
               max_width: int = 640, max_height: int = 480) -> str:
    """Builds the MJCF of a scenario's world.

    Args:
        scenario: the world to build.
        body: the robot's geometry and camera.
        lighting: ambient/diffuse light and the sun's direction.
        floor_rgb: the two colours of the floor's checker texture.
        wall_rgb: wall colour.
        timestep: physics step, seconds.
        max_width: offscreen framebuffer width (largest image that can be rendered).
        max_height: offscreen framebuffer height.

    Returns:
        The MJCF XML text.
    """
    width, depth = scenario.arena
    hw, hd = width / 2.0, depth / 2.0
    c1, c2 = floor_rgb or ((0.55, 0.55, 0.52), (0.45, 0.45, 0.43))
    amb, dif = lighting.ambient, lighting.diffuse
    # The robot's start pose is set through its joints (SimRobot), so the body sits at the origin
    # and the slide joints move along world x and y.
    wall_t, wall_h = 0.1, 0.6
    walls = [((0.0, hd + wall_t), (hw + 2 * wall_t, wall_t)), ((0.0, -hd - wall_t), (hw + 2 * wall_t, wall_t)),
             ((hw + wall_t, 0.0), (wall_t, hd)), ((-hw - wall_t, 0.0), (wall_t, hd))]
    wall_xml = "".join(
        f'<geom name="wall:{i}" type="box" size="{_f((sx, sy, wall_h))}" pos="{_f((x, y, wall_h))}" '
        f'rgba="{_f((*wall_rgb, 1.0))}"/>' for i, ((x, y), (sx, sy)) in enumerate(walls))
    objects_xml = "".join(_object_geoms(o) for o in scenario.objects)
    obstacles_xml = "".join(_obstacle_geom(o) for o in scenario.obstacles)
    b = body
    izz = b.mass * ((2 * b.half_length) ** 2 + (2 * b.half_width) ** 2) / 12.0
    return f"""<mujoco model="treehound_{scenario.name}">
  <compiler angle="radian"/>
  <option timestep="{timestep}" integrator="implicitfast"/>
  <visual>
    <global offwidth="{max_width}" offheight="{max_height}"/>
    <quality shadowsize="0" offsamples="0"/>
    <headlight ambient="{_f((amb, amb, amb))}" diffuse="{_f((dif * 0.5,) * 3)}" specular="0 0 0"/>
    <map znear="0.02" zfar="60"/>
  </visual>
  <statistic extent="1" center="0 0 0"/>
  <asset>
    <texture name="floor" type="2d" builtin="checker" rgb1="{_f(c1)}" rgb2="{_f(c2)}" width="256" height="256"/>
    <material name="floor" texture="floor" texrepeat="{width / 2:.6g} {depth / 2:.6g}"/>
  </asset>
  <worldbody>
    <light name="sun" directional="true" castshadow="false" pos="0 0 6" dir="{_f(lighting.direction)}"
           diffuse="{_f((dif,) * 3)}" specular="0.1 0.1 0.1"/>
    <geom name="floor" type="plane" size="{_f((hw + 1, hd + 1, 0.1))}" material="floor"/>
    {wall_xml}
    {obstacles_xml}
    {objects_xml}
    <body name="robot" pos="0 0 0">
      <joint name="robot_x" type="slide" axis="1 0 0" damping="0"/>
      <joint name="robot_y" type="slide" axis="0 1 0" damping="0"/>
      <joint name="robot_yaw" type="hinge" axis="0 0 1" damping="0"/>
      <inertial pos="0 0 {b.body_z}" mass="{b.mass}" diaginertia="{izz:.6g} {izz:.6g} {izz:.6g}"/>
      <geom name="robot:body" type="box" size="{_f((b.half_length, b.half_width, 0.08))}" pos="0 0 {b.body_z}"
            rgba="0.2 0.2 0.25 1" mass="0"/>
      <geom name="robot:head" type="box" size="0.05 0.08 0.04" pos="{b.camera_x - 0.05:.6g} 0 {b.camera_z:.6g}"
            rgba="0.15 0.15 0.15 1" mass="0" contype="0" conaffinity="0"/>
      <camera name="front" pos="{b.camera_x:.6g} 0 {b.camera_z:.6g}" xyaxes="{camera_xyaxes(b.camera_pitch_deg)}"
              fovy="{b.fovy_deg}"/>
    </body>
  </worldbody>
  <actuator>
    <velocity name="drive_x" joint="robot_x" kv="{20 * b.mass:.6g}" forcerange="-250 250" forcelimited="true"/>
    <velocity name="drive_y" joint="robot_y" kv="{20 * b.mass:.6g}" forcerange="-250 250" forcelimited="true"/>
    <velocity name="drive_yaw" joint="robot_yaw" kv="{25 * izz:.6g}" forcerange="-30 30" forcelimited="true"/>
  </actuator>
</mujoco>
"""

"""Foxglove messages of a run, built from plain values: stamps, poses, boxes, answers, the scene.

Why a module: the recorder decides *when* to write; what a message holds is a small pure
function of robot state, testable without a recording, and the same for any writer (a file
now, a live viewer later).
"""

from __future__ import annotations

import json
import math
from typing import Any, Mapping

import foxglove
import mujoco
import numpy as np
from foxglove import messages as fxm

from treehound.recording import topics

#: Geoms of the world (not of the robot) that the scene shows.
WORLD_PREFIXES = ("wall:", "obstacle:", "obj:")


def json_schema_channel(topic: str, context: foxglove.Context, properties: Mapping[str, Any]) -> foxglove.Channel:
    """A JSON channel whose schema is a JSON Schema named as in :data:`topics.SCHEMAS`."""
    schema = {"type": "object", "properties": dict(properties)}
    return foxglove.Channel(topic, schema=foxglove.Schema(name=topics.SCHEMAS[topic], encoding="jsonschema",
                                                          data=json.dumps(schema).encode()),
                            message_encoding="json", context=context)


def stamp(seconds: float) -> fxm.Timestamp:
    """A Foxglove timestamp of robot seconds."""
    ns = topics.to_ns(seconds)
    return fxm.Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def quaternion(matrix: np.ndarray) -> fxm.Quaternion:
    """A rotation matrix as a Foxglove quaternion."""
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(matrix, dtype=np.float64).reshape(9))
    return fxm.Quaternion(x=float(q[1]), y=float(q[2]), z=float(q[3]), w=float(q[0]))


def yaw_matrix(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def robot_transforms(now: float, x: float, y: float, yaw: float, camera: Any) -> fxm.FrameTransforms:
    """world -> base_link (the robot's 2-D pose) and, given ``(position, rotation)`` of the camera's
    optical frame in the world, base_link -> camera_optical, stamped at robot time ``now``."""
    base_rot = yaw_matrix(yaw)
    ts = stamp(now)
    transforms = [fxm.FrameTransform(timestamp=ts, parent_frame_id=topics.WORLD_FRAME, child_frame_id=topics.BASE_FRAME,
                                     translation=fxm.Vector3(x=x, y=y, z=0.0), rotation=quaternion(base_rot))]
    if camera is not None:
        rel_pos = base_rot.T @ (np.asarray(camera[0], dtype=np.float64) - np.array([x, y, 0.0]))
        rel_rot = base_rot.T @ np.asarray(camera[1], dtype=np.float64)
        transforms.append(fxm.FrameTransform(
            timestamp=ts, parent_frame_id=topics.BASE_FRAME, child_frame_id=topics.CAMERA_FRAME,
            translation=fxm.Vector3(x=float(rel_pos[0]), y=float(rel_pos[1]), z=float(rel_pos[2])),
            rotation=quaternion(rel_rot)))
    return fxm.FrameTransforms(transforms=transforms)


def box_points(x1: float, y1: float, x2: float, y2: float) -> list[fxm.Point2]:
    """A box's corners, for a LINE_LOOP points annotation."""
    return [fxm.Point2(x=x1, y=y1), fxm.Point2(x=x2, y=y1), fxm.Point2(x=x2, y=y2), fxm.Point2(x=x1, y=y2)]


def answer_record(answer: Any) -> dict[str, Any]:
    """A VLM answer (``LocateAnswer``, ``VerifyAnswer`` or ``DescribeAnswer``) as JSON: verdict, raw text, box."""
    record: dict[str, Any] = {"accepted": not answer.rejected, "rejected": answer.rejected, "text": answer.text}
    if hasattr(answer, "said"):
        record.update(colours=sorted(answer.said.colours), kind=answer.said.kind, hedged=answer.said.hedged)
    elif hasattr(answer, "found"):
        record.update(found=answer.found, label=answer.label,
                      box=None if answer.box is None else [answer.box.x1, answer.box.y1, answer.box.x2, answer.box.y2])
    else:
        record.update(match=answer.match, confidence=answer.confidence, reason=answer.reason)
    return record


def world_scene(robot: Any, now: float) -> fxm.SceneUpdate:
    """The world's walls, crates and objects and the robot's body as a scene at robot time ``now``.

    Args:
        robot: the simulated robot (its MuJoCo model and data, geom names and body size).
        now: robot seconds, the entities' stamp.
    """
    model, data = robot.model, robot.data
    ts = stamp(now)
    entities = []
    for geom, name in enumerate(robot.geom_names):
        if not name.startswith(WORLD_PREFIXES):
            continue
        gtype, size = int(model.geom_type[geom]), np.asarray(model.geom_size[geom], dtype=float)
        rgba = model.geom_rgba[geom]
        pose = fxm.Pose(position=fxm.Vector3(x=float(data.geom_xpos[geom][0]), y=float(data.geom_xpos[geom][1]),
                                             z=float(data.geom_xpos[geom][2])),
                        orientation=quaternion(np.asarray(data.geom_xmat[geom]).reshape(3, 3)))
        color = fxm.Color(r=float(rgba[0]), g=float(rgba[1]), b=float(rgba[2]), a=float(rgba[3]))
        shapes: dict[str, list] = {}
        if gtype == mujoco.mjtGeom.mjGEOM_BOX:
            shapes["cubes"] = [fxm.CubePrimitive(pose=pose, size=fxm.Vector3(x=2 * size[0], y=2 * size[1],
                                                                              z=2 * size[2]), color=color)]
        elif gtype in (mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_ELLIPSOID):
            d = 2 * float(size[0])
            shapes["spheres"] = [fxm.SpherePrimitive(pose=pose, size=fxm.Vector3(x=d, y=d, z=d), color=color)]
        elif gtype in (mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_CAPSULE):
            d, h = 2 * float(size[0]), 2 * float(size[1])
            shapes["cylinders"] = [fxm.CylinderPrimitive(pose=pose, size=fxm.Vector3(x=d, y=d, z=h),
                                                         bottom_scale=1.0, top_scale=1.0, color=color)]
        else:
            continue
        entities.append(fxm.SceneEntity(timestamp=ts, frame_id=topics.WORLD_FRAME, id=name,
                                        frame_locked=False, **shapes))
    body = robot.body
    entities.append(fxm.SceneEntity(timestamp=ts, frame_id=topics.BASE_FRAME, id="robot", frame_locked=True,
                                    cubes=[fxm.CubePrimitive(
                                        pose=fxm.Pose(position=fxm.Vector3(x=0.0, y=0.0, z=body.body_z),
                                                      orientation=fxm.Quaternion(w=1.0)),
                                        size=fxm.Vector3(x=2 * body.half_length, y=2 * body.half_width, z=0.16),
                                        color=fxm.Color(r=0.2, g=0.4, b=0.9, a=1.0))]))
    return fxm.SceneUpdate(entities=entities)

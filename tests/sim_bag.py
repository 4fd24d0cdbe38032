"""A ROS 2 bag made from frames the simulator renders, with the sim's truth beside them (SIMULATION).

Why: ``perceive`` tests need a real bag whose truth is known. The frames, depth, camera info,
odometry and mount are the sim robot's own, encoded with ``ros2.convert`` into this room's
message types; ``msg.serialize()`` is the CDR a ROS 2 bag stores, so rosbags' writer stores it
as a stock recorder would. The truth is each frame's objects, boxed from the segmentation
render by the rule the detector's held-out labels use (``sim.dataset.render_labelled``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from perception.types import Detection, Twist
from ros2 import convert
from ros2 import messages as m
from sim.dataset import CLASS_NAMES
from sim.robot import SimRobot
from sim.scenarios import get_scenario
from sim.truth_detector import boxes_from_segmentation, object_geoms

def typestore():
    """rosbags' Humble typestore with vision_msgs 4.1.1, as ``run --bag`` writes bags with."""
    from treehound.ros2_bag import bag_typestore

    return bag_typestore()


def write_sim_bag(path: Path, scenario: str = "ball_in_view", seconds: float = 8.0, camera_hz: float = 10.0,
                  storage: str = "mcap", depth: bool = True, wz: float = 0.25, extra_camera: bool = False,
                  truth: bool = True) -> dict:
    """Writes ``seconds`` of the sim robot turning slowly in place in ``scenario`` as a ROS 2 bag.

    Returns:
        ``{"frames": n, "truth_boxes": n}``.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer

    world = get_scenario(scenario)
    classes = {o.name: o.cls for o in world.objects if o.cls in CLASS_NAMES}
    store = typestore()
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    frames = boxes = 0
    with SimRobot(world, seed=0, depth_noise=0.0) as robot, Writer(path, version=9, storage_plugin=plugin) as writer:
        conns = {}

        def put(topic: str, message, stamp: float) -> None:
            cls = type(message)
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, m.ros_type_name(cls), typestore=store)
            writer.write(conns[topic], int(round(stamp * 1e9)), message.serialize())

        frame_id = "camera_optical_frame"
        put("/tf_static", m.TFMessage([convert.transform_stamped(robot.camera_on_base(), 0.0, "base_link", frame_id)]),
            0.0)
        geoms = object_geoms(robot.geom_names)
        steps = int(round(seconds * camera_hz))
        for _ in range(steps):
            robot.command(Twist(0.0, wz))
            robot.step(1.0 / camera_hz)
            now = robot.now()
            observation = robot.observe()
            rgb = observation.rgb
            put("/camera/image_raw/compressed", convert.encode_compressed(rgb, now, frame_id), now)
            if extra_camera:
                put("/camera2/image_raw", convert.encode_rgb(rgb, now, frame_id), now)
            if depth:
                put("/camera/depth/image_raw", convert.encode_depth(np.asarray(observation.depth, np.float32), now,
                                                                    frame_id), now)
            put("/camera/camera_info", convert.camera_info_from_intrinsics(robot.intrinsics, now, frame_id), now)
            put("/odom", convert.odometry_message(robot.pose(), robot.velocity(), now), now)
            put("/cmd_vel", convert.twist_message(Twist(0.0, wz)), now)
            if truth:
                found = boxes_from_segmentation(robot.segmentation(observation), geoms, 25, 5.0)
                dets = [Detection(box, classes[name], 1.0, "truth", name)
                        for name, (box, _) in sorted(found.items()) if name in classes]
                put("/truth/detections", convert.detections_message(dets, now, frame_id), now)
                boxes += len(dets)
            frames += 1
    return {"frames": frames, "truth_boxes": boxes}

"""What the tree sees, on ROS 2: detections, the target and the tree's status, every tick.

Why: on a robot, a person watches with ``ros2 topic echo`` and Foxglove, not with our text
view alone. Each tick publishes the detector's boxes as ``vision_msgs/Detection2DArray``, the
target's world point as ``geometry_msgs/PointStamped`` (in the odometry frame, only when the
target has one) and the tree as text (``std_msgs/String``, the same view ``treehound run``
prints). It reads the declared blackboard keys and never changes the run.
"""

from __future__ import annotations

from typing import Any, Callable, Optional

import py_trees

from behaviours import keys
from ros2 import convert, messages as msg
from ros2.link import DdsLink
from ros2.qos import DEFAULT
from trees.render import render_status

#: The frame the target's world point is given in (the odometry frame the robot's pose is in).
WORLD_FRAME = "odom"


class TreeTopics:
    """Publishes the tree's view on the robot config's output topics.

    Args:
        link: the robot's DDS link (its forbidden-topic guard applies).
        outputs: the config's ``outputs`` (``detections_topic``, ``target_topic``, ``status_topic``).
        clock: the robot clock, for the stamps.
    """

    def __init__(self, link: DdsLink, outputs: Any, clock: Callable[[], float]) -> None:
        self._clock = clock
        self._detections = link.writer(outputs.detections_topic, msg.Detection2DArray, DEFAULT)
        self._target = link.writer(outputs.target_topic, msg.PointStamped, DEFAULT)
        self._status = link.writer(outputs.status_topic, msg.String, DEFAULT)
        self._last_detections: Any = None
        self.published = 0

    def on_tick(self, tick: int, root: py_trees.behaviour.Behaviour) -> None:
        """Publishes this tick's view (new detections only when the detector ran)."""
        now = max(self._clock(), 0.0)
        detections = keys.peek(keys.DETECTIONS)
        observation = keys.peek(keys.OBSERVATION)
        if detections is not None and detections is not self._last_detections:
            stamp = observation.stamp if observation is not None else now
            self._detections.write(convert.detections_message(list(detections), stamp, "camera"))
            self._last_detections = detections
        track = keys.peek(keys.TARGET_TRACK)
        if track is not None and track.world_point is not None:
            self._target.write(convert.point_stamped(track.world_point, track.last_seen, WORLD_FRAME))
        self._status.write(msg.String(render_status(root, header=f"--- tick {tick}  t={now:.1f}s")))
        self.published += 1

    def chain(self, then: Optional[Callable[[int, py_trees.behaviour.Behaviour], None]]
              ) -> Callable[[int, py_trees.behaviour.Behaviour], None]:
        """An ``on_tick`` that publishes, then calls ``then``."""

        def on_tick(tick: int, root: py_trees.behaviour.Behaviour) -> None:
            self.on_tick(tick, root)
            if then is not None:
                then(tick, root)

        return on_tick

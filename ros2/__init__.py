"""A ROS 2 robot over DDS, without a ROS 2 installation.

Why: every robot this framework is meant for speaks ROS 2, and a mission tested in the
MuJoCo world should drive one unchanged. This room speaks ROS 2's wire conventions directly
through the Eclipse Cyclone DDS Python binding (whose wheel carries the C library): topics
``rt/<name>``, types ``<pkg>::msg::dds_::<Type>_``, CDR as ``rmw_cyclonedds_cpp`` writes it
and ROS 2's default QoS per kind of topic, so a stock ROS 2 node (with ``rmw_cyclonedds_cpp``)
exchanges messages with it with no bridge in between.

The binding is the optional extra ``treehound[ros2]``: importing ``ros2.messages`` (or any
module built on it) without it raises ``ImportError`` naming ``pip install 'treehound[ros2]'``.
This package itself imports nothing heavy, so the rest of the framework never needs DDS.

Floor: beside ``sim`` (two robots side by side); it may import ``trees``, ``behaviours``,
``robot_api`` and ``perception``, never ``sim`` or ``treehound``.
"""

#: What to run when the DDS binding is missing; every module that needs it says this.
INSTALL_HINT = "pip install 'treehound[ros2]'"

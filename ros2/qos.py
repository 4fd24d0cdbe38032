"""ROS 2's QoS profiles, topic names and domain id, as Cyclone DDS sees them.

Why: a ROS 2 node and a DDS endpoint only exchange data when their topic names, type names
and QoS are compatible, and every one of those is a convention of ROS 2's, not of DDS. This
module holds the conventions (read in rmw, rclcpp, tf2_ros and rmw_cyclonedds_cpp sources,
Humble and Jazzy alike) so the rest of the room never spells one out again:

* Profiles (``rmw/qos_profiles.h`` and the classes built on it): sensor data = best effort,
  keep last 5, volatile; default = reliable, keep last 10, volatile; clock (rclcpp
  ``ClockQoS``) = sensor data with keep last 1; ``/tf`` (tf2_ros ``DynamicBroadcasterQoS``)
  = reliable, keep last 100, volatile; ``/tf_static`` (``StaticBroadcasterQoS``) = reliable,
  transient local, keep last 1, and its listener (``StaticListenerQoS``) keep last 100.
* How rmw_cyclonedds_cpp maps a profile to DDS (``create_readwrite_qos`` in
  ``src/rmw_node.cpp``, alike in 1.3.4 for Humble and 2.2.2 for Jazzy): history and depth as given; reliable or best effort; volatile, or
  transient local with a durability service keeping the same history; liveliness automatic
  with an infinite lease; ``autodispose`` off on writers; and the sertype allows XCDR1 only,
  so every profile here asks for the XCDR1 data representation (a reader on the robot lists
  XCDR1 alone and would not match an XCDR2 writer).
* One deliberate difference: rmw blocks a reliable write for ever when Cyclone's writer
  history is full; ours gives up after ``RELIABLE_MAX_BLOCKING_NS`` (100 ms) so a stalled
  reader can never freeze the tick loop. The bound is not part of QoS matching.
* Matching is request-offered: a best-effort reader matches a reliable writer, a volatile
  reader a transient-local writer, never the other way round. So read another node's topic
  with the weakest profile that serves (sensor data for a camera, whatever QoS its driver
  offers) and write commands reliable (which every reader accepts).
* Topic ``/camera/image_raw`` is DDS topic ``rt/camera/image_raw`` (``ros_topic_prefix`` in
  ``src/demangle.cpp``); the domain is ``ROS_DOMAIN_ID`` (default 0), as rcl reads it.
"""

from __future__ import annotations

import os
import re
from typing import Mapping

from ros2 import INSTALL_HINT

try:
    from cyclonedds.qos import Policy, Qos
    from cyclonedds.util import duration
except ImportError as error:  # the optional extra is not installed
    raise ImportError(f"the ROS 2 robot needs the Cyclone DDS binding: {INSTALL_HINT}") from error


class InvalidTopicName(ValueError):
    """A name that is not a ROS 2 topic name this robot can put on the wire."""


class InvalidDomainId(ValueError):
    """A ``ROS_DOMAIN_ID`` that is not an integer in 0..232."""


#: How long a reliable write may wait for room in the writer's history (rmw: for ever).
RELIABLE_MAX_BLOCKING_NS = duration(milliseconds=100)
#: The largest domain id whose RTPS ports (7400 + 250 * id + ...) still fit in 16 bits.
MAX_DOMAIN_ID = 232
#: rmw's limit on a fully qualified topic name (255, less 8 reserved for prefixes).
MAX_TOPIC_NAME_LENGTH = 247

#: A Cyclone configuration that keeps all traffic on the loopback interface, with unicast
#: discovery to 127.0.0.1 (multicast is often off on ``lo``); set it as ``CYCLONEDDS_URI``
#: for tests, the bench and a one-laptop rehearsal. Up to 40 participants on one host.
LOOPBACK_CYCLONEDDS_URI = (
    "<CycloneDDS><Domain><General><Interfaces><NetworkInterface name=\"lo\"/></Interfaces>"
    "<AllowMulticast>false</AllowMulticast></General><Discovery><Peers>"
    "<Peer address=\"127.0.0.1\"/></Peers><ParticipantIndex>auto</ParticipantIndex>"
    "<MaxAutoParticipantIndex>40</MaxAutoParticipantIndex></Discovery></Domain></CycloneDDS>"
)


def make_qos(*, reliable: bool, depth: int, transient_local: bool = False) -> Qos:
    """A keep-last QoS as rmw_cyclonedds_cpp would make it from an rmw profile.

    Args:
        reliable: reliable delivery (else best effort).
        depth: how many samples the history keeps, at least 1.
        transient_local: late-joining readers get the kept samples (else volatile).

    Returns:
        The Cyclone ``Qos``, usable for a writer and a reader alike.

    Raises:
        ValueError: ``depth`` is not a positive integer.
    """
    if isinstance(depth, bool) or not isinstance(depth, int) or depth < 1:
        raise ValueError(f"QoS history depth must be a positive integer, got {depth!r}")
    history = Policy.History.KeepLast(depth)
    policies = [
        history,
        Policy.Reliability.Reliable(RELIABLE_MAX_BLOCKING_NS) if reliable else Policy.Reliability.BestEffort,
        Policy.Liveliness.Automatic(duration(infinite=True)),
        Policy.WriterDataLifecycle(autodispose=False),
        Policy.DataRepresentation(use_cdrv0_representation=True),
    ]
    if transient_local:
        # Cyclone keeps historical data by the durability service's history, not the
        # writer's; rmw_cyclonedds_cpp sets the one to the other, and so do we.
        policies += [Policy.Durability.TransientLocal,
                     Policy.DurabilityService(0, history, -1, -1, -1)]
    else:
        policies.append(Policy.Durability.Volatile)
    return Qos(*policies)


#: rmw_qos_profile_sensor_data: cameras, depth, camera info, odometry, detections read.
SENSOR_DATA = make_qos(reliable=False, depth=5)
#: rmw_qos_profile_default: commands, and what the tree publishes for people to watch.
DEFAULT = make_qos(reliable=True, depth=10)
#: rclcpp::ClockQoS: ``/clock``.
CLOCK = make_qos(reliable=False, depth=1)
#: tf2_ros::DynamicBroadcasterQoS (and DynamicListenerQoS): ``/tf``.
TF = make_qos(reliable=True, depth=100)
#: tf2_ros::StaticBroadcasterQoS: what a node writes on ``/tf_static``.
TF_STATIC = make_qos(reliable=True, depth=1, transient_local=True)
#: tf2_ros::StaticListenerQoS: how a node reads ``/tf_static`` (every broadcaster's latest).
TF_STATIC_LISTENER = make_qos(reliable=True, depth=100, transient_local=True)

_TOPIC_CHARS = re.compile(r"[A-Za-z0-9_/~{}]*")


def topic_name(ros_name: str) -> str:
    """The DDS topic name of a ROS 2 topic, as rmw_cyclonedds_cpp names it.

    A relative name (``camera/image_raw``) is taken in the root namespace, as a node in
    ``/`` would expand it. Names still holding substitutions (``~``, ``{node}``) are refused:
    they are valid only before a node expands them, and this robot has no node to do it.

    Args:
        ros_name: a ROS 2 topic name, e.g. ``/camera/image_raw/compressed``.

    Returns:
        ``"rt/<name without its leading slash>"``, e.g. ``"rt/camera/image_raw/compressed"``.

    Raises:
        InvalidTopicName: the name is empty, does not start with ``/`` or a letter, holds a
            character outside ``[A-Za-z0-9_/]``, a substitution, ``//``, a token starting with
            a digit, a trailing ``/``, or is longer than rmw allows.
    """
    if not isinstance(ros_name, str):
        raise InvalidTopicName(f"a topic name must be a string, got {ros_name!r}")
    if not ros_name:
        raise InvalidTopicName("a topic name must not be empty")
    if not _TOPIC_CHARS.fullmatch(ros_name):
        bad = next(ch for ch in ros_name if not _TOPIC_CHARS.fullmatch(ch))
        raise InvalidTopicName(f"topic name {ros_name!r} holds {bad!r}; only letters, digits, '_' and '/' may appear")
    if any(ch in ros_name for ch in "~{}"):
        raise InvalidTopicName(f"topic name {ros_name!r} holds a substitution ('~' or '{{...}}'); "
                               "give the expanded name, e.g. '/camera/image_raw'")
    if not (ros_name[0] == "/" or ros_name[0].isalpha()):
        raise InvalidTopicName(f"topic name {ros_name!r} must start with '/' or a letter")
    if ros_name.endswith("/"):
        raise InvalidTopicName(f"topic name {ros_name!r} must not end with '/'")
    if "//" in ros_name:
        raise InvalidTopicName(f"topic name {ros_name!r} must not hold '//'")
    full = ros_name if ros_name.startswith("/") else "/" + ros_name
    if any(token[:1].isdigit() for token in full.split("/")):
        raise InvalidTopicName(f"topic name {ros_name!r} has a part that starts with a digit")
    if len(full) > MAX_TOPIC_NAME_LENGTH:
        raise InvalidTopicName(f"topic name {ros_name!r} is {len(full)} characters, more than "
                               f"rmw's {MAX_TOPIC_NAME_LENGTH}")
    return "rt" + full


def domain_id(env: Mapping[str, str] = os.environ) -> int:
    """The DDS domain id, from ``ROS_DOMAIN_ID`` as rcl reads it.

    Args:
        env: the environment to read (the process environment unless given).

    Returns:
        ``ROS_DOMAIN_ID`` as an integer; 0 when unset or empty (rcl's default).

    Raises:
        InvalidDomainId: the value is not a decimal integer, or is outside 0..232.
    """
    raw = env.get("ROS_DOMAIN_ID", "")
    text = raw.strip()
    if not text:
        return 0
    if not text.isascii() or not text.isdigit():
        raise InvalidDomainId(f"ROS_DOMAIN_ID must be an integer in 0..{MAX_DOMAIN_ID}, got {raw!r}")
    value = int(text)
    if value > MAX_DOMAIN_ID:
        raise InvalidDomainId(f"ROS_DOMAIN_ID must be an integer in 0..{MAX_DOMAIN_ID}, got {value}")
    return value

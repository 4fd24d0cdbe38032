"""ROS 2's QoS profiles, topic names and domain id, as the robot room puts them on DDS.

Why: a ROS 2 node and our endpoint exchange data only when names and QoS are compatible.
The profiles must be rmw's own (and rmw_cyclonedds_cpp's mapping of them, XCDR1 included),
a topic name must be refused before it becomes a DDS topic ROS 2 would never name, and
``ROS_DOMAIN_ID`` must be read as rcl reads it. The last tests put the profiles on a real
Cyclone domain over loopback, one process.
"""

from __future__ import annotations

import os
import time

import pytest

pytest.importorskip("cyclonedds")

from cyclonedds.domain import Domain, DomainParticipant  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.qos import Policy, Qos  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402

from ros2 import messages as m  # noqa: E402
from ros2 import qos  # noqa: E402

XCDR1 = Policy.DataRepresentation(use_cdrv0_representation=True)
COMMON = [Policy.Liveliness.Automatic(duration(infinite=True)), Policy.WriterDataLifecycle(autodispose=False), XCDR1]


@pytest.mark.parametrize("profile, reliable, depth, transient_local", [
    (qos.SENSOR_DATA, False, 5, False),
    (qos.DEFAULT, True, 10, False),
    (qos.CLOCK, False, 1, False),
    (qos.TF, True, 100, False),
    (qos.TF_STATIC, True, 1, True),
    (qos.TF_STATIC_LISTENER, True, 100, True),
])
def test_profiles_are_rmws_as_rmw_cyclonedds_maps_them(profile, reliable, depth, transient_local):
    assert profile[Policy.History] == Policy.History.KeepLast(depth)
    assert profile[Policy.Reliability] == (
        Policy.Reliability.Reliable(qos.RELIABLE_MAX_BLOCKING_NS) if reliable else Policy.Reliability.BestEffort)
    for policy in COMMON:
        assert profile[type(policy)] == policy
    if transient_local:
        assert profile[Policy.Durability] == Policy.Durability.TransientLocal
        assert profile[Policy.DurabilityService] == Policy.DurabilityService(0, Policy.History.KeepLast(depth),
                                                                             -1, -1, -1)
    else:
        assert profile[Policy.Durability] == Policy.Durability.Volatile


@pytest.mark.parametrize("depth", [0, -1, True, 1.5, "5"])
def test_make_qos_refuses_a_depth_that_is_not_a_positive_integer(depth):
    with pytest.raises(ValueError, match="depth"):
        qos.make_qos(reliable=True, depth=depth)


@pytest.mark.parametrize("ros_name, dds_name", [
    ("/camera/image_raw/compressed", "rt/camera/image_raw/compressed"),
    ("/llm_cmd_vel", "rt/llm_cmd_vel"),
    ("cmd_vel", "rt/cmd_vel"),
    ("/tf_static", "rt/tf_static"),
    ("/Robot_1/odom2", "rt/Robot_1/odom2"),
])
def test_topic_names_go_on_the_wire_under_rt(ros_name, dds_name):
    assert qos.topic_name(ros_name) == dds_name


@pytest.mark.parametrize("ros_name, why", [
    ("", "empty"),
    ("/", "end with"),
    ("/camera/", "end with"),
    ("//camera", "'//'"),
    ("/camera//image", "'//'"),
    ("1camera", "start with"),
    ("_camera", "start with"),
    ("/camera/2d", "digit"),
    ("/camera image", "' '"),
    ("/cmd-vel", "'-'"),
    ("/caméra", "'é'"),
    ("~/image", "substitution"),
    ("/{robot}/cmd_vel", "substitution"),
    ("/" + "a" * 247, "more than"),
    (None, "string"),
])
def test_topic_names_that_are_not_ros_2_names_are_refused(ros_name, why):
    with pytest.raises(qos.InvalidTopicName, match=why):
        qos.topic_name(ros_name)


def test_the_longest_name_rmw_allows_is_taken():
    assert qos.topic_name("/" + "a" * 246) == "rt/" + "a" * 246


@pytest.mark.parametrize("env, expected", [
    ({}, 0), ({"ROS_DOMAIN_ID": ""}, 0), ({"ROS_DOMAIN_ID": "7"}, 7), ({"ROS_DOMAIN_ID": " 42\n"}, 42),
    ({"ROS_DOMAIN_ID": "0"}, 0), ({"ROS_DOMAIN_ID": "232"}, 232),
])
def test_domain_id_is_read_from_ros_domain_id(env, expected):
    assert qos.domain_id(env) == expected


@pytest.mark.parametrize("value", ["233", "-1", "abc", "1.5", "0x10", "\u0663", "7 8"])
def test_domain_ids_that_are_not_integers_in_range_are_refused(value):
    with pytest.raises(qos.InvalidDomainId, match="ROS_DOMAIN_ID"):
        qos.domain_id({"ROS_DOMAIN_ID": value})


def test_domain_id_reads_the_process_environment_by_default(monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", "12")
    assert qos.domain_id() == 12


# --- on a real Cyclone domain, over loopback ------------------------------------------------

DOMAIN = 150 + os.getpid() % 80  # away from 0 and from other test processes on this host


@pytest.fixture(scope="module")
def participant():
    domain = Domain(DOMAIN, qos.LOOPBACK_CYCLONEDDS_URI)
    yield DomainParticipant(DOMAIN)
    del domain


def _topic(participant, name: str, profile: Qos) -> Topic:
    return Topic(participant, qos.topic_name(f"/treehound_test_{os.getpid()}/{name}"), m.Detection2DArray, qos=profile)


def _received(reader: DataReader, writer: DataWriter | None, sample, seconds: float = 2.0) -> list:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if writer is not None:
            writer.write(sample)
        got = reader.take(N=10)
        if got:
            return got
        time.sleep(0.02)
    return []


SAMPLE = m.Detection2DArray(header=m.Header(stamp=m.Time(4, 5), frame_id="camera"),
                            detections=[m.Detection2D(id="ball", results=[m.ObjectHypothesisWithPose()])])


@pytest.mark.parametrize("name", ["SENSOR_DATA", "DEFAULT", "CLOCK", "TF"])
def test_each_profile_carries_a_message_writer_to_reader(participant, name):
    profile = getattr(qos, name)
    topic = _topic(participant, name.lower(), profile)
    writer, reader = DataWriter(participant, topic, qos=profile), DataReader(participant, topic, qos=profile)
    assert writer.get_qos()[Policy.DataRepresentation] == XCDR1
    assert _received(reader, writer, SAMPLE)[0] == SAMPLE


def test_a_late_reader_of_tf_static_still_gets_the_transform(participant):
    topic = _topic(participant, "tf_static", qos.TF_STATIC)
    writer = DataWriter(participant, topic, qos=qos.TF_STATIC)
    writer.write(SAMPLE)
    reader = DataReader(participant, topic, qos=qos.TF_STATIC_LISTENER)
    assert _received(reader, None, SAMPLE)[0] == SAMPLE


def test_an_xcdr2_writer_does_not_reach_a_reader_that_lists_xcdr1_alone(participant):
    """Why every profile asks for XCDR1: a ROS 2 reader on the robot lists nothing else."""
    topic = _topic(participant, "xcdr2", qos.DEFAULT)
    xcdr2 = Qos(*[p for p in qos.DEFAULT if not isinstance(p, Policy.DataRepresentation)],
                Policy.DataRepresentation(use_xcdrv2_representation=True))
    writer, reader = DataWriter(participant, topic, qos=xcdr2), DataReader(participant, topic, qos=qos.DEFAULT)
    assert _received(reader, writer, SAMPLE, seconds=0.5) == []
    assert _received(DataReader(participant, topic, qos=xcdr2), writer, SAMPLE)  # the control: it does write


def test_a_best_effort_reader_takes_from_a_reliable_writer_but_not_the_other_way(participant):
    """Request-offered matching: read another node's sensor topic best effort."""
    topic = _topic(participant, "rxo", qos.DEFAULT)
    reliable_writer = DataWriter(participant, topic, qos=qos.DEFAULT)
    assert _received(DataReader(participant, topic, qos=qos.SENSOR_DATA), reliable_writer, SAMPLE)
    topic2 = _topic(participant, "rxo2", qos.DEFAULT)
    best_effort_writer = DataWriter(participant, topic2, qos=qos.SENSOR_DATA)
    assert _received(DataReader(participant, topic2, qos=qos.DEFAULT), best_effort_writer, SAMPLE,
                     seconds=0.5) == []

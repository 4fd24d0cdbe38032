"""One DDS participant speaking ROS 2's wire conventions, with a guard on what it may publish.

Why: every ROS 2 endpoint the robot, the tree's outputs and the topic detector open follows the
same rules (topic ``rt/<name>``, the type's ROS 2 name, ROS 2's QoS for the kind of topic), and
the one promise a robot config makes about publishing (e.g. the Pupper's: never ``/cmd_vel``)
is kept in one place: :meth:`DdsLink.writer` refuses a forbidden topic, so no part of the
mission can write there by mistake.

Readers deliver samples to a callback on Cyclone's receive thread; the callback only decodes
and stores (never writes, never deletes an entity, as Cyclone's listener contract asks).
"""

from __future__ import annotations

import threading
from typing import Any, Callable, Iterable, Optional

from cyclonedds.core import Listener
from cyclonedds.domain import DomainParticipant
from cyclonedds.internal import InvalidSample
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic

from ros2.qos import topic_name


class ForbiddenTopicError(ValueError):
    """A writer was asked for on a topic the robot config forbids."""


class DdsLink:
    """A DDS participant on one domain, its topics, readers and writers.

    Args:
        domain_id: the ROS_DOMAIN_ID to join.
        forbidden_topics: ROS topic names this link never writes to.
    """

    def __init__(self, domain_id: int, forbidden_topics: Iterable[str] = ()) -> None:
        self.domain_id = domain_id
        self.forbidden = frozenset(forbidden_topics)
        self.participant: Optional[DomainParticipant] = DomainParticipant(domain_id)
        self._topics: dict[str, Topic] = {}
        self._entities: list[Any] = []
        self._lock = threading.Lock()
        #: Samples a reader callback could not take or decode, by topic (never silent).
        self.bad_samples: dict[str, int] = {}
        self.first_bad_sample: Optional[str] = None

    def _topic(self, ros_name: str, message_type: type) -> Topic:
        dds_name = topic_name(ros_name)
        topic = self._topics.get(dds_name)
        if topic is None:
            topic = Topic(self.participant, dds_name, message_type)
            self._topics[dds_name] = topic
        return topic

    def writer(self, ros_name: str, message_type: type, qos: Any) -> DataWriter:
        """A writer on ``ros_name``.

        Raises:
            ForbiddenTopicError: the topic is one the config forbids.
        """
        if ros_name in self.forbidden:
            raise ForbiddenTopicError(f"refusing to publish on {ros_name}: the robot config forbids it")
        writer = DataWriter(self.participant, self._topic(ros_name, message_type), qos=qos)
        self._entities.append(writer)
        return writer

    def reader(self, ros_name: str, message_type: type, qos: Any,
               on_sample: Callable[[Any], None]) -> DataReader:
        """A reader on ``ros_name`` whose samples go to ``on_sample`` (on Cyclone's thread)."""

        made: dict[str, DataReader] = {}

        def on_data_available(_: Any) -> None:
            # Cyclone may call before the constructor has returned (a transient-local topic's
            # history arrives at once), when the reader it hands over is not yet an object:
            # the samples wait in the reader's cache until the drain below.
            reader = made.get("reader")
            if reader is None:
                return
            try:
                samples = reader.take(N=256)
            except Exception as error:  # a sample that does not deserialise is counted, not raised
                self._bad(ros_name, error)
                return
            for sample in samples:
                if isinstance(sample, InvalidSample):
                    continue  # a writer went away (its instance state changed): no data in it
                try:
                    on_sample(sample)
                except Exception as error:  # malformed content: counted, the stream goes on
                    self._bad(ros_name, error)

        reader = DataReader(self.participant, self._topic(ros_name, message_type), qos=qos,
                            listener=Listener(on_data_available=on_data_available))
        made["reader"] = reader
        self._entities.append(reader)
        on_data_available(reader)  # whatever came before the reader was ready
        return reader

    def _bad(self, ros_name: str, error: Exception) -> None:
        with self._lock:
            self.bad_samples[ros_name] = self.bad_samples.get(ros_name, 0) + 1
            if self.first_bad_sample is None:
                self.first_bad_sample = f"{ros_name}: {type(error).__name__}: {error}".splitlines()[0][:300]

    def close(self) -> None:
        """Deletes the participant and with it every reader, writer and topic (idempotent)."""
        participant, self.participant = self.participant, None
        if participant is None:
            return
        for entity in self._entities:
            if isinstance(entity, DataReader):
                entity.set_listener(None)  # no callback into a link being taken apart
        self._entities.clear()
        self._topics.clear()
        participant.__del__()  # Cyclone deletes the participant's children with it

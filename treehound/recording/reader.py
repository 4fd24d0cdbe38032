"""Reading a recording back with the ``mcap`` reader: channels, schemas, decoded messages.

Why: ``replay``, ``movie`` and the tests read the file the way any tool would, through
``mcap``'s streaming reader, which needs no summary section: a recording whose run was killed
is read up to its last complete chunk and marked ``truncated`` instead of refused. Foxglove's
well-known schemas are protobuf; their classes are built from the file's own Schema records
(a ``FileDescriptorSet``), so nothing outside the file is needed to decode them.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Optional

from mcap.exceptions import McapError
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from treehound.recording import topics


class RecordingFileError(ValueError):
    """The file is not a readable recording (missing, not MCAP, no tree channel)."""


@dataclass(frozen=True)
class Record:
    """One decoded message: its topic, robot-time stamp (ns) and content (a dict or a protobuf)."""

    topic: str
    log_time: int
    data: Any

    @property
    def t(self) -> float:
        """Robot seconds."""
        return self.log_time / 1e9


def _protobuf_class(schema: Schema) -> Any:
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    files = descriptor_pb2.FileDescriptorSet.FromString(schema.data).file
    pool = descriptor_pool.DescriptorPool()
    pending = list(files)
    while pending:  # dependencies first, in whatever order the set lists them
        added = []
        for proto in pending:
            try:
                pool.Add(proto)
                added.append(proto)
            except (TypeError, KeyError):
                continue
        if not added:
            raise RecordingFileError(f"cannot build the protobuf schema {schema.name}")
        pending = [p for p in pending if p not in added]
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))


@dataclass
class Recording:
    """A recording read into memory (a few MB a minute), by topic.

    Attributes:
        schemas: topic -> schema name.
        encodings: topic -> message encoding.
        messages: topic -> records in file order.
        metadata: name -> key/value pairs.
        truncated: why reading stopped early (a killed run's file), or None.
    """

    path: Path
    schemas: dict[str, str] = field(default_factory=dict)
    encodings: dict[str, str] = field(default_factory=dict)
    messages: dict[str, list[Record]] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    truncated: Optional[str] = None

    @classmethod
    def open(cls, path: "str | Path", only: Optional[set[str]] = None) -> "Recording":
        """Reads ``path`` (every topic, or those in ``only``).

        Raises:
            RecordingFileError: missing file, or not MCAP at all.
        """
        path = Path(path)
        if not path.is_file():
            raise RecordingFileError(f"recording not found: {path}")
        rec = cls(path)
        channels: dict[int, Channel] = {}
        schemas: dict[int, Schema] = {}
        decoders: dict[int, Any] = {}
        with path.open("rb") as stream:
            try:
                for record in StreamReader(stream).records:
                    if isinstance(record, Schema):
                        schemas[record.id] = record
                    elif isinstance(record, Channel):
                        channels[record.id] = record
                        schema = schemas.get(record.schema_id)
                        rec.schemas[record.topic] = schema.name if schema is not None else ""
                        rec.encodings[record.topic] = record.message_encoding
                        rec.messages.setdefault(record.topic, [])
                    elif isinstance(record, Metadata):
                        rec.metadata[record.name] = dict(record.metadata)
                    elif isinstance(record, Message):
                        channel = channels[record.channel_id]
                        if only is not None and channel.topic not in only:
                            continue
                        rec.messages[channel.topic].append(
                            Record(channel.topic, record.log_time, rec._decode(channel, schemas, decoders, record)))
            except (McapError, EOFError, ValueError, KeyError) as error:
                if not channels:
                    raise RecordingFileError(f"{path} is not a readable MCAP recording ({error})") from None
                rec.truncated = f"{type(error).__name__}: {error}" if str(error) else type(error).__name__
        return rec

    @staticmethod
    def _decode(channel: Channel, schemas: dict[int, Schema], decoders: dict[int, Any], message: Message) -> Any:
        if channel.message_encoding == "json":
            return json.loads(message.data)
        if channel.message_encoding == "protobuf":
            if channel.schema_id not in decoders:
                decoders[channel.schema_id] = _protobuf_class(schemas[channel.schema_id])
            return decoders[channel.schema_id].FromString(message.data)
        return message.data

    def topic(self, name: str) -> list[Record]:
        """The records of one topic (empty if the file has none)."""
        return self.messages.get(name, [])

    def first(self, name: str) -> Optional[Record]:
        records = self.topic(name)
        return records[0] if records else None

    def run_metadata(self) -> dict[str, str]:
        """The run's metadata (scenario, tree, seed, ...)."""
        return self.metadata.get(topics.METADATA_NAME, {})

    def require_tree(self) -> tuple[dict, list[Record]]:
        """The tree's shape and its per-tick records.

        Raises:
            RecordingFileError: the file has no tree channel (not a treehound run, or killed at once).
        """
        shape, ticks = self.first(topics.TREE_STRUCTURE), self.topic(topics.TREE)
        if shape is None or not ticks:
            raise RecordingFileError(f"{self.path} holds no tree ticks"
                                     + (f" (the file ends early: {self.truncated})" if self.truncated else ""))
        return shape.data, ticks


def trace_from(recording: Recording) -> list[str]:
    """The run's trace rebuilt from the tree channel (header line included), as ``trees.driver`` wrote it."""
    shape, ticks = recording.require_tree()
    return ["# " + shape["names"]] + [record.data["line"] for record in ticks]


def iter_frames(recording: Recording) -> Iterator[tuple[float, bytes]]:
    """The camera's JPEG frames with their robot times."""
    for record in recording.topic(topics.CAMERA):
        yield record.t, record.data.data

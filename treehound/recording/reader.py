"""Reading a recording back with the ``mcap`` reader: channels, schemas, decoded messages.

Why: ``replay``, ``movie`` and the tests read the file the way any tool would, through
``mcap``'s streaming reader, which needs no summary section: a recording whose run was killed
is read up to its last complete chunk and marked ``truncated`` instead of refused. Foxglove's
well-known schemas are protobuf; their classes are built from the file's own Schema records
(a ``FileDescriptorSet``), so nothing outside the file is needed to decode them.
"""

from __future__ import annotations

import json
import math
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Optional

from google.protobuf.message import DecodeError
from mcap.exceptions import McapError
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from treehound.recording import topics


class RecordingFileError(ValueError):
    """The file is not a readable recording (missing, not MCAP, no tree channel)."""


def _decoding_errors() -> tuple[type[BaseException], ...]:
    """What ``mcap``'s stream reader and the decoders raise on a cut or corrupt file.

    A record header cut short is a ``struct.error`` (a 10-byte file), a length field read from
    garbage an ``OverflowError``, a damaged chunk a zstd or lz4 (``RuntimeError``) error, a
    damaged message a protobuf ``DecodeError`` or a JSON ``ValueError``.
    """
    errors: list[type[BaseException]] = [McapError, EOFError, ValueError, KeyError, IndexError, struct.error,
                                         OverflowError, RuntimeError, DecodeError]
    try:
        import zstandard
    except ImportError:  # pragma: no cover - mcap reads uncompressed files without it
        pass
    else:
        errors.append(zstandard.ZstdError)
    return tuple(errors)


_DECODING_ERRORS = _decoding_errors()
#: The fields of a tree tick that replay and movie read, and their JSON types.
_TICK_FIELDS: dict[str, tuple[type, ...]] = {"tick": (int,), "t": (int, float), "statuses": (str,),
                                             "feedback": (list,), "phase": (str,), "blackboard": (dict,),
                                             "extra": (dict,), "line": (str,)}


def _tick_problem(data: Any) -> Optional[str]:
    """What is wrong with one recorded tick (None when it has every field replay reads)."""
    if not isinstance(data, dict):
        return f"is a {type(data).__name__}, not a mapping"
    for name, types in _TICK_FIELDS.items():
        value = data.get(name)
        if not isinstance(value, types) or isinstance(value, bool):
            return f"has no valid {name!r}"
    if not math.isfinite(data["t"]):
        return "has a time that is not finite"
    return None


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
            except _DECODING_ERRORS as error:
                if not channels:
                    raise RecordingFileError(f"{path} is not a readable MCAP recording "
                                             f"({str(error) or type(error).__name__})") from None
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
            RecordingFileError: the file has no tree channel (not a treehound run, or killed at once),
                or a tick lacks a field replay reads (a file treehound did not write).
        """
        shape, ticks = self.first(topics.TREE_STRUCTURE), self.topic(topics.TREE)
        if shape is None or not ticks:
            raise RecordingFileError(f"{self.path} holds no tree ticks"
                                     + (f" (the file ends early: {self.truncated})" if self.truncated else ""))
        if not isinstance(shape.data, dict) or not isinstance(shape.data.get("root"), dict):
            raise RecordingFileError(f"{self.path}: the tree's shape is not a mapping with a root")
        for i, record in enumerate(ticks):
            problem = _tick_problem(record.data)
            if problem is not None:
                raise RecordingFileError(f"{self.path}: tree tick record {i} {problem}")
        return shape.data, ticks

    def time_span(self) -> tuple[float, float]:
        """Robot times of the first and the last tree tick, in seconds.

        Raises:
            RecordingFileError: as :meth:`require_tree`.
        """
        _, ticks = self.require_tree()
        return float(ticks[0].data["t"]), float(ticks[-1].data["t"])


def trace_from(recording: Recording) -> list[str]:
    """The run's trace rebuilt from the tree channel (header line included), as ``trees.driver`` wrote it."""
    shape, ticks = recording.require_tree()
    return ["# " + shape["names"]] + [record.data["line"] for record in ticks]


def iter_frames(recording: Recording) -> Iterator[tuple[float, bytes]]:
    """The camera's JPEG frames with their robot times."""
    for record in recording.topic(topics.CAMERA):
        yield record.t, record.data.data


def seen_grids(recording: Recording) -> list[tuple[float, Any]]:
    """The seen map over the run: ``(robot time, SeenGrid)`` of every ``/seen_map`` grid, in order
    (empty for a run whose search kept no map).

    Raises:
        RecordingFileError: a grid that is not one treehound wrote.
    """
    from treehound.recording.seen_grid import SeenGridError, from_message

    try:
        return [(record.t, from_message(record.data)) for record in recording.topic(topics.SEEN_MAP)]
    except SeenGridError as error:
        raise RecordingFileError(f"{recording.path}: {topics.SEEN_MAP}: {error}") from None

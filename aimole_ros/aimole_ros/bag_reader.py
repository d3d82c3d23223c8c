"""Read rosbag2 MCAP bags without a running ROS graph.

The MCAP file is scanned record by record with the ``mcap`` library, so a file whose summary
section or footer is missing (a recorder that died without this project's checkpointing, or a
copy cut short) still yields every message up to the first incomplete record; the bag's
:attr:`Bag.complete` tells which case it was. Payloads decode with
:func:`rclpy.serialization.deserialize_message`, which needs the message's generated Python
class but no DDS participant, no ``rclpy.init`` and no other process.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator

import yaml
from mcap.exceptions import McapError
from mcap.records import Channel, Chunk, Footer, Header, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from aimole_ros.message_definitions import message_class


@dataclass(frozen=True)
class TopicInfo:
    """One recorded topic."""

    name: str
    msg_type: str
    message_count: int
    offered_qos_profiles: list[dict[str, Any]]
    definition: str


@dataclass(frozen=True)
class RawMessage:
    """One recorded message, still serialised."""

    topic: str
    msg_type: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    data: bytes = field(repr=False)


def _mcap_path(bag: Path) -> Path:
    if bag.is_file():
        return bag
    if not bag.is_dir():
        raise FileNotFoundError(f"no bag at {bag}")
    metadata_file = bag / "metadata.yaml"
    if metadata_file.is_file():
        info = yaml.safe_load(metadata_file.read_text(encoding="utf-8")) or {}
        files = info.get("rosbag2_bagfile_information", {}).get("relative_file_paths") or []
        if files and (bag / files[0]).is_file():
            return bag / files[0]
    candidates = sorted(bag.glob("*.mcap"))
    if len(candidates) != 1:
        raise FileNotFoundError(
            f"expected exactly one .mcap file in {bag}, found {len(candidates)}")
    return candidates[0]


class Bag:
    """A rosbag2 bag (directory with ``metadata.yaml`` and an ``.mcap``, or the ``.mcap``).

    Parameters
    ----------
    path
        Bag directory or MCAP file.

    Attributes
    ----------
    metadata
        ``rosbag2_bagfile_information`` from ``metadata.yaml``, or ``None`` if there is none.
    complete
        True if the MCAP file ends with its footer (summary and indexes written).
    profile
        The MCAP header profile (``"ros2"`` for rosbag2 bags).
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.mcap_path = _mcap_path(self.path)
        metadata_file = self.path / "metadata.yaml"
        self.metadata: dict[str, Any] | None = None
        if self.path.is_dir() and metadata_file.is_file():
            loaded = yaml.safe_load(metadata_file.read_text(encoding="utf-8")) or {}
            self.metadata = loaded.get("rosbag2_bagfile_information")
        self.complete = False
        self.profile = ""
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._messages: list[Message] = []
        self._scan()

    def _scan(self) -> None:
        with open(self.mcap_path, "rb") as stream:
            reader = StreamReader(stream, skip_magic=False)
            try:
                for record in reader.records:
                    if isinstance(record, Chunk):
                        for inner in breakup_chunk(record, validate_crc=True):
                            self._take(inner)
                    elif isinstance(record, Footer):
                        self.complete = True
                    elif isinstance(record, Header):
                        self.profile = record.profile
                    else:
                        self._take(record)
            except (McapError, EOFError, ValueError, struct.error):
                # A truncated or half-written tail: keep everything read before it.
                self.complete = False
        self._messages.sort(key=lambda m: m.log_time)  # stable: file order among equal times

    def _take(self, record: Any) -> None:
        if isinstance(record, Schema):
            self._schemas[record.id] = record
        elif isinstance(record, Channel):
            self._channels[record.id] = record
        elif isinstance(record, Message):
            if record.channel_id not in self._channels:
                raise ValueError(f"message on unknown channel {record.channel_id}")
            self._messages.append(record)

    @property
    def topics(self) -> dict[str, TopicInfo]:
        """Every channel of the bag: topic name -> :class:`TopicInfo` (counts from the file)."""
        counts: dict[int, int] = {cid: 0 for cid in self._channels}
        for message in self._messages:
            counts[message.channel_id] += 1
        result = {}
        for cid, channel in self._channels.items():
            schema = self._schemas.get(channel.schema_id)
            qos_text = channel.metadata.get("offered_qos_profiles", "")
            result[channel.topic] = TopicInfo(
                name=channel.topic,
                msg_type=schema.name if schema else "",
                message_count=counts[cid],
                offered_qos_profiles=list(yaml.safe_load(qos_text) or []) if qos_text else [],
                definition=schema.data.decode("utf-8") if schema else "",
            )
        return result

    @property
    def message_count(self) -> int:
        """Messages in the file."""
        return len(self._messages)

    def raw_messages(self, topics: Iterable[str] | str | None = None) -> Iterator[RawMessage]:
        """Serialised messages in log-time order, optionally of some topics only."""
        wanted = {topics} if isinstance(topics, str) else (set(topics) if topics else None)
        for message in self._messages:
            channel = self._channels[message.channel_id]
            if wanted is not None and channel.topic not in wanted:
                continue
            schema = self._schemas.get(channel.schema_id)
            yield RawMessage(
                topic=channel.topic,
                msg_type=schema.name if schema else "",
                log_time_ns=message.log_time,
                publish_time_ns=message.publish_time,
                sequence=message.sequence,
                data=message.data,
            )

    def messages(
        self, topics: Iterable[str] | str | None = None
    ) -> Iterator[tuple[RawMessage, Any]]:
        """``(raw, decoded)`` pairs in log-time order; decoding uses rclpy's deserializer."""
        from rclpy.serialization import deserialize_message  # C extension only, no DDS

        classes: dict[str, type] = {}
        for raw in self.raw_messages(topics):
            if raw.msg_type not in classes:
                classes[raw.msg_type] = message_class(raw.msg_type)
            yield raw, deserialize_message(raw.data, classes[raw.msg_type])

    def decoded(self, topic: str) -> list[Any]:
        """All decoded messages of one topic, in log-time order (empty if it is absent)."""
        return [message for _, message in self.messages(topic)]

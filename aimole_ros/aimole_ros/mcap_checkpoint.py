"""An MCAP file writer whose file is a complete, indexed MCAP after every checkpoint.

A recorder can be killed at any moment (SIGKILL, out of memory, a crash). An ordinary MCAP
writer leaves a file without summary and footer then, which many readers refuse. This writer
keeps everything since the last checkpoint in memory and, at each checkpoint, writes it as one
chunk followed by a fresh ``DataEnd``, summary (schemas, channels, statistics, chunk and
metadata indexes, summary offsets) and footer, in a single ``pwrite`` at the offset where the
previous ``DataEnd`` began. Until the next checkpoint the file on disk is not touched again, so
a killed process leaves exactly the file of its last checkpoint: valid for every reader, with
every message written before it.

Records are serialised with the ``mcap`` library's record classes; only the placement logic is
here.
"""

from __future__ import annotations

import os
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

MAGIC = b"\x89MCAP0\r\n"


@dataclass
class _PendingChunk:
    """Messages since the last checkpoint, serialised as the records of one chunk."""

    builder: RecordBuilder = field(default_factory=RecordBuilder)
    indexes: dict[int, MessageIndex] = field(default_factory=dict)
    start_time: int = 0
    end_time: int = 0
    count: int = 0

    def add(self, message: Message) -> None:
        if self.count == 0:
            self.start_time = self.end_time = message.log_time
        self.start_time = min(self.start_time, message.log_time)
        self.end_time = max(self.end_time, message.log_time)
        index = self.indexes.setdefault(
            message.channel_id, MessageIndex(channel_id=message.channel_id, records=[])
        )
        index.records.append((message.log_time, self.builder.count))
        message.write(self.builder)
        self.count += 1


class CheckpointedMcapWriter:
    """Write an MCAP file that is complete after each :meth:`checkpoint`.

    Parameters
    ----------
    path
        File to create (an existing file is replaced).
    profile
        MCAP header profile, e.g. ``"ros2"``.
    library
        Free-form writer identification stored in the header.

    Notes
    -----
    Not thread-safe: call it from one thread (a single-threaded ROS executor is fine).
    Messages are unchunked in memory until the next checkpoint; checkpoint as often as losing
    the messages since the last one would hurt.
    """

    def __init__(self, path: str | os.PathLike[str], profile: str, library: str) -> None:
        self.path = Path(path)
        self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_TRUNC, 0o644)
        head = RecordBuilder()
        Header(profile=profile, library=library).write(head)
        self._data_end = 0  # where the next checkpoint writes (the previous DataEnd)
        self._pending_head = MAGIC + head.end()  # bytes due before the first checkpoint
        self._pending_records = RecordBuilder()  # schemas, channels, metadata since checkpoint
        self._pending_metadata: list[tuple[int, int, str]] = []  # (offset, length, name)
        self._chunk = _PendingChunk()
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._channel_counts: dict[int, int] = {}
        self._message_count = 0
        self._start_time = 0
        self._end_time = 0
        self._closed = False
        self.checkpoint()

    # -- registration -------------------------------------------------------------------------
    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Register a schema; return its id."""
        self._check_open()
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas[schema.id] = schema
        schema.write(self._pending_records)
        return schema.id

    def add_channel(
        self, topic: str, message_encoding: str, schema_id: int, metadata: dict[str, str]
    ) -> int:
        """Register a channel of a registered schema; return its id."""
        self._check_open()
        if schema_id not in self._schemas:
            raise ValueError(f"unknown schema id {schema_id}")
        channel = Channel(
            id=len(self._channels) + 1,
            topic=topic,
            message_encoding=message_encoding,
            schema_id=schema_id,
            metadata=dict(metadata),
        )
        self._channels[channel.id] = channel
        self._channel_counts[channel.id] = 0
        channel.write(self._pending_records)
        return channel.id

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Append a metadata record (indexed in the summary by name)."""
        self._check_open()
        offset = self._pending_records.count
        Metadata(name=name, metadata=dict(data)).write(self._pending_records)
        self._pending_metadata.append((offset, self._pending_records.count - offset, name))

    # -- data ---------------------------------------------------------------------------------
    def add_message(
        self, channel_id: int, log_time: int, publish_time: int, data: bytes, sequence: int = 0
    ) -> None:
        """Queue one message (written to the file at the next checkpoint)."""
        self._check_open()
        if channel_id not in self._channels:
            raise ValueError(f"unknown channel id {channel_id}")
        if log_time < 0 or publish_time < 0:
            raise ValueError("MCAP timestamps are unsigned nanoseconds; got a negative one")
        message = Message(
            channel_id=channel_id,
            sequence=sequence & 0xFFFFFFFF,
            log_time=log_time,
            publish_time=publish_time,
            data=bytes(data),
        )
        self._chunk.add(message)
        if self._message_count == 0:
            self._start_time = self._end_time = log_time
        self._start_time = min(self._start_time, log_time)
        self._end_time = max(self._end_time, log_time)
        self._message_count += 1
        self._channel_counts[channel_id] += 1

    @property
    def pending_messages(self) -> int:
        """Messages queued since the last checkpoint (lost if the process dies now)."""
        return self._chunk.count

    @property
    def channel_message_counts(self) -> dict[int, int]:
        """Messages per channel id, queued ones included."""
        return dict(self._channel_counts)

    # -- checkpoint ---------------------------------------------------------------------------
    def checkpoint(self) -> None:
        """Write everything queued and a new summary; the file is then a complete MCAP."""
        self._check_open()
        base = self._data_end
        out = bytearray(self._pending_head)
        self._pending_head = b""
        records_base = base + len(out)
        for offset, length, name in self._pending_metadata:
            self._metadata_indexes.append(
                MetadataIndex(offset=records_base + offset, length=length, name=name)
            )
        self._pending_metadata.clear()
        out += self._pending_records.end()
        if self._chunk.count:
            out += self._chunk_bytes(base + len(out))
            self._chunk = _PendingChunk()
        data_end = base + len(out)
        tail = RecordBuilder()
        DataEnd(data_section_crc=0).write(tail)
        out += tail.end()
        out += self._summary_and_footer(base + len(out))
        self._write_at(base, bytes(out))
        self._data_end = data_end

    def close(self) -> None:
        """Final checkpoint and close the file (idempotent)."""
        if self._closed:
            return
        self.checkpoint()
        os.fsync(self._fd)
        os.close(self._fd)
        self._closed = True

    # -- internals ----------------------------------------------------------------------------
    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"MCAP writer for {self.path} is closed")

    def _chunk_bytes(self, chunk_offset: int) -> bytes:
        """Chunk record plus its message indexes, for a chunk starting at ``chunk_offset``."""
        content = self._chunk.builder.end()
        chunk = Chunk(
            compression="",
            data=content,
            message_start_time=self._chunk.start_time,
            message_end_time=self._chunk.end_time,
            uncompressed_crc=zlib.crc32(content),
            uncompressed_size=len(content),
        )
        builder = RecordBuilder()
        chunk.write(builder)
        chunk_length = builder.count
        offsets: dict[int, int] = {}
        for channel_id, index in sorted(self._chunk.indexes.items()):
            offsets[channel_id] = chunk_offset + builder.count
            index.write(builder)
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=chunk.message_start_time,
                message_end_time=chunk.message_end_time,
                chunk_start_offset=chunk_offset,
                chunk_length=chunk_length,
                message_index_offsets=offsets,
                message_index_length=builder.count - chunk_length,
                compression="",
                compressed_size=len(content),
                uncompressed_size=len(content),
            )
        )
        return builder.end()

    def _summary_and_footer(self, summary_start: int) -> bytes:
        summary = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: Opcode, records: list) -> None:
            start = summary.count
            for record in records:
                record.write(summary)
            if records:
                offsets.append(SummaryOffset(opcode, summary_start + start, summary.count - start))

        group(Opcode.SCHEMA, list(self._schemas.values()))
        group(Opcode.CHANNEL, list(self._channels.values()))
        group(
            Opcode.STATISTICS,
            [
                Statistics(
                    attachment_count=0,
                    channel_count=len(self._channels),
                    channel_message_counts={k: v for k, v in self._channel_counts.items() if v},
                    chunk_count=len(self._chunk_indexes),
                    message_count=self._message_count,
                    message_end_time=self._end_time,
                    message_start_time=self._start_time,
                    metadata_count=len(self._metadata_indexes),
                    schema_count=len(self._schemas),
                )
            ],
        )
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        summary_offset_start = summary_start + summary.count
        for offset in offsets:
            offset.write(summary)
        summary_bytes = summary.end()
        # The footer CRC covers the summary and the footer fields before the CRC itself.
        crc = zlib.crc32(summary_bytes)
        crc = zlib.crc32(
            struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, summary_offset_start), crc
        )
        footer = RecordBuilder()
        Footer(
            summary_start=summary_start,
            summary_offset_start=summary_offset_start,
            summary_crc=crc,
        ).write(footer)
        return summary_bytes + footer.end() + MAGIC

    def _write_at(self, offset: int, data: bytes) -> None:
        view = memoryview(data)
        written = 0
        while written < len(view):
            written += os.pwrite(self._fd, view[written:], offset + written)
        # The new tail is never shorter than the old one, but never leave stale bytes behind.
        os.ftruncate(self._fd, offset + len(data))

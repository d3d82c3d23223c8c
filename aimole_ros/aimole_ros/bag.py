"""Experiment bags: rosbag2 directories (MCAP storage) written and read with ``rosbags``.

A bag is a directory with ``metadata.yaml`` (rosbag2 version 9) and one ``<name>_<i>.mcap`` file
per split, as ``ros2 bag record`` lays out a split bag. :class:`BagWriter` writes each split with
:class:`rosbags.rosbag2.Writer` (MCAP storage; message definitions and type hashes from the
typestore of :func:`typestore`) in a staging folder inside the bag, moves the closed file into the
bag and then replaces ``metadata.yaml`` atomically. ``metadata.yaml`` therefore lists only closed,
complete files: a writer killed at any moment leaves a bag with every split it closed. The
recorder splits after every trial result, so every completed trial survives.

:class:`Bag` reads a bag with :class:`rosbags.highlevel.AnyReader`, from the bag alone (no ROS
graph); messages decode with the types the bag itself carries.
"""

from __future__ import annotations

import importlib
import os
import shutil
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping

import yaml
from rosbags.highlevel import AnyReader
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

#: The package whose ``.msg`` files extend rosbags' built-in Jazzy typestore.
CUSTOM_PACKAGE = "aimole_msgs"
_STAGING = "_open"  # folder of the split being written; never listed in metadata.yaml


def _custom_msg_dir() -> Path:
    """``share/aimole_msgs/msg`` of the installed interface package."""
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(CUSTOM_PACKAGE)) / "msg"
    except (ImportError, LookupError, KeyError, ValueError):
        # Not on the ament index: the generated module sits in <prefix>/lib/pythonX.Y/site-packages.
        module = importlib.import_module(CUSTOM_PACKAGE)
        return Path(module.__file__).parents[4] / "share" / CUSTOM_PACKAGE / "msg"


@lru_cache(maxsize=1)
def typestore() -> Typestore:
    """Jazzy's message types plus every ``aimole_msgs`` message, parsed from its ``.msg`` file."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict[str, Any] = {}
    for path in sorted(_custom_msg_dir().glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(encoding="utf-8"),
                                        f"{CUSTOM_PACKAGE}/msg/{path.stem}"))
    store.register(types)
    return store


def message_class(msg_type: str) -> type:
    """The generated rclpy class of ``pkg/msg/Name`` (for raw subscriptions and publishers)."""
    package, _, name = msg_type.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


def cdr_bytes(message: Any, msg_type: str) -> bytes:
    """rclpy's CDR serialisation of ``message``, cut to the length of the encoding.

    ``serialize_message`` returns a buffer as long as the type support's size estimate, which
    can exceed the encoding (e.g. ``JointState()``: 44 bytes, 36 encoded, the rest undefined);
    strict readers reject the excess. rosbags' decoder tells where the encoding ends.
    """
    from rclpy.serialization import serialize_message

    data = serialize_message(message)
    msgdef = typestore().get_msgdef(msg_type)
    _, end = msgdef.deserialize_cdr_le(data[4:], 0, msgdef.cls, typestore())
    return bytes(data[: 4 + end])


def qos_to_rosbags(profile: Any) -> Qos:
    """A :class:`rclpy.qos.QoSProfile` as the rosbags ``Qos`` a bag's metadata stores."""
    def period(duration: Any) -> QosTime:
        return QosTime(*divmod(int(duration.nanoseconds), 1_000_000_000))

    return Qos(QosHistory[profile.history.name], int(profile.depth),
               QosReliability[profile.reliability.name], QosDurability[profile.durability.name],
               period(profile.deadline), period(profile.lifespan),
               QosLiveliness[profile.liveliness.name], period(profile.liveliness_lease_duration),
               bool(profile.avoid_ros_namespace_conventions))


def qos_from_rosbags(qos: Qos) -> Any:
    """The :class:`rclpy.qos.QoSProfile` of a recorded rosbags ``Qos`` (inverse of the above)."""
    from rclpy.duration import Duration
    from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                           ReliabilityPolicy)

    def period(time: QosTime) -> Duration:
        return Duration(seconds=time.sec, nanoseconds=time.nsec)

    return QoSProfile(
        history=HistoryPolicy[qos.history.name], depth=max(qos.depth, 1),
        reliability=ReliabilityPolicy[qos.reliability.name],
        durability=DurabilityPolicy[qos.durability.name], deadline=period(qos.deadline),
        lifespan=period(qos.lifespan), liveliness=LivelinessPolicy[qos.liveliness.name],
        liveliness_lease_duration=period(qos.liveliness_lease_duration),
        avoid_ros_namespace_conventions=qos.avoid_ros_namespace_conventions)


@dataclass
class _Split:
    """One closed file of the bag, with the time span and counts its rosbags writer kept."""

    path: str
    start: int
    end: int
    counts: dict[str, int]


class BagWriter:
    """Write one experiment bag, split into closed ``.mcap`` files (see the module docstring).

    Parameters
    ----------
    bag_dir : path-like
        Directory to create; it must not exist or be empty (as with ``ros2 bag record``).
    topics : mapping of str to (str, QoSProfile)
        Every topic the bag holds: name -> (``pkg/msg/Name``, offered QoS).
    """

    def __init__(self, bag_dir: str | os.PathLike[str],
                 topics: Mapping[str, tuple[str, Any]]) -> None:
        self.bag_dir = Path(bag_dir)
        if self.bag_dir.exists() and any(self.bag_dir.iterdir()):
            raise FileExistsError(f"bag directory {self.bag_dir} exists and is not empty")
        self.bag_dir.mkdir(parents=True, exist_ok=True)
        self._topics = {name: (msg_type, qos_to_rosbags(qos))
                        for name, (msg_type, qos) in topics.items()}
        self._splits: list[_Split] = []  # the closed files, listed in metadata.yaml
        self._writer: Writer | None = None  # the open split
        self._connections: dict[str, Any] = {}
        self._closed = False
        self._write_metadata()

    @property
    def pending_messages(self) -> int:
        """Messages in the open split (on disk only once it is closed)."""
        return sum(self._writer.counts.values()) if self._writer else 0

    def write(self, topic: str, message: Any, log_time_ns: int) -> None:
        """Add one message: CDR bytes (stored unchanged) or an rclpy message of the topic's type.

        Parameters
        ----------
        topic : str
            A topic given to the constructor.
        message : bytes or rclpy message
            Raw CDR as a raw subscription delivers it, or a message (see :func:`cdr_bytes`).
        log_time_ns : int
            Receive time [ns since the epoch]: the bag's time axis.
        """
        if self._closed:
            raise ValueError(f"bag {self.bag_dir} is closed")
        if topic not in self._topics:
            raise ValueError(f"topic {topic} is not one of the bag's {sorted(self._topics)}")
        msg_type = self._topics[topic][0]
        data = bytes(message) if isinstance(message, (bytes, bytearray, memoryview)) \
            else cdr_bytes(message, msg_type)
        (self._writer or self._open_split()).write(self._connections[topic], int(log_time_ns), data)

    def split(self) -> None:
        """Close the open file, move it into the bag and list it in ``metadata.yaml``."""
        if self._writer is None:
            return
        writer, self._writer = self._writer, None
        writer.close()
        path = f"{self.bag_dir.name}_{len(self._splits)}.mcap"
        os.replace(writer.path / f"{writer.path.name}.mcap", self.bag_dir / path)
        shutil.rmtree(self.bag_dir / _STAGING)
        self._splits.append(_Split(path, writer.min_timestamp, writer.max_timestamp,
                                   {c.topic: writer.counts[c.id] for c in writer.connections}))
        self._write_metadata()

    def close(self) -> None:
        """Close the last split (idempotent)."""
        if not self._closed:
            self.split()
            self._closed = True

    def abandon(self) -> None:
        """Stop after a write error (e.g. a full disk): drop the open split, keep the bag.

        The closed splits and the ``metadata.yaml`` that lists them stay as they are, so the
        bag opens with every trial recorded before the error; nothing more is written.
        """
        self._writer, self._closed = None, True
        shutil.rmtree(self.bag_dir / _STAGING, ignore_errors=True)
        (self.bag_dir / "metadata.yaml.tmp").unlink(missing_ok=True)

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def _open_split(self) -> Writer:
        # Kept only once open with every connection: an interrupt half-way (a signal) must not
        # leave a writer that close() cannot close.
        writer = Writer(self.bag_dir / _STAGING / f"split_{len(self._splits)}", version=9,
                        storage_plugin=StoragePlugin.MCAP)
        writer.open()
        self._connections = {name: writer.add_connection(
            name, msg_type, typestore=typestore(), offered_qos_profiles=[qos])
            for name, (msg_type, qos) in self._topics.items()}
        self._writer = writer
        return writer

    def _write_metadata(self) -> None:
        def span(start: int, end: int) -> dict[str, Any]:
            return {"starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": end - start}}

        files = [{"path": s.path, **span(s.start, s.end), "message_count": sum(s.counts.values())}
                 for s in self._splits]
        start = min((s.start for s in self._splits), default=0)
        info = {
            "version": 9, "storage_identifier": "mcap",
            **span(start, max((s.end for s in self._splits), default=0)),
            "message_count": sum(f["message_count"] for f in files),
            "topics_with_message_count": [
                {"topic_metadata": {
                    "name": name, "type": msg_type, "serialization_format": "cdr",
                    "offered_qos_profiles": dump_qos_v9([qos]),
                    "type_description_hash": typestore().hash_rihs01(msg_type)},
                 "message_count": sum(s.counts.get(name, 0) for s in self._splits)}
                for name, (msg_type, qos) in self._topics.items()],
            "compression_format": "", "compression_mode": "",
            "relative_file_paths": [s.path for s in self._splits], "files": files,
            "custom_data": {}, "ros_distro": "jazzy",
        }
        tmp = self.bag_dir / "metadata.yaml.tmp"
        tmp.write_text(yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False),
                       encoding="utf-8")
        os.replace(tmp, self.bag_dir / "metadata.yaml")  # readers see the old or the new list


@dataclass(frozen=True)
class TopicInfo:
    """One recorded topic: its type, message count and offered QoS (rosbags ``Qos``)."""

    name: str
    msg_type: str
    message_count: int
    offered_qos_profiles: list[Qos]


@dataclass(frozen=True)
class RawMessage:
    """One recorded message, still serialised."""

    topic: str
    msg_type: str
    log_time_ns: int
    data: bytes = field(repr=False)


class Bag:
    """A recorded bag directory, read with :class:`rosbags.highlevel.AnyReader`.

    Parameters
    ----------
    path : path-like
        The bag directory (``metadata.yaml`` and the ``.mcap`` files it lists).
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        if not (self.path / "metadata.yaml").is_file():
            raise FileNotFoundError(f"no rosbag2 bag (metadata.yaml) at {self.path}")
        with AnyReader([self.path], default_typestore=typestore()) as reader:
            self.topics = {c.topic: TopicInfo(c.topic, c.msgtype, c.msgcount,
                                              list(c.ext.offered_qos_profiles))
                           for c in reader.connections}
        #: True when the recorder stopped without closing its last split (killed): the messages
        #: since the last closed split are lost; every split listed in metadata.yaml is complete.
        self.unfinished = (self.path / _STAGING).exists()

    @property
    def message_count(self) -> int:
        """Messages in the bag."""
        return sum(info.message_count for info in self.topics.values())

    def _read(self, topics: Iterable[str] | str | None, decode: bool) -> Iterator[tuple]:
        wanted = {topics} if isinstance(topics, str) else (set(topics) if topics else None)
        with AnyReader([self.path], default_typestore=typestore()) as reader:
            connections = [c for c in reader.connections if wanted is None or c.topic in wanted]
            if not connections:  # AnyReader reads every topic when given none
                return
            for connection, log_time, data in reader.messages(connections=connections):
                raw = RawMessage(connection.topic, connection.msgtype, log_time, bytes(data))
                yield raw, reader.deserialize(data, connection.msgtype) if decode else None

    def raw_messages(self, topics: Iterable[str] | str | None = None) -> Iterator[RawMessage]:
        """Serialised messages in log-time order, optionally of some topics only."""
        return (raw for raw, _ in self._read(topics, decode=False))

    def messages(self, topics: Iterable[str] | str | None = None
                 ) -> Iterator[tuple[RawMessage, Any]]:
        """``(raw, decoded)`` pairs in log-time order, decoded with the bag's own definitions."""
        return self._read(topics, decode=True)

    def decoded(self, topic: str) -> list[Any]:
        """All decoded messages of one topic, in log-time order (empty if it is absent)."""
        return [message for _, message in self.messages(topic)]

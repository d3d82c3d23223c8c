"""Write rosbag2 bags (MCAP storage) that survive a killed recorder.

A bag is a directory holding ``metadata.yaml`` and one ``<dir name>_0.mcap`` file, laid out as
rosbag2 (Jazzy, metadata version 9) lays them out, so ``ros2 bag info/play`` on a robot
controller, the ``rosbags`` library and ``mcap-ros2-support`` all read it:

- MCAP header profile ``ros2``; one schema per message type, encoding ``ros2msg``, holding the
  complete definition text read from the installed ``.msg`` files
  (:mod:`aimole_ros.message_definitions`);
- one channel per topic, message encoding ``cdr``, with channel metadata
  ``offered_qos_profiles`` (the YAML rosbag2 writes: a list of profiles with policy names such
  as ``reliable``/``transient_local``) and ``topic_type_hash``;
- payloads serialised by :func:`rclpy.serialization.serialize_message`, trimmed to the exact
  encoding length (:mod:`aimole_ros.cdr_length`), or CDR bytes received from DDS unchanged;
- a ``rosbag2`` metadata record with the serialised bag metadata and ``ROS_DISTRO``, as
  rosbag2's MCAP plugin writes.

:meth:`BagWriter.checkpoint` makes the MCAP file complete on disk and rewrites
``metadata.yaml`` atomically with the counts of exactly what is in the file; a recorder calls it
after every trial result, so a killed recorder leaves a bag with every completed trial.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import yaml

from aimole_ros.cdr_length import serialize_exact
from aimole_ros.mcap_checkpoint import CheckpointedMcapWriter
from aimole_ros.message_definitions import (
    full_message_definition,
    normalize_type_name,
    type_description_hash,
    type_name_of,
)

METADATA_VERSION = 9
ROS_DISTRO = "jazzy"
STORAGE_IDENTIFIER = "mcap"
SERIALIZATION_FORMAT = "cdr"
MCAP_LIBRARY = "aimole_ros bag_writer (rosbag2 storage layout, mcap-python records)"

#: rmw's "unspecified" duration (the default deadline, lifespan and lease duration).
_ZERO_DURATION = {"sec": 0, "nsec": 0}


def qos_profile_dict(qos: Any) -> dict[str, Any]:
    """One QoS profile in rosbag2's metadata form (version 9: policy names, not numbers).

    Parameters
    ----------
    qos
        An :class:`rclpy.qos.QoSProfile`, or a mapping already in rosbag2 form.
    """
    if isinstance(qos, Mapping):
        required = {"history", "depth", "reliability", "durability"}
        missing = required - set(qos)
        if missing:
            raise ValueError(f"QoS mapping lacks {sorted(missing)}")
        profile = {
            "history": str(qos["history"]).lower(),
            "depth": int(qos["depth"]),
            "reliability": str(qos["reliability"]).lower(),
            "durability": str(qos["durability"]).lower(),
            "deadline": dict(qos.get("deadline", _ZERO_DURATION)),
            "lifespan": dict(qos.get("lifespan", _ZERO_DURATION)),
            "liveliness": str(qos.get("liveliness", "system_default")).lower(),
            "liveliness_lease_duration": dict(
                qos.get("liveliness_lease_duration", _ZERO_DURATION)
            ),
            "avoid_ros_namespace_conventions": bool(
                qos.get("avoid_ros_namespace_conventions", False)
            ),
        }
        return profile

    def duration(value: Any) -> dict[str, int]:
        nanoseconds = int(value.nanoseconds)
        return {"sec": nanoseconds // 1_000_000_000, "nsec": nanoseconds % 1_000_000_000}

    return {
        # rclpy's enum names are rmw's policy names in upper case (KEEP_LAST -> keep_last).
        "history": qos.history.name.lower(),
        "depth": int(qos.depth),
        "reliability": qos.reliability.name.lower(),
        "durability": qos.durability.name.lower(),
        "deadline": duration(qos.deadline),
        "lifespan": duration(qos.lifespan),
        "liveliness": qos.liveliness.name.lower(),
        "liveliness_lease_duration": duration(qos.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(qos.avoid_ros_namespace_conventions),
    }


def dump_qos_profiles(profiles: list[dict[str, Any]]) -> str:
    """The ``offered_qos_profiles`` channel-metadata string (YAML list, block style)."""
    if not profiles:
        return ""
    return yaml.safe_dump(profiles, default_flow_style=False, sort_keys=False).strip()


@dataclass
class _Topic:
    name: str
    msg_type: str
    channel_id: int
    qos_profiles: list[dict[str, Any]]
    type_hash: str
    next_sequence: int = 0


class BagWriter:
    """Write one rosbag2 bag directory (MCAP storage), crash-safe at each checkpoint.

    Parameters
    ----------
    bag_dir
        Directory to create. It must not exist yet or be empty (as ``ros2 bag record``).

    Examples
    --------
    >>> from std_msgs.msg import String
    >>> with BagWriter("/tmp/demo_bag") as bag:           # doctest: +SKIP
    ...     bag.add_topic("/chatter", "std_msgs/msg/String", LATCHED_QOS)
    ...     bag.write("/chatter", String(data="hi"), log_time_ns=1)
    """

    def __init__(self, bag_dir: str | os.PathLike[str]) -> None:
        self.bag_dir = Path(bag_dir)
        if self.bag_dir.exists() and any(self.bag_dir.iterdir()):
            raise FileExistsError(f"bag directory {self.bag_dir} exists and is not empty")
        self.bag_dir.mkdir(parents=True, exist_ok=True)
        self.mcap_name = f"{self.bag_dir.name}_0.mcap"
        self._mcap = CheckpointedMcapWriter(
            self.bag_dir / self.mcap_name, profile="ros2", library=MCAP_LIBRARY
        )
        self._schema_ids: dict[str, int] = {}
        self._topics: dict[str, _Topic] = {}
        # Counts of what is on disk (the last checkpoint), for metadata.yaml.
        self._flushed_counts: dict[str, int] = {}
        self._flushed_start = 0
        self._flushed_end = 0
        self._start_time = None
        self._end_time = None
        self._closed = False
        # The serialized metadata tells rosbag2's reader which QoS encoding (version 9) the
        # channel metadata uses, so it is written before any channel.
        self._mcap.add_metadata("rosbag2", self._mcap_metadata_record())
        self.checkpoint()

    # -- topics -------------------------------------------------------------------------------
    def add_topic(self, topic: str, msg_type: str, qos: Any | list[Any]) -> None:
        """Register a topic with its type (``pkg/msg/Name``) and offered QoS profile(s)."""
        self._check_open()
        if not topic.startswith("/"):
            raise ValueError(f"topic names in a bag are absolute; got {topic!r}")
        if topic in self._topics:
            raise ValueError(f"topic {topic} is already registered")
        msg_type = normalize_type_name(msg_type)
        if msg_type not in self._schema_ids:
            definition = full_message_definition(msg_type)
            self._schema_ids[msg_type] = self._mcap.add_schema(
                msg_type, "ros2msg", definition.encode("utf-8")
            )
        profiles = [qos_profile_dict(q) for q in (qos if isinstance(qos, list) else [qos])]
        type_hash = type_description_hash(msg_type)
        channel_metadata = {"offered_qos_profiles": dump_qos_profiles(profiles)}
        if type_hash:
            channel_metadata["topic_type_hash"] = type_hash
        channel_id = self._mcap.add_channel(
            topic, SERIALIZATION_FORMAT, self._schema_ids[msg_type], channel_metadata
        )
        self._topics[topic] = _Topic(topic, msg_type, channel_id, profiles, type_hash)
        self._flushed_counts.setdefault(topic, 0)

    @property
    def topics(self) -> dict[str, str]:
        """Registered topics: name -> type."""
        return {name: t.msg_type for name, t in self._topics.items()}

    # -- messages -----------------------------------------------------------------------------
    def write(
        self,
        topic: str,
        message: Any,
        log_time_ns: int,
        publish_time_ns: int | None = None,
    ) -> None:
        """Queue one message on a registered topic.

        Parameters
        ----------
        topic
            Registered topic name.
        message
            A message object of the topic's type (serialised with rclpy's serializer) or its
            CDR bytes (as a raw subscription delivers them, stored unchanged).
        log_time_ns
            Receive time [ns since the epoch]: the bag's time axis.
        publish_time_ns
            Send time [ns]; defaults to ``log_time_ns``.
        """
        self._check_open()
        try:
            entry = self._topics[topic]
        except KeyError:
            raise ValueError(f"topic {topic} is not registered in {self.bag_dir}") from None
        if isinstance(message, (bytes, bytearray, memoryview)):
            data = bytes(message)
        else:
            if type_name_of(message) != entry.msg_type:
                raise ValueError(
                    f"{topic} carries {entry.msg_type}, got a {type_name_of(message)}"
                )
            data = serialize_exact(message)
        publish = log_time_ns if publish_time_ns is None else publish_time_ns
        self._mcap.add_message(entry.channel_id, int(log_time_ns), int(publish), data,
                               sequence=entry.next_sequence)
        entry.next_sequence += 1
        self._start_time = log_time_ns if self._start_time is None else min(
            self._start_time, log_time_ns)
        self._end_time = log_time_ns if self._end_time is None else max(
            self._end_time, log_time_ns)

    @property
    def pending_messages(self) -> int:
        """Messages not yet on disk (lost if the process dies before the next checkpoint)."""
        return self._mcap.pending_messages

    # -- persistence --------------------------------------------------------------------------
    def checkpoint(self) -> None:
        """Put every queued message on disk; the bag then opens in any reader.

        The MCAP file is completed first, then ``metadata.yaml`` is replaced atomically, so the
        metadata never counts a message that is not in the file (a process killed between the
        two leaves a ``metadata.yaml`` one checkpoint behind the file). Data reach the page
        cache, which survives the process; :meth:`close` also syncs them to the disk.
        """
        self._check_open()
        self._mcap.checkpoint()
        self._mark_flushed()
        self._write_metadata_yaml()

    def close(self) -> None:
        """Write the final metadata record, checkpoint and close (idempotent)."""
        if self._closed:
            return
        self._mcap.checkpoint()
        self._mark_flushed()  # the final metadata record describes every message
        self._mcap.add_metadata("rosbag2", self._mcap_metadata_record())
        self._mcap.close()
        self._mark_flushed()
        self._write_metadata_yaml()
        self._closed = True

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # -- internals ----------------------------------------------------------------------------
    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"bag {self.bag_dir} is closed")

    def _mark_flushed(self) -> None:
        counts = self._mcap.channel_message_counts
        for name, entry in self._topics.items():
            self._flushed_counts[name] = counts.get(entry.channel_id, 0)
        self._flushed_start = self._start_time or 0
        self._flushed_end = self._end_time or 0

    def bag_metadata(self) -> dict[str, Any]:
        """The ``rosbag2_bagfile_information`` mapping of what is on disk."""
        total = sum(self._flushed_counts.values())
        start = self._flushed_start if total else 0
        duration = (self._flushed_end - self._flushed_start) if total else 0
        return {
            "version": METADATA_VERSION,
            "storage_identifier": STORAGE_IDENTIFIER,
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": total,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": entry.name,
                        "type": entry.msg_type,
                        "serialization_format": SERIALIZATION_FORMAT,
                        "offered_qos_profiles": entry.qos_profiles,
                        "type_description_hash": entry.type_hash,
                    },
                    "message_count": self._flushed_counts[entry.name],
                }
                for entry in self._topics.values()
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.mcap_name],
            "files": [
                {
                    "path": self.mcap_name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": total,
                }
            ],
            "custom_data": {},
            "ros_distro": ROS_DISTRO,
        }

    def _mcap_metadata_record(self) -> dict[str, str]:
        return {
            "serialized_metadata": yaml.safe_dump(
                self.bag_metadata(), default_flow_style=False, sort_keys=False
            ),
            "ROS_DISTRO": ROS_DISTRO,
        }

    def _write_metadata_yaml(self) -> None:
        text = yaml.safe_dump(
            {"rosbag2_bagfile_information": self.bag_metadata()},
            default_flow_style=False,
            sort_keys=False,
        )
        tmp = self.bag_dir / "metadata.yaml.tmp"
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, self.bag_dir / "metadata.yaml")  # atomic: old or new, never half

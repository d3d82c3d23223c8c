"""ROS 2 node ``recorder``: every topic of an experiment into a crash-safe rosbag2 MCAP bag.

Subscribes to every topic of :data:`aimole_ros.topics.EXPERIMENT_TOPICS` with the reliability
and durability its publisher offers (transient-local for the one-off messages, so a reference or
input published before the recorder matched is still recorded) and a keep-all history, so a
burst of lockstep joint states is queued rather than overwritten. Subscriptions are raw: the
CDR bytes the publisher's rclpy serializer produced go into the bag unchanged.

The bag (:class:`aimole_ros.bag_writer.BagWriter`) is checkpointed after every
``/aimole/trial_result`` and every ``flush_period`` seconds, so a recorder killed at any time
leaves a bag that opens in every reader and holds every completed trial. SIGINT and SIGTERM
close it cleanly.

Parameters
----------
bag_dir : string        directory to create for the bag (default ``aimole_bag_<UTC time>``)
flush_period : double   seconds between checkpoints besides those after trial results
"""

from __future__ import annotations

import sys
import time
from datetime import datetime, timezone

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile

from aimole_ros import topics
from aimole_ros.bag_writer import BagWriter
from aimole_ros.message_definitions import message_class
from aimole_ros.node_main import node_arguments, spin_until_shutdown

NODE_NAME = "recorder"


def recording_qos(offered: QoSProfile) -> QoSProfile:
    """Subscription QoS that matches a publisher's offer and never overwrites a sample."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL,
        depth=offered.depth,
        reliability=offered.reliability,
        durability=offered.durability,
    )


class RecorderNode(Node):
    """Writes every experiment topic to a bag; see the module docstring."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        default_dir = "aimole_bag_" + datetime.now(timezone.utc).strftime("%Y%m%d_%H%M%S")
        self.declare_parameter("bag_dir", default_dir)
        self.declare_parameter("flush_period", 1.0)
        bag_dir = str(self.get_parameter("bag_dir").value) or default_dir
        flush_period = float(self.get_parameter("flush_period").value)
        if not flush_period > 0.0:
            raise ValueError(f"flush_period must be positive, got {flush_period}")
        self.bag = BagWriter(bag_dir)
        self.trials_recorded = 0
        for topic, (msg_type, qos) in topics.EXPERIMENT_TOPICS.items():
            self.bag.add_topic(topic, msg_type, qos)
            self.create_subscription(
                message_class(msg_type),
                topic,
                self._callback_for(topic),
                recording_qos(qos),
                raw=True,
            )
        self.bag.checkpoint()  # schemas and channels on disk before the first message
        self.create_timer(flush_period, self._periodic_checkpoint)
        self.get_logger().info(
            f"recording {len(topics.EXPERIMENT_TOPICS)} topics to {self.bag.bag_dir}"
        )

    def _callback_for(self, topic: str):
        is_trial_result = topic == topics.TRIAL_RESULT

        def record(data: bytes) -> None:
            self.bag.write(topic, data, log_time_ns=time.time_ns())
            if is_trial_result:
                # A completed trial must survive a crash from now on.
                self.bag.checkpoint()
                self.trials_recorded += 1

        return record

    def _periodic_checkpoint(self) -> None:
        if self.bag.pending_messages:
            self.bag.checkpoint()

    def close(self) -> None:
        """Write everything received and close the bag."""
        self.bag.close()
        # Printed, not logged: after a signal the context (and /rosout) is already shut down.
        print(
            f"[{NODE_NAME}] bag {self.bag.bag_dir} closed: "
            f"{self.trials_recorded} trial results recorded",
            file=sys.stderr,
        )


def main(args: list[str] | None = None) -> None:
    """Record until SIGINT or SIGTERM, then close the bag."""
    rclpy.init(args=node_arguments("recorder", __doc__, args))
    node = RecorderNode()
    try:
        spin_until_shutdown(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.close()
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()

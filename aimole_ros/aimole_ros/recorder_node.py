"""ROS 2 node ``recorder``: every topic of an experiment into a split rosbag2 MCAP bag.

Subscribes to every topic of :data:`aimole_ros.topics.EXPERIMENT_TOPICS` with the reliability
and durability its publisher offers (transient-local for the one-off messages, so a reference or
input published before the recorder matched is still recorded) and a keep-all history, so a
burst of lockstep joint states is queued rather than overwritten. Subscriptions are raw: the
CDR bytes the publisher's rclpy serializer produced go into the bag unchanged.

The bag (:class:`aimole_ros.bag.BagWriter`) closes its current ``.mcap`` file after every
``/aimole/trial_result`` and every ``split_period`` seconds, so a recorder killed at any time
leaves a bag whose files are all complete and hold every completed trial. SIGINT and SIGTERM
close it cleanly.
"""

from __future__ import annotations

import sys
import time
from datetime import datetime, timezone

from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile

from aimole_ros import topics
from aimole_ros.bag import BagWriter, message_class
from aimole_ros.node_main import run_node
from aimole_ros.parameters import Param, declare_parameters

NODE_NAME = "recorder"
PARAMETERS = (
    Param("bag_dir", "", "directory to create for the bag; empty: aimole_bag_<UTC time>"),
    Param("split_period", 30.0, "longest time a message waits in the open file [s]", 0.01),
)


def recording_qos(offered: QoSProfile) -> QoSProfile:
    """Subscription QoS that matches a publisher's offer and never overwrites a sample."""
    return QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=offered.depth,
                      reliability=offered.reliability, durability=offered.durability)


class RecorderNode(Node):
    """Writes every experiment topic to a bag; see the module docstring."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        values = declare_parameters(self, PARAMETERS)
        bag_dir = values["bag_dir"] or "aimole_bag_" + datetime.now(timezone.utc).strftime(
            "%Y%m%d_%H%M%S")
        self.bag = BagWriter(bag_dir, topics.EXPERIMENT_TOPICS)
        self.trials_recorded = 0
        for topic, (msg_type, qos) in topics.EXPERIMENT_TOPICS.items():
            self.create_subscription(message_class(msg_type), topic, self._callback_for(topic),
                                     recording_qos(qos), raw=True)
        self.create_timer(values["split_period"], self.bag.split)
        self.get_logger().info(
            f"recording {len(topics.EXPERIMENT_TOPICS)} topics to {self.bag.bag_dir}")

    def _callback_for(self, topic: str):
        def record(data: bytes) -> None:
            self.bag.write(topic, data, log_time_ns=time.time_ns())
            if topic == topics.TRIAL_RESULT:
                self.bag.split()  # a completed trial must survive a crash
                self.trials_recorded += 1

        return record

    def close(self) -> None:
        """Write everything received and close the bag."""
        self.bag.close()
        # Printed, not logged: after a signal the context (and /rosout) is already shut down.
        print(f"[{NODE_NAME}] bag {self.bag.bag_dir} closed: {self.trials_recorded} trial "
              "results recorded", file=sys.stderr)


def main(args: list[str] | None = None) -> None:
    """Record until SIGINT or SIGTERM, then close the bag."""
    run_node(NODE_NAME, __doc__, args, PARAMETERS, RecorderNode)


if __name__ == "__main__":
    main()

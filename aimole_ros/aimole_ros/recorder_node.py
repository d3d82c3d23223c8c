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

Disk space (:mod:`aimole_ros.disk_space`): the recorder refuses to start with less than
``min_free_bytes`` free where the bag goes, checks again at every split and every
``space_check_period`` seconds, and stops when space runs short, the bag outgrows
``max_bag_bytes`` (if set) or a write fails (a full disk, a file-size limit): it drops the unfinished split, keeps every closed one listed in
``metadata.yaml``, says so in one line and exits with code 4. ``aimole experiment`` then stops the
trial manager (zero torque); started by the launch file, the trial manager aborts the running
trial because the recorder has left.

It publishes, latched on ``/aimole/recorder_matched``, the publishers each subscription is matched
with (:data:`aimole_ros.topics.RECORDER_MATCHED`); the trial manager streams no trial before its
own publishers and the learner's are listed.

A heartbeat publisher on ``/aimole/recorder_alive`` offers an automatic-liveliness lease
(:data:`aimole_ros.topics.RECORDER_LEASE_S`): a recorder that dies however it dies (SIGKILL
too) is noticed by the trial manager within the lease, and the trial it would not record is
aborted.
"""

from __future__ import annotations

import signal
import sys
import time
from datetime import datetime, timezone

from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile
from std_msgs.msg import Empty

from aimole_ros import topics
from aimole_ros.bag import BagWriter, message_class
from aimole_ros.disk_space import space_problem
from aimole_ros.matched_publishers import MatchedReport
from aimole_ros.node_main import run_node
from aimole_ros.parameters import Param, declare_parameters

NODE_NAME = "recorder"
PARAMETERS = (
    Param("bag_dir", "", "directory to create for the bag; empty: aimole_bag_<UTC time>"),
    Param("split_period", 30.0, "longest time a message waits in the open file [s]", 0.01),
    Param("min_free_bytes", 50_000_000, "least free space on the bag's file system [bytes]; "
          "below it the recorder stops", 0),
    Param("max_bag_bytes", 0, "largest bag [bytes]; beyond it the recorder stops after the "
          "split that crossed it; 0 for no limit", 0),
    Param("space_check_period", 1.0, "how often free space is checked [s]", 0.01),
)
#: Exit code of a recorder that stopped for want of disk space or after a write error.
EXIT_NO_SPACE = 4
#: How often the graph is read for publishers the subscriptions were matched with [s].
_REPORT_PERIOD_S = 0.1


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
        self._min_free, self._max_bag = int(values["min_free_bytes"]), int(values["max_bag_bytes"])
        problem = space_problem(bag_dir, self._min_free)
        if problem is not None:
            raise ValueError(problem)
        self.bag = BagWriter(bag_dir, topics.EXPERIMENT_TOPICS)
        self.trials_recorded = 0
        self.failure: str | None = None  # why recording stopped early
        subscriptions = {}
        for topic, (msg_type, offered) in topics.EXPERIMENT_TOPICS.items():
            qos = recording_qos(offered)
            subscriptions[topic] = (self.create_subscription(
                message_class(msg_type), topic, self._callback_for(topic), qos, raw=True), qos)
        # which publishers each subscription is matched with (aimole_ros.matched_publishers)
        self._matched = MatchedReport(self, topics.RECORDER_MATCHED, subscriptions)
        self.create_timer(_REPORT_PERIOD_S, self._matched.update)
        # Alive while this process is: the trial manager stops when the lease runs out.
        self._heartbeat = self.create_publisher(Empty, topics.RECORDER_ALIVE, topics.RECORDER_ALIVE_QOS)
        self.create_timer(values["split_period"], lambda: self._guarded(self.bag.split))
        self.create_timer(values["space_check_period"], self._check_space)
        self.get_logger().info(
            f"recording {len(topics.EXPERIMENT_TOPICS)} topics to {self.bag.bag_dir}")

    def _callback_for(self, topic: str):
        def record(data: bytes) -> None:
            if self.failure is None:
                self._guarded(lambda: self.bag.write(topic, data, log_time_ns=time.time_ns()))
            if topic == topics.TRIAL_RESULT and self.failure is None:
                self._guarded(self.bag.split)  # a completed trial must survive a crash
                if self.failure is None:
                    self.trials_recorded += 1
                    self._check_space()

        return record

    def _guarded(self, write) -> None:
        """Run a bag operation; a write error stops the recording (see the module docstring)."""
        try:
            write()
        except OSError as error:
            self._stop(f"cannot write the bag: {error.strerror or error}")

    def _check_space(self) -> None:
        problem = None if self.failure else space_problem(self.bag.bag_dir, self._min_free,
                                                          self._max_bag)
        if problem is not None:
            self._stop(problem)

    def _stop(self, reason: str) -> None:
        if self.failure is not None:
            return
        self.failure = reason
        self.bag.abandon()
        print(f"[{NODE_NAME}] recording stopped: {reason}; the bag {self.bag.bag_dir} keeps the "
              f"{self.trials_recorded} trials recorded before", file=sys.stderr)
        self.context.try_shutdown()  # ends the spin; main exits with EXIT_NO_SPACE

    def close(self) -> None:
        """Write everything received and close the bag."""
        if self.failure is not None:
            return  # already said why it stopped; the bag keeps what was closed
        self._guarded(self.bag.close)
        if self.failure is not None:
            return
        # Printed, not logged: after a signal the context (and /rosout) is already shut down.
        print(f"[{NODE_NAME}] bag {self.bag.bag_dir} closed: {self.trials_recorded} trial "
              "results recorded", file=sys.stderr)


def main(args: list[str] | None = None) -> None:
    """Record until SIGINT or SIGTERM, then close the bag; exit 4 if recording failed."""
    # A file-size limit must fail the write (an OSError the recorder handles), not kill it.
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    started: list[RecorderNode] = []
    run_node(NODE_NAME, __doc__, args, PARAMETERS,
             lambda: started.append(RecorderNode()) or started[-1])
    if started and started[0].failure is not None:
        raise SystemExit(EXIT_NO_SPACE)


if __name__ == "__main__":
    main()

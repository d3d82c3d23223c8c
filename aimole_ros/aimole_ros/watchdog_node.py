"""ROS 2 node ``watchdog``: zero torque when the process that streams torques dies mid-trial.

A separate, minimal process that holds no learning state. It subscribes to
``/effort_controller/commands`` asking for an automatic-liveliness lease of
``liveliness_lease`` seconds; the trial manager's command publisher offers a shorter one
(:data:`aimole_ros.topics.COMMAND_QOS`), so DDS reports the death of the streaming process (a
SIGKILL, a crash, a frozen machine's lost heartbeat) as a liveliness change within the lease (or
as the publisher's unmatching, if DDS notices the dead process first), without any polling. If the last command on the topic was a non-zero torque at that moment, the
watchdog

1. publishes zero torque on ``/effort_controller/commands``;
2. publishes a notice of it naming the trial on ``/aimole/watchdog_zeroed``
   (:data:`aimole_ros.topics.WATCHDOG_ZEROED`): a streamer that had only stalled (a live
   process's DDS was seen silent for about a second) aborts that trial, whose torques the arm
   did not get, and records it;
3. publishes the cut trial on ``/aimole/trial_result`` as aborted (what was applied and measured
   up to the death, padded as the trial manager pads an aborted trial), so the recorder keeps
   it and the learner does not learn from it: ``record_grace`` seconds later (by default the
   lease), unless the trial's own record arrived meanwhile, and not while the streamer's
   liveliness is back;
4. logs the reason.

It follows ``/aimole/input_trajectory``, ``/joint_states`` and ``/aimole/trial_result`` to know
the trial in progress (:class:`aimole_ros.watchdog.TrialInProgress`).

DDS reports the death only of a publisher the watch is matched with, and discovery matches each
pair of endpoints on its own (on a loaded machine seconds after the processes start). So the
watchdog publishes, latched on ``/aimole/watchdog_watching``, the endpoint ids of the command
publishers of other nodes its watch is matched with, whenever that set changes
(:mod:`aimole_ros.matched_publishers`); a trial manager whose ``watchdog_node`` is
set streams no trial before its own command publisher is in it.

On a real arm this node is a second line only: the arm's own controller must stop on a command
timeout, because the watchdog shares the controller PC and its network with the trial manager
(see the README, "Safety on a real arm").
"""

from __future__ import annotations

import numpy as np
from aimole_msgs.msg import InputTrajectory, TrialResult
from rclpy.duration import Duration
from rclpy.event_handler import (QoSLivelinessChangedInfo, QoSSubscriptionMatchedInfo,
                                 SubscriptionEventCallbacks)
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import LivelinessPolicy, QoSProfile
from scara_task import JOINT_NAMES
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from aimole_ros import topics
from aimole_ros.conversions import (MessageError, effort_command_msg, input_trajectory_from_msg,
                                    joint_state_sample, trial_result_to_msg)
from aimole_ros.node_main import run_node
from aimole_ros.parameters import Param, declare_parameters
from aimole_ros.matched_publishers import MatchedReport
from aimole_ros.watchdog import TrialInProgress, zero_notice

NODE_NAME = "watchdog"
#: The cause its zero and its record of a cut trial give.
STREAMER_LOST = (f"torque streamer lost (a publisher of {topics.EFFORT_COMMANDS} missed its "
                 "liveliness lease with a non-zero torque commanded): watchdog commanded zero torque")
# How often the graph is read for command publishers that appeared or left [s].
_REPORT_PERIOD_S = 0.1
PARAMETERS = (
    Param("joint_names", list(JOINT_NAMES), "joints, in the effort controller's command order",
          kind=Parameter.Type.STRING_ARRAY),
    Param("experiment_id", "", "follow only input trajectories that carry this id (as the "
          "trial manager does); empty: all"),
    Param("liveliness_lease", 0.5, "longest silence of the torque streamer's DDS liveliness "
          f"before it counts as dead [s] (at least its offer, {topics.COMMAND_LEASE_S} s)",
          topics.COMMAND_LEASE_S, 60.0),
    Param("record_grace", 0.0, "how long after a loss to wait for the trial's own record before "
          "publishing the watchdog's [s]; 0: the liveliness lease", 0.0, 600.0),
)


def watch_qos(lease_s: float) -> QoSProfile:
    """Command-topic subscription QoS that asks for an automatic-liveliness lease.

    Parameters
    ----------
    lease_s : float
        Requested lease [s]; must not be shorter than the publishers' offer.

    Returns
    -------
    rclpy.qos.QoSProfile
    """
    offered = topics.COMMAND_QOS
    return QoSProfile(history=offered.history, depth=offered.depth,
                      reliability=offered.reliability, durability=offered.durability,
                      liveliness=LivelinessPolicy.AUTOMATIC,
                      liveliness_lease_duration=Duration(seconds=lease_s))


class WatchdogNode(Node):
    """Commands zero torque when a command publisher dies mid-trial; see the module docstring."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        values = declare_parameters(self, PARAMETERS)
        self._trial = TrialInProgress(tuple(values["joint_names"]))
        self._experiment_id = values["experiment_id"]
        self._command_pub = self.create_publisher(Float64MultiArray, topics.EFFORT_COMMANDS,
                                                  topics.COMMAND_QOS)
        self._result_pub = self.create_publisher(TrialResult, topics.TRIAL_RESULT,
                                                 topics.RESULT_QOS)
        self._zeroed_pub = self.create_publisher(String, topics.WATCHDOG_ZEROED,
                                                 topics.RESULT_QOS)
        self._lease_s = float(values["liveliness_lease"])
        self._grace_s = float(values["record_grace"]) or self._lease_s
        self._alive = 0  # command publishers alive, as the last liveliness event counted them
        self._record_timer = None  # armed while a cut trial's record waits (_record_cut_trial)
        self._alive_when_lost = 0
        qos = watch_qos(self._lease_s)
        watch = self.create_subscription(
            Float64MultiArray, topics.EFFORT_COMMANDS, self._on_command, qos,
            event_callbacks=SubscriptionEventCallbacks(liveliness=self._on_liveliness,
                                                       matched=self._on_matched))
        self._watching = MatchedReport(self, topics.WATCHDOG_WATCHING,
                                       {topics.EFFORT_COMMANDS: (watch, qos)})
        self.create_subscription(JointState, topics.JOINT_STATES, self._on_state, topics.STREAM_QOS)
        self.create_subscription(InputTrajectory, topics.INPUT_TRAJECTORY, self._on_input,
                                 topics.LATCHED_READER_QOS)
        self.create_subscription(TrialResult, topics.TRIAL_RESULT, self._on_result,
                                 topics.RESULT_QOS)
        self.create_timer(_REPORT_PERIOD_S, self._report_watched)
        self.get_logger().info(f"watching {topics.EFFORT_COMMANDS} (liveliness lease "
                               f"{values['liveliness_lease']} s)")
        self._report_watched()

    def _report_watched(self) -> None:
        """Publish the command publishers the watch is matched with, when they changed
        (:func:`aimole_ros.matched_publishers.matched_publishers`)."""
        if self._watching.update():
            count = len(self._watching.matched[topics.EFFORT_COMMANDS])
            self.get_logger().info(f"matched with {count} command publisher{'s' * (count != 1)}")

    def _on_command(self, msg: Float64MultiArray) -> None:
        self._trial.on_command(np.asarray(msg.data, dtype=float))

    def _on_state(self, msg: JointState) -> None:
        try:
            self._trial.on_state(joint_state_sample(msg, self._trial.joint_names))
        except MessageError:
            pass  # the trial manager rejects and logs it

    def _on_input(self, msg: InputTrajectory) -> None:
        if self._experiment_id and msg.header.frame_id != self._experiment_id:
            return  # not this experiment's learner: the trial manager ignores it too
        try:
            self._trial.on_input(input_trajectory_from_msg(msg, self._trial.joint_names))
        except MessageError:
            pass  # the trial manager rejects and logs it

    def _on_result(self, msg: TrialResult) -> None:
        self._trial.on_result(msg.reference_name, msg.trial_index)
        if self._record_timer is not None and not self._trial.streaming:
            self._stop_waiting()
            self.get_logger().info(f"{msg.reference_name} trial {msg.trial_index} recorded by "
                                   "its streamer: the watchdog writes no record")

    def _on_liveliness(self, info: QoSLivelinessChangedInfo) -> None:
        self._alive = info.alive_count
        if info.alive_count_change < 0 or info.not_alive_count_change > 0:
            self._publisher_lost(f"liveliness: {info.alive_count} alive, {info.not_alive_count} not")

    def _on_matched(self, info: QoSSubscriptionMatchedInfo) -> None:
        self._report_watched()
        # DDS may drop a dead process's publisher (unmatch) before its lease runs out
        if info.current_count_change < 0:
            self._publisher_lost(f"unmatched: {info.current_count} publishers left")

    def _publisher_lost(self, event: str) -> None:
        self.get_logger().info(f"a command publisher was lost ({event}); last command "
                               f"{None if self._trial.last_command is None else self._trial.last_command.tolist()}")
        if not self._trial.needs_zero():
            return
        self._command_pub.publish(effort_command_msg(np.zeros(len(self._trial.joint_names))))
        self._trial.on_command(np.zeros(len(self._trial.joint_names)))
        self._alive_when_lost = self._alive
        trial = self._trial.aborted_trial(STREAMER_LOST)
        if trial is not None:  # at once: a stalled streamer must not go on with that trial
            self._zeroed_pub.publish(String(data=zero_notice(trial.trial_index,
                                                             trial.reference_name)))
        # Logged once every reader (the arm, the recorder) has it: the log line means "delivered".
        self._command_pub.wait_for_all_acked(Duration(seconds=topics.ACK_TIMEOUT_S))
        if trial is None:
            self.get_logger().error(f"{STREAMER_LOST}; no trial was in progress")
            return
        self.get_logger().warning(f"{STREAMER_LOST}; the trial's record follows unless its streamer "
                                  f"records it within {self._grace_s} s")
        if self._record_timer is None:
            self._record_timer = self.create_timer(self._grace_s, self._record_cut_trial)

    def _stop_waiting(self) -> None:
        self.destroy_timer(self._record_timer)
        self._record_timer = None

    def _record_cut_trial(self) -> None:
        """Publish the cut trial's aborted record ``record_grace`` after the loss, unless the
        streamer's liveliness is back (it owns its trial: checked again after each grace)."""
        if self._alive > self._alive_when_lost:
            return  # it owns its trial; should it be lost again, the wait goes on
        self._stop_waiting()
        trial = self._trial.aborted_trial(STREAMER_LOST)
        if trial is None:
            return
        self.get_logger().error(f"{trial.reference_name} trial {trial.trial_index} ABORTED: "
                                f"{trial.abort_reason}")
        self._result_pub.publish(trial_result_to_msg(trial, self.get_clock().now().to_msg()))
        self._result_pub.wait_for_all_acked(Duration(seconds=topics.ACK_TIMEOUT_S))
        self._trial.on_result(trial.reference_name, trial.trial_index)


def main(args: list[str] | None = None) -> None:
    """Watch the command stream until SIGINT or SIGTERM."""
    run_node(NODE_NAME, __doc__, args, PARAMETERS, WatchdogNode)


if __name__ == "__main__":
    main()

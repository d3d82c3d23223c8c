"""Names and quality-of-service profiles of every topic and service of the AI-MOLE rig.

One table shared by the nodes, the recorder and the replay tool, so that a publisher and its
subscribers (and the bag's ``offered_qos_profiles``) can never disagree: :data:`EXPERIMENT_TOPICS`
(and the reset service ``/scara/reset``, ``std_srvs/srv/Trigger``, and the action
``/aimole/learn_motion``, ``aimole_msgs/action/LearnMotion``).

The streaming topics are reliable with a deep queue because the lockstep simulator answers
every command with exactly one joint state: a dropped sample would stall the trial.
The one-off messages (reference, input trajectory, learner configuration) are transient-local
so that a subscriber that joins late (discovery is not instant) still gets the latest one.
"""

from __future__ import annotations

from rclpy.duration import Duration
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                       ReliabilityPolicy)

JOINT_STATES = "/joint_states"
EFFORT_COMMANDS = "/effort_controller/commands"
REFERENCE = "/aimole/reference"
INPUT_TRAJECTORY = "/aimole/input_trajectory"
TRIAL_RESULT = "/aimole/trial_result"
PROGRESS = "/aimole/progress"
LEARNER_CONFIG = "/aimole/learner_config"
RESET_SERVICE = "/scara/reset"
#: The recorder's heartbeat (``std_msgs/msg/Empty``, never published, not recorded): its
#: publisher only offers an automatic-liveliness lease, so that the trial manager learns within
#: :data:`RECORDER_LEASE_S` that the recorder process died; DDS drops a killed process's
#: subscriptions from the graph only after the participant lease (20 s by default).
RECORDER_ALIVE = "/aimole/recorder_alive"
#: The watchdog's report (``std_msgs/msg/String``, latched, not recorded): the endpoint ids
#: (:mod:`aimole_ros.matched_publishers`) of the command publishers its liveliness watch is
#: matched with, one ``<topic> <endpoint id>`` line each. A trial manager with ``watchdog_node``
#: streams no trial before its own command publisher is listed: DDS discovers each pair of
#: endpoints on its own, and a watch not yet matched with the streaming publisher would never
#: learn of its death.
WATCHDOG_WATCHING = "/aimole/watchdog_watching"
#: The watchdog's notice (``std_msgs/msg/String``, ``"<trial index> <reference name>"``, not
#: latched, not recorded) that it commanded zero torque in that trial: the streamer's liveliness
#: had lapsed. A trial manager that was only stalled and runs on learns from it that the arm
#: did not get the trial's torques as it would record them, and aborts the trial.
WATCHDOG_ZEROED = "/aimole/watchdog_zeroed"
#: The recorder's report (``std_msgs/msg/String``, latched, not recorded), in the same form: the
#: publishers of the experiment topics its subscriptions are matched with. A trial manager with
#: ``recorder_node`` streams no trial before its own publishers and the learner's are listed: a
#: message sent to a recorder not yet matched with its publisher is not in the bag (a
#: transient-local one arrives once they match, if they match before the recorder stops).
RECORDER_MATCHED = "/aimole/recorder_matched"
#: The action ``aimole_msgs/action/LearnMotion`` of the trial manager.
LEARN_MOTION = "/aimole/learn_motion"


def _reliable(depth: int, durability: DurabilityPolicy) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=durability)


STREAM_QOS = _reliable(1000, DurabilityPolicy.VOLATILE)
LATCHED_QOS = _reliable(1, DurabilityPolicy.TRANSIENT_LOCAL)
#: Subscription side of a latched topic with several publishers: each publisher keeps its
#: latest sample, the reader a queue, so that one publisher's samples cannot overwrite another's.
LATCHED_READER_QOS = _reliable(100, DurabilityPolicy.TRANSIENT_LOCAL)
#: The learner's input trajectories: latched with the last :data:`INPUT_HISTORY` inputs, so that
#: a subscriber matched late still gets every input since (DDS pairs each publisher with each
#: subscriber on its own: the trial manager seeing the recorder on the graph does not mean that
#: the learner is matched with it yet; with one latched sample, a recorder that a loaded
#: machine matches with the learner after the learner's second input misses the first).
INPUT_HISTORY = 16
INPUT_QOS = _reliable(INPUT_HISTORY, DurabilityPolicy.TRANSIENT_LOCAL)
RESULT_QOS = _reliable(10, DurabilityPolicy.VOLATILE)
PROGRESS_QOS = _reliable(100, DurabilityPolicy.VOLATILE)
#: Torque commands: the stream's QoS with an automatic liveliness lease, so that a subscriber
#: that asks for a lease (the watchdog) is told within it when the streaming process dies. A
#: subscriber without a lease (a stock ros2_control controller) matches it unchanged.
COMMAND_LEASE_S = 0.2
COMMAND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STREAM_QOS.depth,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE,
                         liveliness=LivelinessPolicy.AUTOMATIC,
                         liveliness_lease_duration=Duration(seconds=COMMAND_LEASE_S))
#: Lease of the recorder's heartbeat [s]. A live process's DDS was seen silent for 1.0-1.1 s
#: (a trial manager twice, a recorder once, on a machine without load too); that matches the
#: 1 s health-check timeout of Fast DDS's shared-memory ports, the transport rmw_fastrtps uses
#: with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, though the cause is not shown. A 1 s
#: lease aborted an experiment on such a silence; this one is three times the longest seen.
RECORDER_LEASE_S = 3.0
#: Longest wait for the readers to acknowledge a zero command or an aborted or last trial record
#: before the node goes on (the watchdog) or exits (the trial manager) [s]: a reliable sample
#: still unsent when a process exits is lost, and a killed reader never acknowledges.
ACK_TIMEOUT_S = 1.0
RECORDER_ALIVE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                                reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.VOLATILE,
                                liveliness=LivelinessPolicy.AUTOMATIC,
                                liveliness_lease_duration=Duration(seconds=RECORDER_LEASE_S))

#: Topics whose messages move an arm: the torque commands, and the input trajectory that a trial
#: manager executes. A replay leaves them out unless asked (``aimole replay --include-commands``).
COMMAND_TOPICS: tuple[str, ...] = (EFFORT_COMMANDS, INPUT_TRAJECTORY)

#: Every topic of an experiment: name -> (type string as in a bag, QoS it is published with).
EXPERIMENT_TOPICS: dict[str, tuple[str, QoSProfile]] = {
    JOINT_STATES: ("sensor_msgs/msg/JointState", STREAM_QOS),
    EFFORT_COMMANDS: ("std_msgs/msg/Float64MultiArray", COMMAND_QOS),
    REFERENCE: ("trajectory_msgs/msg/JointTrajectory", LATCHED_QOS),
    INPUT_TRAJECTORY: ("aimole_msgs/msg/InputTrajectory", INPUT_QOS),
    TRIAL_RESULT: ("aimole_msgs/msg/TrialResult", RESULT_QOS),
    PROGRESS: ("aimole_msgs/msg/LearningProgress", PROGRESS_QOS),
    LEARNER_CONFIG: ("std_msgs/msg/String", LATCHED_QOS),
}

"""Names and quality-of-service profiles of every topic and service of the AI-MOLE rig.

One table shared by the nodes, the recorder and the replay tool, so that a publisher and its
subscribers (and the bag's ``offered_qos_profiles``) can never disagree: :data:`EXPERIMENT_TOPICS`
(and the reset service ``/scara/reset``, ``std_srvs/srv/Trigger``).

The streaming topics are reliable with a deep queue because the lockstep simulator answers
every command with exactly one joint state: a dropped sample would stall the trial.
The one-off messages (reference, input trajectory, learner configuration) are transient-local
so that a subscriber that joins late (discovery is not instant) still gets the latest one.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

JOINT_STATES = "/joint_states"
EFFORT_COMMANDS = "/effort_controller/commands"
REFERENCE = "/aimole/reference"
INPUT_TRAJECTORY = "/aimole/input_trajectory"
TRIAL_RESULT = "/aimole/trial_result"
PROGRESS = "/aimole/progress"
LEARNER_CONFIG = "/aimole/learner_config"
RESET_SERVICE = "/scara/reset"


def _reliable(depth: int, durability: DurabilityPolicy) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=durability)


STREAM_QOS = _reliable(1000, DurabilityPolicy.VOLATILE)
LATCHED_QOS = _reliable(1, DurabilityPolicy.TRANSIENT_LOCAL)
RESULT_QOS = _reliable(10, DurabilityPolicy.VOLATILE)
PROGRESS_QOS = _reliable(100, DurabilityPolicy.VOLATILE)

#: Topics whose messages move an arm: the torque commands, and the input trajectory that a trial
#: manager executes. A replay leaves them out unless asked (``aimole replay --include-commands``).
COMMAND_TOPICS: tuple[str, ...] = (EFFORT_COMMANDS, INPUT_TRAJECTORY)

#: Every topic of an experiment: name -> (type string as in a bag, QoS it is published with).
EXPERIMENT_TOPICS: dict[str, tuple[str, QoSProfile]] = {
    JOINT_STATES: ("sensor_msgs/msg/JointState", STREAM_QOS),
    EFFORT_COMMANDS: ("std_msgs/msg/Float64MultiArray", STREAM_QOS),
    REFERENCE: ("trajectory_msgs/msg/JointTrajectory", LATCHED_QOS),
    INPUT_TRAJECTORY: ("aimole_msgs/msg/InputTrajectory", LATCHED_QOS),
    TRIAL_RESULT: ("aimole_msgs/msg/TrialResult", RESULT_QOS),
    PROGRESS: ("aimole_msgs/msg/LearningProgress", PROGRESS_QOS),
    LEARNER_CONFIG: ("std_msgs/msg/String", LATCHED_QOS),
}

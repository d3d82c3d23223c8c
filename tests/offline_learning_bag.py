"""Test helper: a genuine learning bag written without the ROS stack.

``aimole_core.AIMOLE`` learns on ``sim_scara.ScaraArm`` offline, and every message the nodes
would exchange (learner configuration, reference, input trajectories, torque commands and joint
states, trial results, progress) is built with :mod:`aimole_ros.conversions` and written with
:class:`aimole_ros.bag.BagWriter` in the order the nodes send them. The bag is therefore
a real learning record whose inputs a correct offline re-run must reproduce.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from aimole_core import AIMOLE
from aimole_msgs.msg import LearningProgress
from sensor_msgs.msg import JointState
from scara_task import JOINT_NAMES, ArmSpec, reference_motions, tip_error_mm
from sim_scara import ScaraArm

from aimole_ros import conversions, topics
from aimole_ros.bag import BagWriter

SAMPLE_TIME = 0.025
DURATION = 0.5  # 20 samples: a real learning run that takes seconds, not minutes
START_NS = 1_765_000_000_000_000_000
STEP_NS = 200_000  # 0.2 ms between consecutive messages


def write_learning_bag(bag_dir: Path, references=("reach_and_inject",), trials: int = 4,
                       mode: str | None = None, seed: int = 0) -> dict[str, list[float]]:
    """Learn ``trials`` trials per reference offline and record them; return the learner's
    normalised errors per reference."""
    joints = tuple(JOINT_NAMES)
    limits = np.array(ArmSpec().torque_limits)
    config = conversions.LearnerConfig(mode, seed, (tuple(-limits), tuple(limits)), joints)
    motions = reference_motions(sample_time=SAMPLE_TIME, duration=DURATION)
    output_matrix = conversions.joint_output_matrix(joints)
    state_names = tuple(conversions.joint_state_names(joints))
    errors: dict[str, list[float]] = {}
    clock = [START_NS]

    with BagWriter(bag_dir, topics.EXPERIMENT_TOPICS) as bag:

        def send(topic, message):
            bag.write(topic, message, log_time_ns=clock[0])
            clock[0] += STEP_NS

        send(topics.LEARNER_CONFIG, conversions.learner_config_to_msg(config))
        for name in references:
            arm = ScaraArm(sample_time=SAMPLE_TIME, seed=seed)
            reference_msg = conversions.reference_to_msg(
                conversions.Reference(name, joints, SAMPLE_TIME, motions[name]))
            send(topics.REFERENCE, reference_msg)
            # The learner node sees the reference and the results as decoded messages; doing the
            # same keeps this learner bit-identical to the node's (array layout included).
            reference = conversions.reference_from_msg(reference_msg, joints)
            learner = AIMOLE(reference.positions, output_matrix, SAMPLE_TIME,
                             input_limits=config.limits_array(), mode=mode, seed=seed)
            for trial in range(trials):
                inputs = learner.next_input()
                send(topics.INPUT_TRAJECTORY, conversions.input_trajectory_to_msg(
                    conversions.InputTrajectoryData(trial, name, joints, SAMPLE_TIME, inputs,
                                                    learner.mode,
                                                    conversions.PHASE_CODES[learner.phase])))
                states = arm.run_trial(inputs)
                for n in range(reference.num_samples):
                    send(topics.EFFORT_COMMANDS, conversions.effort_command_msg(inputs[n]))
                    send(topics.JOINT_STATES, JointState(
                        name=list(joints), position=list(states[n + 1, :2]),
                        velocity=list(states[n + 1, 2:]), effort=list(inputs[n])))
                result_msg = conversions.trial_result_to_msg(conversions.TrialData(
                    trial, name, SAMPLE_TIME, joints, inputs, state_names, states))
                send(topics.TRIAL_RESULT, result_msg)
                bag.split()  # one file per trial, as the recorder writes it
                received = conversions.trial_result_from_msg(result_msg, joints, state_names)
                started = time.perf_counter()
                learner.observe(np.array(received.inputs), np.array(received.states))
                seconds = time.perf_counter() - started
                rms, peak = tip_error_mm(reference.positions, states[1:] @ output_matrix.T)
                send(topics.PROGRESS, LearningProgress(
                    trial_index=trial, reference_name=name,
                    normalized_error=learner.normalized_errors[-1], tip_rms_mm=rms,
                    tip_max_mm=peak, compute_time=seconds, mode=learner.mode,
                    phase=conversions.PHASE_CODES[learner.phase]))
            errors[name] = list(learner.normalized_errors)
    return errors

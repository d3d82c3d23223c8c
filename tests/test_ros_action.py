"""``/aimole/learn_motion`` and the lifecycle of the torque node, through real processes.

The simulator, the learner and the trial manager (``serve:=true``) run as processes on
loopback DDS. The test side is a plain rclpy ``ActionClient`` written against the .action
definition only (``aimole_msgs/action/LearnMotion``), with the reference built as a
``trajectory_msgs/JointTrajectory`` by hand, and the standard lifecycle services
(``lifecycle_msgs/srv/ChangeState``) that ``ros2 lifecycle set`` uses. The goal of the
README's ``ros2 action send_goal`` command is sent as that tool would fill it in.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from action_msgs.msg import GoalStatus
from aimole_msgs.action import LearnMotion
from aimole_msgs.msg import TrialResult
from builtin_interfaces.msg import Duration
from lifecycle_msgs.msg import Transition
from rclpy.action import ActionClient
from scara_task import reference_motions
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from aimole_ros import topics
from aimole_ros.lifecycle_client import LifecycleClient, LifecycleError
from ros_harness import DURATION, JOINTS, SAMPLE_TIME, NodeProcesses, Probe

pytestmark = pytest.mark.timeout(240)


def _trajectory(positions: np.ndarray, joints=JOINTS, sample_time=SAMPLE_TIME) -> JointTrajectory:
    """A reference as any client builds it: point n at (n + 1) * sample_time."""
    points = []
    for n, row in enumerate(positions):
        nanoseconds = round((n + 1) * sample_time * 1e9)
        points.append(JointTrajectoryPoint(positions=[float(v) for v in row], time_from_start=Duration(
            sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)))
    return JointTrajectory(joint_names=list(joints), points=points)


def _goal(name: str, trajectory: JointTrajectory, budget: int, target: float = 0.0) -> LearnMotion.Goal:
    return LearnMotion.Goal(motion_name=name, reference=trajectory, trial_budget=budget,
                            target_tip_rms=target)


SWEEP = reference_motions(SAMPLE_TIME, DURATION)["workspace_sweep"]


class Rig:
    """The three processes and a probe with the action and lifecycle clients."""

    def __init__(self, nodes: NodeProcesses, probe: Probe) -> None:
        self.nodes, self.probe = nodes, probe
        self.action = ActionClient(probe.node, LearnMotion, "/aimole/learn_motion")
        self.lifecycle = LifecycleClient(probe.node, probe.spin_until, "trial_manager")
        self.commands = probe.record(Float64MultiArray, topics.EFFORT_COMMANDS, topics.STREAM_QOS)
        self.results = probe.record(TrialResult, topics.TRIAL_RESULT, topics.RESULT_QOS)

    def state(self) -> str:
        """The node's lifecycle state, asked again when an answer is dropped (LifecycleClient)."""
        label = self.lifecycle.state(30.0)
        assert label is not None, "no answer from /trial_manager/get_state:\n" + self.nodes.log("trial_manager")
        return label

    def transition(self, transition_id: int) -> None:
        try:
            self.lifecycle.transition(transition_id, 30.0)
        except LifecycleError as error:
            raise AssertionError(f"{error}\n{self.nodes.log('trial_manager')}") from None

    def bring_to(self, label: str) -> None:
        """Move the node to ``inactive`` or ``active`` from wherever it is."""
        if self.state() == "unconfigured":
            self.transition(Transition.TRANSITION_CONFIGURE)
        if label == "active" and self.state() == "inactive":
            self.transition(Transition.TRANSITION_ACTIVATE)
        if label == "inactive" and self.state() == "active":
            self.transition(Transition.TRANSITION_DEACTIVATE)
        assert self.state() == label

    def send(self, goal: LearnMotion.Goal, feedback: list | None = None):
        """Send a goal; return its goal handle once the server answered."""
        assert self.action.wait_for_server(timeout_sec=30.0), self.nodes.log("trial_manager")
        future = self.action.send_goal_async(goal, feedback_callback=(
            None if feedback is None else (lambda msg: feedback.append(msg.feedback))))
        assert self.probe.spin_until(future.done, 30.0), self.nodes.log("trial_manager")
        return future.result()

    def result(self, handle, timeout: float = 180.0):
        future = handle.get_result_async()
        assert self.probe.spin_until(future.done, timeout), self.nodes.log("trial_manager")
        return future.result()


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    log_dir = tmp_path_factory.mktemp("action")
    with NodeProcesses(log_dir) as nodes, Probe("action_client") as probe:
        nodes.start_node("scara_sim", "sim_scara.scara_sim_node")
        nodes.start_node("learner", "aimole_ros.learner_node", trials_per_reference=0)
        nodes.start_node("trial_manager", "aimole_ros.trial_manager_node", serve="true")
        yield Rig(nodes, probe)


def test_the_torque_node_commands_nothing_unless_active(rig):
    assert rig.state() == "unconfigured"  # a managed node starts unconfigured
    rig.bring_to("inactive")
    before = len(rig.commands)
    handle = rig.send(_goal("sweep", _trajectory(SWEEP), 2))
    result = rig.result(handle, 30.0)
    assert result.status == GoalStatus.STATUS_ABORTED and not result.result.success
    assert "not active" in result.result.message
    rig.probe.spin_for(0.5)
    assert len(rig.commands) == before  # nothing was commanded
    assert "refused: the trial manager is not active" in rig.nodes.log("trial_manager")

    rig.bring_to("active")
    rig.bring_to("inactive")  # deactivating commands zero torque, and that is the last command
    assert rig.probe.spin_until(lambda: len(rig.commands) > before, 10.0)
    assert list(rig.commands[-1].data) == [0.0, 0.0]


@pytest.mark.parametrize("goal, reason", [
    (_goal("wide", _trajectory(SWEEP * 3.0), 2), "leaves the range of joint"),
    (_goal("slow", _trajectory(SWEEP, sample_time=0.02), 2), "the rig at 0.01 s"),
    # the 3 s sweep in 0.6 s: five times its speed
    (_goal("fast", _trajectory(reference_motions(SAMPLE_TIME)["workspace_sweep"][4::5]), 2),
     "fast' at sample 5: joint 2 speed 13.445 rad/s is above the arm's limit 12.6 rad/s"),
    (_goal("elbow", _trajectory(SWEEP, joints=("joint1", "elbow")), 2), "do not match"),
    (_goal("", _trajectory(SWEEP), 2), "motion_name is empty"),
    (_goal("none", _trajectory(SWEEP), 0), "trial_budget must be at least 1"),
])
def test_a_goal_with_a_bad_reference_is_refused_with_the_reason(rig, goal, reason):
    rig.bring_to("active")
    before = len(rig.commands)
    result = rig.result(rig.send(goal), 30.0)
    assert result.status == GoalStatus.STATUS_ABORTED and not result.result.success
    assert result.result.message.startswith("refused: bad goal") and reason in result.result.message
    assert len(result.result.normalized_errors) == 0 and result.result.learned_input.num_samples == 0
    rig.probe.spin_for(0.3)
    assert len(rig.commands) == before  # nothing moved


def test_a_goal_learns_with_feedback_every_trial_and_returns_the_learned_input(rig):
    rig.bring_to("active")
    feedback: list = []
    first_result = len(rig.results)
    handle = rig.send(_goal("sweep_goal", _trajectory(SWEEP), 3), feedback)
    assert handle.accepted
    result = rig.result(handle)
    assert result.status == GoalStatus.STATUS_SUCCEEDED, result.result.message
    assert result.result.success
    # feedback is a topic and may trail the result
    assert rig.probe.spin_until(lambda: len(feedback) >= 3, 10.0)
    assert [f.trial_index for f in feedback] == [0, 1, 2]
    assert feedback[-1].phase == "done" and feedback[0].normalized_error == 1.0
    assert all(f.tip_rms > 0.0 and f.tip_max >= f.tip_rms for f in feedback)
    assert list(result.result.normalized_errors) == [f.normalized_error for f in feedback]
    assert list(result.result.tip_rms) == [f.tip_rms for f in feedback]
    assert result.result.normalized_errors[-1] < 1.0

    learned = result.result.learned_input
    assert (learned.reference_name, learned.num_samples, list(learned.input_names)) == (
        "sweep_goal", len(SWEEP), list(JOINTS))
    trials = [r for r in rig.results[first_result:] if r.reference_name == "sweep_goal"]
    assert [r.trial_index for r in trials] == [0, 1, 2] and not any(r.aborted for r in trials)
    # the learned input is the one the last trial applied on the arm
    np.testing.assert_array_equal(np.array(learned.data), np.array(trials[-1].input))

    # the next goal under the same name learns afresh (trial 0 again)
    again: list = []
    result = rig.result(rig.send(_goal("sweep_goal", _trajectory(SWEEP), 1), again))
    assert result.result.success and [f.trial_index for f in again] == [0]
    assert again[0].normalized_error == 1.0


def test_a_cancelled_goal_stops_with_zero_torque_and_keeps_what_was_learned(rig):
    rig.bring_to("active")
    feedback: list = []
    handle = rig.send(_goal("long", _trajectory(SWEEP), 200), feedback)
    assert handle.accepted
    assert rig.probe.spin_until(lambda: len(feedback) >= 2, 120.0), rig.nodes.log("trial_manager")
    # a second goal while one runs is refused, and does not disturb the first
    busy = rig.result(rig.send(_goal("other", _trajectory(SWEEP), 1)), 30.0)
    assert not busy.result.success and "another goal is running" in busy.result.message

    cancel = handle.cancel_goal_async()
    assert rig.probe.spin_until(cancel.done, 30.0)
    result = rig.result(handle, 60.0)
    assert result.status == GoalStatus.STATUS_CANCELED and not result.result.success
    assert "goal cancelled" in result.result.message
    completed = len(result.result.normalized_errors)
    assert 2 <= completed < 200 and result.result.learned_input.num_samples == len(SWEEP)
    # the command topic is not ordered with the action's result: wait for the zero command,
    # then nothing but zero torque may follow
    assert rig.probe.spin_until(lambda: list(rig.commands[-1].data) == [0.0, 0.0], 10.0)
    rig.probe.spin_for(0.5)
    moving = [n for n, c in enumerate(rig.commands) if list(c.data) != [0.0, 0.0]]
    assert moving and moving[-1] < len(rig.commands) - 1
    assert list(rig.commands[-1].data) == [0.0, 0.0]
    # a trial the cancel cut is reported as aborted (and not learned from)
    assert all("goal cancelled" in r.abort_reason for r in rig.results
               if r.reference_name == "long" and r.aborted)


def _readme_goal() -> LearnMotion.Goal:
    """The goal of the README's ``ros2 action send_goal`` command, filled in as that tool does."""
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    command = readme.split("ros2 action send_goal --feedback /aimole/learn_motion "
                           "aimole_msgs/action/LearnMotion \"", 1)[1].split("\"\n", 1)[0]

    def fill(msg, values: dict):
        for key, value in values.items():
            current = getattr(msg, key)
            if isinstance(value, dict):
                fill(current, value)
            elif key == "points":
                setattr(msg, key, [fill(JointTrajectoryPoint(), point) for point in value])
            else:
                setattr(msg, key, type(current)(value) if not isinstance(value, list) else value)
        return msg

    return fill(LearnMotion.Goal(), yaml.safe_load(command))


def test_the_readme_goal_command_learns(rig):
    goal = _readme_goal()
    assert goal.motion_name == "nudge" and len(goal.reference.points) == 5
    rig.bring_to("active")
    feedback: list = []
    result = rig.result(rig.send(goal, feedback))
    assert result.status == GoalStatus.STATUS_SUCCEEDED, result.result.message
    assert len(result.result.normalized_errors) == goal.trial_budget
    assert result.result.learned_input.num_samples == 5


def test_shutting_down_the_active_torque_node_commands_zero_torque_and_ends_it(rig):
    # last in this module: the node is finalized afterwards
    rig.bring_to("active")
    before = len(rig.commands)
    rig.transition(Transition.TRANSITION_ACTIVE_SHUTDOWN)
    assert rig.probe.spin_until(lambda: len(rig.commands) > before, 10.0)
    assert list(rig.commands[-1].data) == [0.0, 0.0]
    assert rig.nodes.wait("trial_manager", 30.0) == 0  # a finalized node has nothing left to do

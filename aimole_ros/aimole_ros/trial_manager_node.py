"""ROS 2 managed (lifecycle) node ``trial_manager``: learns motions as trials on the arm.

It commands nothing unless **active** (its command publisher is a lifecycle publisher);
deactivating it, or shutting it down while active, commands zero torque first, and a running
trial then ends as aborted. With ``serve:=true`` (``aimole serve``) it starts unconfigured, a
lifecycle manager (``aimole serve``, ``ros2 lifecycle set``) configures and activates it, and it
serves the action ``/aimole/learn_motion`` (:mod:`aimole_ros.motion_server`) until Ctrl-C;
otherwise it configures and activates itself, learns every motion of ``references`` (built-in
motion names or paths of CSV motion files, :func:`aimole_ros.trial_plan.experiment_references`)
for its trials ``first_trials[i] .. trials_per_reference - 1`` (from 0 unless a resumed run says
otherwise) and exits.

Learning one motion: publish it on ``/aimole/reference`` (the learner starts afresh on it), then
for every trial:

1. wait for the learner's ``/aimole/input_trajectory`` for this motion and trial index;
2. reset the arm through the ``std_srvs/Trigger`` service ``reset_service`` (``/scara/reset`` in
   the simulator; on a real arm a homing routine that drives the arm home and waits for rest);
3. stream one torque per sample on ``/effort_controller/commands`` (ros2_control
   ``forward_command_controller``, joint order ``joint_names``): the input's feedforward, or,
   when the input carries a feedback law, the law applied to the joint state just received,
   within the torque limits (:mod:`aimole_ros.feedback_streaming`). ``timing: lockstep`` waits for
   the joint state that answers each command (simulator); ``timing: realtime`` sends at the
   sample rate and samples the latest joint state at every tick (hardware);
4. collect ``/joint_states`` by joint name into the state ``[positions, velocities]``;
5. publish ``/aimole/trial_result`` (a goal then waits for the learner's ``/aimole/progress``).

Safety and trust during a trial (what ends it, with zero torque; which inputs and which other
publishers are refused): :mod:`aimole_ros.trial_execution`; the peers it waits for and watches:
:mod:`aimole_ros.peers`.

Before the first trial it waits up to ``startup_timeout`` until the arm and the learner are
matched, (if ``recorder_node`` is set) the recorder reports its subscriptions matched with this
node's and the learner's publishers (:mod:`aimole_ros.recorder_node`), (if ``watchdog_node`` is
set) the watchdog reports its watch matched with the command publisher and, in
realtime timing, joint states arrive (a killed driver's publisher stays on the graph until DDS's
lease runs out); a second trial manager or learner on the graph (another experiment in the same
ROS domain) stops it. While it waits it logs what is still missing every 10 s.

Exit code of :func:`main`: 0 all trials done (serving: stopped by SIGINT/SIGTERM between
trials), 1 a trial was aborted or interrupted, 2 the peers never appeared, 3 a bad parameter,
4 another experiment is on the graph.
"""

from __future__ import annotations

import sys
import time
from typing import Callable

import numpy as np
import rclpy
from aimole_msgs.msg import InputTrajectory, LearningProgress, TrialResult
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import SingleThreadedExecutor
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Empty, Float64MultiArray, String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from aimole_ros import topics
from aimole_ros.guard import input_refusal, other_experiment
from aimole_ros.conversions import (InputTrajectoryData, MessageError, Reference,
                                    effort_command_msg, input_trajectory_from_msg,
                                    joint_state_names, joint_state_sample, reference_to_msg)
from aimole_ros.motion_server import MotionServer, TrialAborted
from aimole_ros.node_main import StopRequest, node_arguments
from aimole_ros.parameters import declare_parameters
from aimole_ros.safety import SafetyLimits
from aimole_ros.trial_execution import TrialExecution
from aimole_ros.trial_plan import PARAMETERS, check_input, experiment_references, planning_arm

NODE_NAME = "trial_manager"
TIMING_MODES = ("lockstep", "realtime")

EXIT_DONE = 0
EXIT_ABORTED = 1
EXIT_NO_PEERS = 2
EXIT_BAD_PARAMETERS = 3
EXIT_OTHER_EXPERIMENT = 4

# How long the learner may be absent from the graph before it counts as gone [s]: a short
# gap is discovery noise, a longer one a dead process.
_LEARNER_GONE_GRACE_S = 2.0


class TrialManagerNode(TrialExecution, LifecycleNode):
    """Runs the trials of a motion on the arm and enforces the safety envelope.

    Parameters
    ----------
    check_signal : callable
        Raises ``KeyboardInterrupt`` once SIGINT/SIGTERM arrived
        (:meth:`aimole_ros.node_main.StopRequest.check`); every wait of the node calls it.
    """

    def __init__(self, check_signal: Callable[[], None] = lambda: None) -> None:
        super().__init__(NODE_NAME)
        self._check_signal = check_signal
        values = declare_parameters(self, PARAMETERS)
        self.joint_names = tuple(values["joint_names"])
        self._state_names = tuple(joint_state_names(self.joint_names))
        self._limits = SafetyLimits(
            self.joint_names, np.array(values["torque_limits"]),
            np.array(values["joint_lower_limits"]), np.array(values["joint_upper_limits"]),
            float(values["tracking_error_margin"]))
        self._timing = values["timing"]
        if self._timing not in TIMING_MODES:
            raise ValueError(f"timing {self._timing!r} must be one of {TIMING_MODES}")
        self.serving = bool(values["serve"])
        self._trials = int(values["trials_per_reference"])
        self.sample_time = float(values["sample_time"])
        self.arm = planning_arm(values)
        self._references = [] if self.serving else experiment_references(
            list(values["references"]), self.sample_time, float(values["duration"]),
            self.joint_names, self._limits, self.arm)
        self._first_trials = [int(v) for v in values["first_trials"]] or [0] * len(self._references)
        if len(self._first_trials) != len(self._references) or any(v < 0 for v in self._first_trials):
            raise ValueError(f"first_trials {self._first_trials} must be one index >= 0 per reference")
        self._robot_timeout = float(values["robot_timeout"])
        self.learner_timeout = float(values["learner_timeout"])
        self.startup_timeout = float(values["startup_timeout"])
        self._recorder_node = values["recorder_node"]
        self._watchdog_node = values["watchdog_node"]
        # the recorder's and the watchdog's latest reports (aimole_ros.matched_publishers)
        self._reports = {topics.RECORDER_MATCHED: "", topics.WATCHDOG_WATCHING: ""}
        self._reset_service = values["reset_service"]

        self._received_states: list[np.ndarray] = []  # joint states since the last reset
        self._inputs: dict[int, InputTrajectoryData] = {}  # by trial index, of the motion
        self.progress: dict[int, LearningProgress] = {}  # by trial index, of the motion
        self._reference: Reference | None = None  # the motion being learned
        self._motion_trials = 0
        self._awaiting_first = True
        self._experiment_id = values["experiment_id"]
        self._learner_node = values["learner_node"]
        self._command_peers = (NODE_NAME, *values["command_peers"])
        self._next_trial: int | None = None  # the trial whose input is to come (None: no motion)
        self._received_stamps: list[int] = []  # header stamps of the received states [ns]
        self._last_state_at = float("-inf")  # when the last joint state arrived (monotonic) [s]
        self._stale_limit = int(values["stale_state_limit"])
        self._recorder_alive = 0  # live heartbeat publishers of the recorder (DDS liveliness)
        self._bounds: np.ndarray | None = None  # tracking-error bounds of the running trial
        self._active = False
        self.finalized = False  # shut down through the lifecycle
        self.motions: MotionServer | None = None
        self.executor_ = SingleThreadedExecutor()
        self.executor_.add_node(self)

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Create the publishers, subscriptions, the reset client and (serving) the action."""
        self._command_pub = self.create_lifecycle_publisher(Float64MultiArray, topics.EFFORT_COMMANDS,
                                                            topics.COMMAND_QOS)
        self._reference_pub = self.create_publisher(JointTrajectory, topics.REFERENCE, topics.LATCHED_QOS)
        self._result_pub = self.create_publisher(TrialResult, topics.TRIAL_RESULT, topics.RESULT_QOS)
        self._state_sub = self.create_subscription(JointState, topics.JOINT_STATES,
                                                   self._on_joint_state, topics.STREAM_QOS)
        # A deep reader queue: inputs from other publishers must not overwrite the learner's.
        self._input_sub = self.create_subscription(InputTrajectory, topics.INPUT_TRAJECTORY,
                                                   self._on_input, topics.LATCHED_READER_QOS)
        self._progress_sub = self.create_subscription(LearningProgress, topics.PROGRESS,
                                                      self._on_progress, topics.PROGRESS_QOS)
        self._recorder_sub = None if not self._recorder_node else self.create_subscription(
            Empty, topics.RECORDER_ALIVE, lambda _: None, topics.RECORDER_ALIVE_QOS,
            event_callbacks=SubscriptionEventCallbacks(liveliness=self._on_recorder_liveliness))
        self._report_subs = [self.create_subscription(
            String, topic, lambda msg, topic=topic: self._reports.__setitem__(topic, msg.data),
            topics.LATCHED_QOS) for topic, node in ((topics.RECORDER_MATCHED, self._recorder_node),
                                                    (topics.WATCHDOG_WATCHING, self._watchdog_node)) if node]
        self._zeroed_sub = self._watch_watchdog_zeroes()
        self._reset_client = self.create_client(Trigger, self._reset_service)
        if self.serving:
            self.motions = MotionServer(self)
        self.get_logger().info("configured")
        return super().on_configure(state)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Enable the command publisher: from now on trials may run."""
        result = super().on_activate(state)
        self._active = True
        self.get_logger().info("active: torques may be commanded")
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Command zero torque, then disable the command publisher (a running trial aborts)."""
        self.command_zero()
        self._active = False
        self.get_logger().info("inactive: zero torque commanded, no further commands")
        return super().on_deactivate(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Command zero torque if active, then stop commanding (serving: the node exits)."""
        if self._active:
            self.command_zero()
            self._active = False
        self.finalized = True
        return super().on_shutdown(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Remove what :meth:`on_configure` created."""
        if self.motions is not None:
            self.motions.destroy()
            self.motions = None
        self.destroy_lifecycle_publisher(self._command_pub)
        for publisher in (self._reference_pub, self._result_pub):
            self.destroy_publisher(publisher)
        for subscription in (self._state_sub, self._input_sub, self._progress_sub, self._recorder_sub,
                             self._zeroed_sub, *self._report_subs):
            if subscription is not None:
                self.destroy_subscription(subscription)
        self.destroy_client(self._reset_client)
        return super().on_cleanup(state)

    @property
    def active(self) -> bool:
        """True in the lifecycle state ``active`` (torques may be commanded)."""
        return self._active

    def _on_joint_state(self, msg: JointState) -> None:
        try:
            state = joint_state_sample(msg, self.joint_names)
        except MessageError as error:
            self.get_logger().error(f"rejected joint state: {error}")
            return
        # A non-finite state is kept: inside a trial it is a safety event the trial must see.
        self._received_states.append(state)
        self._received_stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
        self._last_state_at = time.monotonic()

    def _on_input(self, msg: InputTrajectory) -> None:
        try:
            data = input_trajectory_from_msg(msg, self.joint_names, self._state_names)
            check_input(data, self._reference, self._motion_trials)
        except MessageError as error:
            self.get_logger().error(f"rejected input trajectory: {error}")
            return
        key = (data.reference_name, data.trial_index)
        awaited = None if self._next_trial is None else (self._reference.name, self._next_trial)
        refusal = (self._limits.check_inputs(np.array(data.inputs))
                   or input_refusal(msg.header.frame_id, self._experiment_id, key, awaited))
        if refusal is not None:
            if self._awaiting_first and key != awaited and msg.header.frame_id == self._experiment_id:
                return  # this learner's input of the previous goal, delivered late
            self.get_logger().warning(f"ignored input trajectory: {refusal}")
            return
        self._awaiting_first = False
        self._inputs[data.trial_index] = data

    def _on_progress(self, msg: LearningProgress) -> None:
        if self._reference is not None and msg.reference_name == self._reference.name:
            self.progress[int(msg.trial_index)] = msg

    def spin_until(self, done: Callable[[], bool], timeout: float) -> bool:
        """Process callbacks until ``done()`` or ``timeout`` seconds; return ``done()``."""
        deadline = time.monotonic() + timeout
        while not done():
            self._check_signal()
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                return False
            self.executor_.spin_once(timeout_sec=min(remaining, 0.05))
        return True

    def spin_for(self, seconds: float) -> None:
        """Process callbacks for ``seconds``."""
        self.spin_until(lambda: False, seconds)

    def command_zero(self) -> None:
        """Command zero torque on every joint (only while active: else nothing is sent)."""
        if self._active:
            self._command_pub.publish(effort_command_msg(np.zeros(len(self.joint_names))))

    def other_experiment(self) -> str | None:
        """Why not to start: another experiment's nodes on the graph (None: this one is alone)."""
        publishers = [(p.node_name, p.node_namespace)
                      for p in self.get_publishers_info_by_topic(topics.INPUT_TRAJECTORY)]
        return other_experiment(self.get_node_names_and_namespaces(),
                                (self.get_name(), self.get_namespace()), self._learner_node,
                                publishers)

    def run(self) -> int:
        """Without ``serve``: learn every reference for its trials; return the exit code."""
        self.trigger_configure()
        self.trigger_activate()
        missing = self.wait_for_peers()
        if missing is not None:
            self.get_logger().error(f"no {missing} after {self.startup_timeout} s: not starting")
            return EXIT_NO_PEERS
        # A killed process stays on the graph until DDS drops it (~20 s): wait that out first.
        conflict: list[str | None] = [None]

        def alone() -> bool:
            conflict[0] = self.other_experiment()
            return conflict[0] is None

        if not self.spin_until(alone, self.startup_timeout):
            self.get_logger().error(f"{conflict[0]}: not starting")
            return EXIT_OTHER_EXPERIMENT
        self.get_logger().info(f"starting {self._trials} trials x "
                               f"{[ref.name for ref in self._references]} ({self._timing})")
        for reference, first in zip(self._references, self._first_trials):
            for trial_index in self.learn(reference, self._trials, first):
                try:
                    self.run_trial(trial_index, lambda: None)
                except TrialAborted as abort:
                    self.get_logger().error(f"{reference.name} trial {trial_index} ABORTED: "
                                            f"{abort}; zero torque commanded, experiment stopped")
                    return EXIT_ABORTED
            try:  # the learner reports the last trial too; waiting for it lets the recorder get it
                self.wait_for_progress(self._trials - 1)
            except TrialAborted as silent:
                self.get_logger().warning(f"{reference.name}: {silent}")
        self.get_logger().info("all trials done")
        return EXIT_DONE

    def learn(self, reference: Reference, trials: int, first: int = 0) -> range:
        """Start learning ``reference`` (published for the learner); return its trial indices,
        ``first .. trials - 1``."""
        self._reference, self._motion_trials = reference, trials
        self._next_trial = first
        self._inputs.clear()
        self._awaiting_first = True
        self.progress.clear()
        self._reference_pub.publish(reference_to_msg(reference, self.get_clock().now().to_msg()))
        return range(first, trials)

    def wait_for_progress(self, trial_index: int, check_stop: Callable[[], None] = lambda: None
                          ) -> LearningProgress:
        """The learner's report on a trial; :class:`TrialAborted` if it is silent or gone."""
        self._wait_for_learner(lambda: trial_index in self.progress, f"progress on trial {trial_index}",
                               check_stop)
        return self.progress[trial_index]

    def _wait_for_learner(self, ready: Callable[[], bool], what: str, check_stop: Callable[[], None]) -> None:
        """Spin until ``ready()``; :class:`TrialAborted` if the learner is silent or gone."""
        deadline = time.monotonic() + self.learner_timeout
        absent_since: float | None = None
        while not ready():
            self._check_signal()
            check_stop()
            now = time.monotonic()
            if now >= deadline:
                raise TrialAborted(f"learner silent: no {what} within {self.learner_timeout} s")
            if self._input_sub.get_publisher_count() == 0:
                absent_since = absent_since or now
                if now - absent_since > _LEARNER_GONE_GRACE_S:
                    raise TrialAborted(f"learner gone: no publisher on {topics.INPUT_TRAJECTORY}")
            else:
                absent_since = None
            self.executor_.spin_once(timeout_sec=0.05)

def main(args: list[str] | None = None) -> None:
    """Run the node and exit with its code (see the module docstring).

    rclpy's own signal handlers are off: they would shut the context down before zero torque
    and the aborted trial result could be sent. SIGINT and SIGTERM raise ``KeyboardInterrupt``
    at the node's next wait (:class:`aimole_ros.node_main.StopRequest`).
    """
    rclpy.init(args=node_arguments(NODE_NAME, __doc__, args, PARAMETERS),
               signal_handler_options=SignalHandlerOptions.NO)
    stop = StopRequest()
    code = EXIT_ABORTED
    node = None
    try:
        node = TrialManagerNode(stop.check)
        if node.serving:
            code = EXIT_DONE
            while not node.finalized:
                stop.check()
                node.executor_.spin_once(timeout_sec=0.1)
                if node.motions is not None:
                    node.motions.run_pending()
        else:
            code = node.run()
    except ValueError as error:
        print(f"trial_manager: invalid parameter: {error}", file=sys.stderr)
        code = EXIT_BAD_PARAMETERS
    except KeyboardInterrupt:
        if node is not None:
            # serving, Ctrl-C is the way to stop; a trial it cut is reported like any abort
            cut = node.motions is not None and node.motions.interrupted
            code = EXIT_DONE if node.serving and not cut else EXIT_ABORTED
            node.get_logger().warning("interrupted: zero torque commanded")
    finally:
        stop.requested = False  # the stop is being carried out: let the last messages go out
        if node is not None:
            if not node.finalized:
                node.trigger_shutdown()  # commands zero torque if active
            node.spin_for(0.2)  # let the last callbacks run
            node.wait_for_delivery()
            node.destroy_node()
        rclpy.try_shutdown()
    sys.exit(code)


if __name__ == "__main__":
    main()

"""One trial on the arm, run by the trial manager under the safety envelope.

:class:`TrialExecution` is the part of :class:`aimole_ros.trial_manager_node.TrialManagerNode`
that runs a trial: reset (home) the arm, stream one torque per sample (the feedforward, or the
feedback law at the state just measured) while every sample is checked, and publish the trial
result; on any abort command zero torque first and publish the trial as aborted.

Safety (:mod:`aimole_ros.safety`): an input above the torque limits is ignored with a warning
(see Trust). A feedback law with non-finite or implausibly large gains (refused before the
trial), a joint outside its range, a tracking error above the reference's excursion plus
``tracking_error_margin``, a non-finite state, a robot silent for ``robot_timeout``, in realtime
timing a tick without a joint state newer than the previous tick's within
``stale_state_limit`` samples (:mod:`aimole_ros.freshness`), a learner silent for
``learner_timeout`` (or gone from the graph), (with ``recorder_node``) a recorder whose
heartbeat's liveliness lease ran out (checked at every sample and in every wait of a trial: a
recorder lost while the learner computes the input or while the robot is awaited is named at
once) or (checked before the arm is reset) that does not report
its subscriptions matched with this node's and the learner's publishers, or (with
``watchdog_node``, checked there too) a watchdog that does not report its watch matched with
this node's command publisher, or its notice of a zero it commanded in the trial (this node
stalled: :mod:`aimole_ros.watchdog`) ends the trial: zero torque is commanded, the reason is logged
and sent as ``TrialResult.abort_reason`` (what was applied and measured is kept, later
samples are padded as that reason says), and the motion stops (its goal is aborted; without
``serve`` the node exits with code 1) so that an operator looks at the rig before it moves again.

Trust (:mod:`aimole_ros.guard`): a publisher on the command topic other than the trial manager
and ``command_peers`` aborts the trial, naming the node; an input trajectory is used only when
it carries ``experiment_id`` (if set), is for the motion's next trial and is within the torque
limits, otherwise it is ignored with a warning.
"""

from __future__ import annotations

import time
from typing import Any, Callable, Sequence

import numpy as np
from rclpy.duration import Duration
from rclpy.subscription import Subscription
from std_srvs.srv import Trigger

from aimole_ros import topics
from aimole_ros.conversions import (InputTrajectoryData, Reference, TrialData, effort_command_msg,
                                    trial_result_to_msg)
from aimole_ros.feedback_streaming import TrialTorques, feedback_refusal
from aimole_ros.freshness import newest_fresh, stale_reason
from aimole_ros.motion_server import TrialAborted
from aimole_ros.peers import IntruderAborted, PeerChecks
from aimole_ros.safety import padded_inputs, padded_states


class TrialExecution(PeerChecks):
    """Running one trial: the trial manager's methods that touch the arm during a trial.

    A mixin of :class:`~aimole_ros.trial_manager_node.TrialManagerNode`, which sets up what it
    uses: the parameters (``joint_names``, ``sample_time``, ``_limits``, ``_timing``,
    ``_robot_timeout``, ``_stale_limit``), the I/O of
    :meth:`~aimole_ros.trial_manager_node.TrialManagerNode.on_configure`, the joint states the
    subscription collects (``_received_states``, ``_received_stamps``), the learner's inputs
    (``_inputs``) and the motion being learned (``_reference``); its peers are watched by
    :class:`~aimole_ros.peers.PeerChecks`.
    """

    def wait_for_delivery(self) -> None:
        """Wait until every matched reader has acknowledged the commands and results sent, at
        most :data:`~aimole_ros.topics.ACK_TIMEOUT_S` per publisher: a process that exits right
        after its zero command can otherwise lose it on a loaded machine. A killed reader (a
        dead recorder) never acknowledges; the wait then ends at the timeout."""
        for publisher in (self._command_pub, self._result_pub):
            if publisher in self.publishers:  # not yet destroyed by a cleanup
                publisher.wait_for_all_acked(Duration(seconds=topics.ACK_TIMEOUT_S))

    def _wait_for_robot(self, answered: Callable[[], bool], timeout: float) -> bool:
        """Spin until ``answered()`` or ``timeout``; return ``answered()``. A recorder lost
        meanwhile aborts the wait at once: its lease runs out within
        :data:`~aimole_ros.topics.RECORDER_LEASE_S`, and a robot that stalls at the same time
        (joint states once stopped for 2 s after a recorder's kill, why is not known) would
        otherwise be reported silent only after ``robot_timeout``, under the wrong cause."""
        answered_in_time = self.spin_until(lambda: answered() or self._recorder_gone(), timeout)
        self._raise_if_recorder_gone()
        return answered_in_time

    def _reset_arm(self) -> np.ndarray:
        """Reset (home) the arm and return its initial state."""
        self._received_states.clear()
        self._received_stamps.clear()
        future = self._reset_client.call_async(Trigger.Request())
        if not self._wait_for_robot(future.done, self._robot_timeout) or future.result() is None:
            raise TrialAborted(f"robot silent: reset service gave no answer within {self._robot_timeout} s")
        if not future.result().success:
            raise TrialAborted(f"reset refused: {future.result().message}")
        # The reset's joint state may overtake or trail the service answer: take the newest one
        # after a short settle (in lockstep nothing else arrives until the first command).
        if not self._wait_for_robot(lambda: len(self._received_states) > 0, self._robot_timeout):
            raise TrialAborted(f"robot silent: no joint state within {self._robot_timeout} s of the reset")
        self.spin_for(max(0.02, 2.0 * self.sample_time))
        return self._received_states[-1]

    def run_trial(self, trial_index: int, check_stop: Callable[[], None]) -> InputTrajectoryData:
        """Run one trial of the motion being learned, publish its result, return its input.

        Parameters
        ----------
        trial_index : int
            Its index within the motion.
        check_stop : callable
            Called before every sample; raises :class:`TrialAborted` to end the trial (a
            cancelled goal). Leaving the active state ends it too.

        Raises
        ------
        TrialAborted
            After an abort (zero torque commanded, aborted result published).
        KeyboardInterrupt
            After SIGINT/SIGTERM, likewise handled first.
        """
        reference = self._reference
        applied: list[np.ndarray] = []
        measured: list[np.ndarray] = []

        def check() -> None:
            self._check_signal()
            if not self._active:
                raise TrialAborted("the trial manager left the active state")
            self._raise_if_recorder_gone()  # before every sample and while the learner computes
            self._raise_if_zeroed(trial_index)
            check_stop()

        try:
            self._wait_for_learner(lambda: trial_index in self._inputs, "input for this trial", check)
            received = self._inputs.pop(trial_index)  # within the torque limits (see _on_input)
            self._next_trial = trial_index + 1
            reason = feedback_refusal(received.feedback, self._limits, self.sample_time)
            if reason is not None:
                raise TrialAborted(reason)
            torques = TrialTorques.of(received, self._limits.torque_limits)
            self._raise_if_intruder()
            if self._recorder_node and not self._recorder_subscribed():
                raise TrialAborted(f"recorder gone: {self._recorder_node!r} no longer records "
                                   "every topic (see its log, e.g. the disk is full)")
            if self._watchdog_node and not self._watchdog_watching():
                raise TrialAborted(f"watchdog gone: {self._watchdog_node!r} does not report its "
                                   f"watch matched with this node's {topics.EFFORT_COMMANDS} "
                                   "publisher (see its log)")
            initial = self._reset_arm()
            measured.append(initial)
            self._raise_if_unsafe(0, initial)
            self._bounds = self._limits.tracking_bounds(reference.positions, initial[: len(self.joint_names)])
            self._stream(reference, torques, applied, measured, check)
            if self._zeroed_sub is not None:  # a notice of the last samples, not yet handled
                self._take_pending(self._zeroed_sub, self._on_watchdog_zeroed)
            self._raise_if_zeroed(trial_index)
        except (TrialAborted, KeyboardInterrupt) as abort:
            reason = self.abort_trial(trial_index, abort, applied, measured)
            if isinstance(abort, KeyboardInterrupt):
                raise
            raise TrialAborted(reason) from None
        if self._timing == "realtime":
            self.command_zero()  # the controller holds the last command: stop pushing
        self._publish_result(reference, trial_index, applied, measured, "")
        return received

    def abort_trial(self, trial_index: int, abort: BaseException, applied: Sequence = (),
                    measured: Sequence = ()) -> str:
        """Command zero torque and publish the trial as aborted; return the reason given.

        Parameters
        ----------
        trial_index : int
            The trial ended (or, with nothing applied, the trial about to begin).
        abort : TrialAborted or KeyboardInterrupt
            What ended it.
        applied, measured : sequence of ndarray
            Input samples applied and states measured before the end.
        """
        self.command_zero()
        if isinstance(abort, IntruderAborted):
            self._hold_zero_against_intruders()
        count = self._reference.num_samples
        cause = "interrupted (SIGINT/SIGTERM)" if isinstance(abort, KeyboardInterrupt) else str(abort)
        reason = (f"{cause}; applied {len(applied)} of {count} input samples and measured "
                  f"{len(measured)} of {count + 1} states, the rest padded with zero torque "
                  "and the last finite state")
        self._publish_result(self._reference, trial_index, list(applied), list(measured), reason)
        return reason

    def _raise_if_unsafe(self, sample: int, state: np.ndarray, target: np.ndarray | None = None) -> None:
        reason = self._limits.check_state(sample, state, target, self._bounds)
        if reason is not None:
            raise TrialAborted(reason)

    def _stream(self, reference: Reference, torques: TrialTorques, applied: list, measured: list,
                check: Callable[[], None]) -> None:
        """Lockstep: wait for the state answering each command; realtime: sample at each tick.
        Each torque is the feedforward, or the feedback law at the state just measured."""
        start = time.monotonic()
        used_stamp = self._received_stamps[-1] if self._received_stamps else None
        for n in range(torques.num_samples):
            check()
            torque = torques.at(n, measured[-1])
            before = len(self._received_states)
            self._command_pub.publish(effort_command_msg(torque))
            applied.append(torque)
            if self._timing == "lockstep":
                if not self._wait_for_robot(lambda: len(self._received_states) > before, self._robot_timeout):
                    raise TrialAborted(f"robot silent: no joint state for {self._robot_timeout} s "
                                       f"at sample {n + 1}")
                state = self._received_states[before]
            else:
                tick = start + (n + 1) * self.sample_time
                while (now := time.monotonic()) < tick:  # wake at the tick, not a poll period later
                    self.executor_.spin_once(timeout_sec=tick - now)
                self._check_signal()
                waited = self._stale_limit * self.sample_time  # each tick needs a fresh state
                if not self._wait_for_robot(lambda: self._take_states() or newest_fresh(self._received_stamps, used_stamp) is not None, waited):
                    raise TrialAborted(stale_reason(n + 1, used_stamp, waited))
                state, used_stamp = self._received_states[-1], self._received_stamps[-1]
            measured.append(state)
            self._raise_if_unsafe(n + 1, state, reference.positions[n])
            self._raise_if_intruder()

    def _take_states(self) -> None:
        """Handle every joint state waiting in the subscription's queue, past the executor: while
        a goal runs, the executor serves the action's pending tasks first and a tick could
        starve of the states that did arrive."""
        self._take_pending(self._state_sub, self._on_joint_state)

    @staticmethod
    def _take_pending(subscription: Subscription, handle: Callable[[Any], None]) -> None:
        """Hand every message waiting in ``subscription``'s queue to ``handle``, now."""
        while True:
            with subscription.handle:
                taken = subscription.handle.take_message(subscription.msg_type, subscription.raw)
            if taken is None:
                return
            handle(taken[0])

    def _publish_result(self, reference: Reference, trial_index: int, applied: list, measured: list, reason: str) -> None:
        # A completed trial is complete and finite: padding changes only an aborted one.
        inputs = padded_inputs(applied, reference.num_samples, len(self.joint_names))
        states = padded_states(measured, reference.num_samples, len(self._state_names))
        trial = TrialData(trial_index, reference.name, reference.sample_time, self.joint_names,
                          inputs, self._state_names, states, aborted=bool(reason),
                          abort_reason=reason)
        self._result_pub.publish(trial_result_to_msg(trial, self.get_clock().now().to_msg()))

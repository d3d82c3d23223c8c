"""The action ``/aimole/learn_motion`` (``aimole_msgs/action/LearnMotion``) of the trial manager.

One goal learns one motion: its trials run one after the other until the trial budget is spent
or a trial's needle-tip RMS error reaches the goal's target; feedback follows every trial (the
learner's ``LearningProgress`` on it). The result holds the per-trial errors and the input the
last completed trial applied.

Cancelling a goal ends the running trial at the next sample with zero torque commanded (its
result is published as aborted and is not learned from); the result keeps the trials completed
before. Leaving the active lifecycle state does the same to the running goal.

A goal that the rig cannot run is **accepted and aborted at once** with ``success`` false and
``message`` ``"refused: <reason>"``, and the reason is logged: rclpy's goal response carries no
text, so this is how every client (``ros2 action send_goal`` included) sees why. Refused are:
a node that is not active, another goal still running and a bad goal (empty name, budget 0, a
negative target, a reference whose joints, sampling or joint range do not fit the rig or that
is too fast for the arm (``joint_speed_limits``, ``joint_acceleration_limits``, from rest at
the home pose);
:func:`aimole_ros.conversions.motion_goal_from_msg`); a goal for an arm that is not ready (no
joint state publisher, no reset service, no learner, no recorder when one is required) is
refused once the trial manager's ``startup_timeout`` has passed without them (just after start,
discovery may still be pairing the nodes). Nothing moves for a refused goal.

The goal's trials run in the node's main loop (:meth:`MotionServer.run_pending`), not inside an
executor callback, so the streaming loop spins the executor as it always has.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from aimole_msgs.action import LearnMotion
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.action.server import ServerGoalHandle
from rclpy.task import Future

from aimole_ros import topics
from aimole_ros.conversions import (MotionGoal, MotionOutcome, feedback_from_progress,
                                    motion_goal_from_msg, refused_result)

if TYPE_CHECKING:  # the node imports this module
    from aimole_ros.trial_manager_node import TrialManagerNode



class TrialAborted(Exception):
    """A trial ended before its last sample (safety, cancel, deactivation); the message is why."""


@dataclass
class _Run:
    """An accepted goal waiting for, or in, the main loop."""

    handle: ServerGoalHandle
    goal: MotionGoal
    done: Future = field(default_factory=Future)


class MotionServer:
    """Serves ``LearnMotion`` goals on a configured :class:`TrialManagerNode`.

    Parameters
    ----------
    node : TrialManagerNode
        The node whose trials run the goals.
    """

    def __init__(self, node: "TrialManagerNode") -> None:
        self._node = node
        self._run: _Run | None = None
        self.interrupted = False  # True if SIGINT/SIGTERM ended a goal's trial
        self._server = ActionServer(node, LearnMotion, topics.LEARN_MOTION, self._execute,
                                    goal_callback=lambda goal: GoalResponse.ACCEPT,
                                    cancel_callback=lambda handle: CancelResponse.ACCEPT)

    def destroy(self) -> None:
        """Remove the action server."""
        self._server.destroy()

    def refusal(self, request: LearnMotion.Goal) -> tuple[str | None, MotionGoal | None]:
        """Why the rig cannot run this goal now (or None), and the checked goal."""
        node = self._node
        if not node.active:
            return "the trial manager is not active (configure and activate it)", None
        if self._run is not None:
            return f"another goal is running ({self._run.goal.reference.name!r})", None
        try:
            return None, motion_goal_from_msg(request, node.joint_names, node.sample_time, node.arm)
        except ValueError as error:
            return f"bad goal: {error}", None

    async def _execute(self, handle: ServerGoalHandle) -> LearnMotion.Result:
        reason, goal = self.refusal(handle.request)
        if reason is not None:
            self._node.get_logger().error(f"goal {handle.request.motion_name!r} refused: {reason}")
            handle.abort()
            return refused_result(reason)
        self._run = _Run(handle, goal)
        self._node.get_logger().info(f"goal accepted: learn {goal.reference.name!r}, "
                                     f"{goal.trial_budget} trials")
        success, result = await self._run.done
        if handle.is_cancel_requested:
            handle.canceled()
        elif success:
            handle.succeed()
        else:
            handle.abort()
        return result

    def run_pending(self) -> None:
        """Run the accepted goal, if any, to its end (call from the node's main loop)."""
        run = self._run
        if run is None or run.done.done():
            return
        node, goal = self._node, run.goal
        outcome = MotionOutcome()
        success, message = True, ""

        def check_stop() -> None:
            if run.handle.is_cancel_requested:
                raise TrialAborted("goal cancelled")

        try:
            # just after start, discovery may still be pairing the nodes: wait for it, bounded
            missing = node.wait_for_peers()
            if missing is not None:
                raise TrialAborted(f"refused: the arm is not ready: no {missing} "
                                   f"after {node.startup_timeout} s")
            trials = node.learn(goal.reference, goal.trial_budget)
            for trial_index in trials:
                applied = node.run_trial(trial_index, check_stop)
                last = trial_index == goal.trial_budget - 1
                try:
                    progress = node.wait_for_progress(trial_index, check_stop)
                except (TrialAborted, KeyboardInterrupt) as stop:
                    if not last:  # waiting for the learner belongs to the next trial, as its input
                        node.abort_trial(trial_index + 1, stop)
                    raise
                feedback = feedback_from_progress(progress, last)
                outcome.add_trial(feedback, applied)
                run.handle.publish_feedback(feedback)
                if goal.target_met(feedback.tip_rms):
                    message = (f"target tip RMS {goal.target_tip_rms} m met after "
                               f"{trial_index + 1} trials")
                    break
            message = message or f"{goal.trial_budget} trials done"
        except TrialAborted as abort:
            node.command_zero()  # a cancel between trials too: the arm is left unpowered
            success = False
            message = str(abort) if str(abort).startswith("refused") else (
                f"stopped after {len(outcome.feedback)} trials: {abort}")
            node.get_logger().error(f"{goal.reference.name}: {message}")
        except KeyboardInterrupt:
            self.interrupted = True
            run.done.set_result((False, outcome.result(False, "interrupted (SIGINT/SIGTERM)")))
            raise
        finally:
            self._run = None
        run.done.set_result((success, outcome.result(success, message)))

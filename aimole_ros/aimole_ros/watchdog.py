"""What the safety watchdog knows about the trial in progress (pure, no ROS).

The watchdog (:mod:`aimole_ros.watchdog_node`) listens to the same topics as the recorder.
:class:`TrialInProgress` follows them: the latest input trajectory names the trial, the torque
commands and joint states after it are what was applied and measured, and a trial result ends
it. When the process that streams the torques dies, :meth:`TrialInProgress.needs_zero` says
whether the arm is left holding a non-zero torque, and :meth:`TrialInProgress.aborted_trial`
gives the record of the cut trial that the watchdog publishes in its place, and
:func:`zero_notice` the notice of the zero that tells a stalled streamer its trial is void.
"""

from __future__ import annotations

import numpy as np

from aimole_ros.conversions import InputTrajectoryData, TrialData, joint_state_names
from aimole_ros.safety import padded_inputs, padded_states


#: Why a trial manager aborts a trial in which the watchdog commanded zero torque.
ZEROED_REASON = ("watchdog commanded zero torque mid-trial: this node's command liveliness had "
                 "lapsed (it stalled), so the arm did not get the trial's torques as recorded")


def zero_notice(trial_index: int, reference_name: str) -> str:
    """The text of the watchdog's notice that it commanded zero in that trial
    (:data:`aimole_ros.topics.WATCHDOG_ZEROED`)."""
    return f"{int(trial_index)} {reference_name}"


def parse_zero_notice(text: str) -> tuple[str, int] | None:
    """``(reference name, trial index)`` of a :func:`zero_notice`; None for other text."""
    index, _, name = text.partition(" ")
    return (name, int(index)) if index.isdigit() and name else None


class TrialInProgress:
    """Follows the command stream of one experiment; see the module docstring.

    Parameters
    ----------
    joint_names : tuple of str
        Joints in the effort controller's command order (as the trial manager's).
    """

    def __init__(self, joint_names: tuple[str, ...]) -> None:
        self.joint_names = tuple(joint_names)
        self.state_names = tuple(joint_state_names(self.joint_names))
        self._input: InputTrajectoryData | None = None
        self._finished: set[tuple[str, int]] = set()
        self._applied: list[np.ndarray] = []
        self._measured: list[np.ndarray] = []
        self._last_state: np.ndarray | None = None
        self.last_command: np.ndarray | None = None

    def on_input(self, data: InputTrajectoryData) -> None:
        """The learner's input for a trial: that trial is the next one to run."""
        if (data.reference_name, data.trial_index) not in self._finished:
            self._input = data
            self._applied, self._measured = [], []

    def on_command(self, torques: np.ndarray) -> None:
        """A torque command on the command topic (by whoever sent it)."""
        torques = np.asarray(torques, dtype=float)
        self.last_command = torques
        if self._input is None or len(torques) != len(self.joint_names):
            return
        if not self._applied and self._last_state is not None:
            self._measured = [self._last_state]  # the state the first command started from
        if len(self._applied) < self._input.num_samples:
            self._applied.append(torques)

    def on_state(self, state: np.ndarray) -> None:
        """A joint state ``[positions, velocities]`` in :attr:`joint_names` order."""
        self._last_state = np.asarray(state, dtype=float)
        if self._applied and len(self._measured) <= len(self._applied):
            self._measured.append(self._last_state)

    def on_result(self, reference_name: str, trial_index: int) -> None:
        """A trial result was published: that trial is over."""
        self._finished.add((reference_name, int(trial_index)))
        if self._input is not None and (self._input.reference_name,
                                        self._input.trial_index) == (reference_name, trial_index):
            self._input = None
        self._applied, self._measured = [], []

    def needs_zero(self) -> bool:
        """True while the last command on the topic was a non-zero torque."""
        return self.last_command is not None and bool(np.any(self.last_command != 0.0))

    @property
    def streaming(self) -> bool:
        """True while a trial's input is known and torques were applied for it (until its
        result): the trial :meth:`aborted_trial` would record."""
        return self._input is not None and bool(self._applied)

    def aborted_trial(self, cause: str) -> TrialData | None:
        """The record of the trial cut short, or None when no trial was streaming.

        Parameters
        ----------
        cause : str
            Why it stopped (the start of ``abort_reason``).

        Returns
        -------
        TrialData or None
            Aborted, with what was applied and measured, padded as
            :func:`aimole_ros.safety.padded_inputs` and :func:`padded_states` do.
        """
        if not self.streaming:
            return None
        count = self._input.num_samples
        reason = (f"{cause}; applied {len(self._applied)} of {count} input samples and measured "
                  f"{len(self._measured)} of {count + 1} states, the rest padded with zero "
                  "torque and the last finite state")
        return TrialData(self._input.trial_index, self._input.reference_name,
                         self._input.sample_time, self.joint_names,
                         padded_inputs(self._applied, count, len(self.joint_names)),
                         self.state_names,
                         padded_states(self._measured, count, len(self.state_names)),
                         aborted=True, abort_reason=reason)

"""The learner's own sample rate: each learned input held over a block of controller samples.

A robot controller samples at 1 kHz or faster, but neither the arm's mechanics nor the motions
it learns have content near those rates. The learner works at :data:`LEARNING_SAMPLE_TIME`
(the rate every benchmark of docs/BENCHMARKS.md validates it at) and holds each of its inputs
for ``hold`` controller samples. Seen from block start to block start, the plant behind a
zero-order hold is a discrete system at the learning rate, so the learner solves the problem it
solves at 100 Hz, with the same model, steps and cost: its update costs what the trial's
duration asks, not what the controller's rate asks (issue 11), and a 1 kHz rig learns like a
100 Hz one.

Block ``k`` covers controller samples ``starts[k] <= n < ends[k]`` (the last block is shorter
when ``hold`` does not divide ``N``). What the learner sees of a trial:

* the states at the block starts and the trial's end (``x(starts[0]), ..., x(starts[-1]), x(N)``);
* the outputs ``y(ends[k] - 1) = C x(ends[k])`` and the reference samples they track;
* per block, the mean of the applied input (exactly the held input when nothing altered it; a
  feedback correction or clipping within a block enters with its mean, its first-order effect).

A feedback law designed at the learning rate runs at the controller's rate with the block's
gains and the predicted states interpolated linearly between the knots, so a correction acts
as soon as a deviation is measured.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .feedback import FeedbackLaw

#: The learner's sample time (s): inputs of faster controllers are held over blocks of it.
LEARNING_SAMPLE_TIME = 0.01


def hold_for(sample_time: float, num_samples: int) -> int:
    """Controller samples per learned input: ``floor(LEARNING_SAMPLE_TIME / sample_time)``, at
    least 1 and at most ``num_samples // 2`` (the learner needs two samples).

    Parameters
    ----------
    sample_time : float
        The controller's sample time (s), positive.
    num_samples : int
        Samples of the trial, at least 2.

    Returns
    -------
    int
    """
    # the tolerance keeps 0.001 s at 10 samples although 0.01 / 0.001 rounds below 10
    hold = int(np.floor(LEARNING_SAMPLE_TIME / sample_time * (1.0 + 1e-9)))
    return max(1, min(hold, num_samples // 2))


@dataclass(frozen=True)
class SampleHold:
    """Blocks of ``hold`` samples of an ``N``-sample trial, and the maps between the rates.

    Parameters
    ----------
    num_samples : int
        ``N``, the controller samples of a trial.
    hold : int
        Controller samples per block, ``1 <= hold <= N``; 1 makes every map the identity.
    """

    num_samples: int
    hold: int

    def __post_init__(self) -> None:
        if not 1 <= self.hold <= self.num_samples:
            raise ValueError(f"hold must be an integer in [1, {self.num_samples}], got {self.hold!r}")

    @property
    def starts(self) -> np.ndarray:
        """First controller sample of each block."""
        return np.arange(0, self.num_samples, self.hold)

    @property
    def ends(self) -> np.ndarray:
        """One past the last controller sample of each block."""
        return np.minimum(self.starts + self.hold, self.num_samples)

    @property
    def num_blocks(self) -> int:
        """Samples at the learning rate."""
        return int(self.starts.shape[0])

    @property
    def knots(self) -> np.ndarray:
        """Controller samples of the learner's states: the block starts and ``N``."""
        return np.append(self.starts, self.num_samples)

    def outputs(self, per_sample: np.ndarray) -> np.ndarray:
        """Rows ``ends[k] - 1`` of an ``(N, ...)`` output or reference: what block ``k``'s
        state at its end, ``x(ends[k])``, is compared with."""
        if self.hold == 1:
            return per_sample
        return per_sample[self.ends - 1]

    def states(self, per_sample: np.ndarray) -> np.ndarray:
        """Rows :attr:`knots` of an ``(N+1, M)`` state trajectory."""
        if self.hold == 1:
            return per_sample
        return per_sample[self.knots]

    def block_means(self, per_sample: np.ndarray) -> np.ndarray:
        """Mean over each block of an ``(N, R)`` input: ``(num_blocks, R)``."""
        if self.hold == 1:
            return per_sample
        first = per_sample[self.starts]
        # the first sample plus the mean deviation from it: exactly the held value when the
        # block is constant (a plain mean of equal values can be off by a rounding)
        deviations = np.add.reduceat(per_sample - self.expand(first), self.starts, axis=0)
        return first + deviations / (self.ends - self.starts)[:, None]

    def expand(self, per_block: np.ndarray) -> np.ndarray:
        """Each block's row repeated over its samples: ``(num_blocks, ...)`` to ``(N, ...)``."""
        if self.hold == 1:
            return per_block.copy()
        return np.repeat(per_block, self.ends - self.starts, axis=0)

    def interpolate_states(self, at_knots: np.ndarray) -> np.ndarray:
        """A state trajectory at the :attr:`knots` interpolated linearly to ``(N+1, M)``."""
        if self.hold == 1:
            return at_knots.copy()
        samples = np.arange(self.num_samples + 1)
        return np.column_stack([np.interp(samples, self.knots, column) for column in at_knots.T])

    def expand_law(self, law: FeedbackLaw) -> FeedbackLaw:
        """A law designed at the learning rate, as the controller applies it every sample.

        Parameters
        ----------
        law : FeedbackLaw
            ``num_blocks`` samples.

        Returns
        -------
        FeedbackLaw
            ``N`` samples: the block's gains and feedforward, the predicted states interpolated
            between the knots, the fallback input held like the feedforward; the design's report
            (stability, weights, bound) unchanged.
        """
        if self.hold == 1:
            return law
        fallback = None if law.fallback_input is None else self.expand(law.fallback_input)
        return dataclasses.replace(law, gains=self.expand(law.gains),
                                   states=self.interpolate_states(law.states),
                                   feedforward=self.expand(law.feedforward), fallback_input=fallback)

"""GP model of unknown discrete-time dynamics ``x(n+1) = f(x(n), u(n))``.

One :class:`~aimole_core.gaussian_process.GaussianProcess` per state variable, all trained on the
same regressors ``v_n = [x(n); u(n)]`` from the last trials. By default each GP learns the
increment ``x(n+1)_m - x(n)_m`` (an equivalent choice that makes the prior mean "the state stays
put" rather than "the state goes to zero"), so ``f(v) = x + g(v)`` and
``df/dx = I + dg/dx``, ``df/du = dg/du``.

All GPs share the training inputs, hence the input normalisation and the centres (training
points or inducing inputs), which lets one vectorised call evaluate every GP's mean and
Jacobian at a batch of points.

With ``linear_mean=True`` (the predictive mode) each GP models only the residual of a linear
map fitted by least squares, ``g(v) = Theta^T [v; 1] + GP(v)``: a GP with an explicit linear
basis (Rasmussen & Williams, section 2.7, in its vague-prior limit). Far from the data an SE
GP falls back to "nothing happens" (zero increment), so a larger torque than any tried is
predicted to do nothing; the linear part extrapolates instead, as the control-affine
mechanics of a robot do. Its state part is projected onto stable dynamics (eigenvalues of
``I + dg/dx`` scaled into the unit disc): iterative learning presumes a plant that returns to
the same start each trial, and an unstable fit (e.g. steep friction near zero velocity read as
a large negative gain) would make an ``N``-step roll-out explode. The residual GPs' length
scales are bounded below by one standard deviation of the data (:data:`RESIDUAL_MIN_LENGTH_SCALE`
in normalised units): finer residual structure (e.g. the sharp Coulomb-friction step at zero
velocity) cannot be extrapolated by a roll-out anyway, and fitting it made the model's
Jacobians noise-fitted (on the simulated SCARA one-step state Jacobians of modulus up to 22
where the plant's stay near 1, and a lifted ``P`` 100 times too large), which is what the
predictive step relies on. The mean then misses that structure; the measured error of the next
trial corrects for it, as in any ILC.

Identification data
-------------------
The linear part can be fitted on more trials than the GPs (``fit(..., linear_trials=...)``);
the learner passes the probes in the feedback mode. There every learning trial's torque is
``u_ff - K (x_measured - x_pred)``: a function of the trial's own measured states, noise
included, so least squares on those trials alone cannot tell what the torque does from what the
state does (the closed-loop identification problem) and its input gain is biased and
ill-conditioned. The probes' torques are excited independently of the states and keep the
input direction identified (test: a linear plant under a state feedback, where the input gain
fitted on its closed-loop trials alone is 17 % off and with three probes 0.5 %). Feedforward
trials' torques are fixed before the trial and carry no such bias, and there the probes made
the fixed benchmark motions worse (docs/BENCHMARKS.md, "Identification data"). The residual
GPs stay local to the recent trials.
"""

from __future__ import annotations

import copy
from typing import List, Optional, Sequence, Tuple

import numpy as np

from .gaussian_process import GaussianProcess, default_bounds, se_mean_and_gradient

#: Lower bound of the residual GPs' length scales with ``linear_mean`` (normalised inputs:
#: one standard deviation of the training data).
RESIDUAL_MIN_LENGTH_SCALE = 1.0


class GPDynamicsModel:
    """One GP per state variable; mean step, Jacobians and variance in original units.

    Parameters
    ----------
    num_states : int
        ``M``.
    num_inputs : int
        ``R``.
    increments : bool
        Learn ``x(n+1) - x(n)`` (default) instead of ``x(n+1)``.
    max_hyper_points, max_centres, restarts : int
        Passed to every :class:`GaussianProcess`.
    seed : int
        Base seed; state ``m`` uses ``seed + m``.
    linear_mean : bool
        Fit a stable linear map first and let the GPs learn its residual (module notes).
    """

    def __init__(
        self,
        num_states: int,
        num_inputs: int,
        *,
        increments: bool = True,
        max_hyper_points: int = 300,
        max_centres: int = 400,
        restarts: int = 1,
        seed: int = 0,
        linear_mean: bool = False,
    ) -> None:
        self.num_states = int(num_states)
        self.num_inputs = int(num_inputs)
        self.increments = bool(increments)
        self.max_hyper_points = max_hyper_points
        self.max_centres = max_centres
        self.restarts = restarts
        self.seed = int(seed)
        self.linear_mean = bool(linear_mean)
        self.gps: List[GaussianProcess] = []
        # linear part: d (target) / d (regressor) and offset; zero without linear_mean
        self.linear_gain = np.zeros((self.num_states + self.num_inputs, self.num_states))
        self.linear_offset = np.zeros(self.num_states)

    @staticmethod
    def training_data(
        trials: Sequence[Tuple[np.ndarray, np.ndarray]], increments: bool
    ) -> Tuple[np.ndarray, np.ndarray]:
        """Stack regressors ``[x(n); u(n)]`` and targets of several trials.

        Parameters
        ----------
        trials : sequence of (u, x)
            ``u`` of shape ``(N, R)``, ``x`` of shape ``(N+1, M)``.
        increments : bool
            Targets ``x(n+1) - x(n)`` instead of ``x(n+1)``.

        Returns
        -------
        regressors : ndarray, shape (sum N, M + R)
        targets : ndarray, shape (sum N, M)
        """
        regressors = np.vstack([np.hstack([x[:-1], u]) for u, x in trials])
        targets = np.vstack([x[1:] - x[:-1] if increments else x[1:] for u, x in trials])
        return regressors, targets

    def fit(
        self,
        trials: Sequence[Tuple[np.ndarray, np.ndarray]],
        warm_starts: Optional[Sequence[np.ndarray]] = None,
        linear_trials: Sequence[Tuple[np.ndarray, np.ndarray]] = (),
    ) -> "GPDynamicsModel":
        """Train every state GP on the given trials.

        Parameters
        ----------
        trials : sequence of (u, x)
            Typically the last ``H = 3`` trials.
        warm_starts : sequence of ndarray, optional
            Per-state log-hyperparameters tried first (the previous fit's optimum).
        linear_trials : sequence of (u, x), optional
            With ``linear_mean``: further trials the linear part (not the GPs) is fitted on,
            typically the probes (module notes "Identification data"). Ignored otherwise.

        Returns
        -------
        GPDynamicsModel
            ``self``.
        """
        regressors, targets = self.training_data(trials, self.increments)
        if self.linear_mean:
            linear_regressors, linear_targets = self.training_data(
                [*trials, *linear_trials], self.increments)
            self.linear_gain, self.linear_offset = stable_linear_fit(
                linear_regressors, linear_targets, self.num_states, self.increments)
            targets = targets - self.linear_part(regressors)
        bounds = None
        if self.linear_mean:
            bounds = default_bounds(regressors.shape[1])
            bounds[:-2, 0] = np.log(RESIDUAL_MIN_LENGTH_SCALE)
        gps = []
        for m in range(self.num_states):
            gp = GaussianProcess(max_hyper_points=self.max_hyper_points, max_centres=self.max_centres,
                                 restarts=self.restarts, seed=self.seed + m, bounds=bounds)
            warm = None if warm_starts is None else warm_starts[m]
            gps.append(gp.fit(regressors, targets[:, m], warm_start=warm))
        return self.use_gps(gps)

    def linear_part(self, regressors: np.ndarray) -> np.ndarray:
        """The linear map's prediction of the targets at ``[x; u]`` rows, shape ``(K, M)``.

        Parameters
        ----------
        regressors : ndarray, shape (K, M + R)
            Rows ``[x; u]``.
        """
        return regressors @ self.linear_gain + self.linear_offset

    def linear_only(self) -> "GPDynamicsModel":
        """A copy that predicts with the stable linear map alone (the residual GPs' mean is 0).

        The fallback where the residual makes the model degenerate along a trajectory (on long
        trials its roll-out can grow without bound); the variance is the fitted model's.

        Returns
        -------
        GPDynamicsModel
            Shares the fitted GPs with ``self``.

        Raises
        ------
        ValueError
            If the model is not fitted or has no linear mean.
        """
        self._require_fit()
        if not self.linear_mean:
            raise ValueError("linear_only needs a model fitted with linear_mean=True")
        linear = copy.copy(self)
        linear.weights = np.zeros_like(self.weights)
        linear.y_mean = np.zeros_like(self.y_mean)
        linear._single_cache = None
        linear._measured_memo = None
        return linear

    def use_gps(self, gps: List[GaussianProcess]) -> "GPDynamicsModel":
        """Predict with these fitted GPs, one per state, all trained on the same regressors.

        Identical inputs give identical normalisation and centres, so the per-state weights and
        length scales are stacked once here for vectorised steps.

        Parameters
        ----------
        gps : list of GaussianProcess
            One fitted GP per state variable.
        """
        self.gps = gps
        self._single_cache: Optional[Tuple[np.ndarray, ...]] = None
        self._measured_memo: Optional[Tuple[np.ndarray, ...]] = None
        first = gps[0]
        self.x_mean, self.x_std, self.centres = first.x_mean, first.x_std, first.centres
        self.weights = np.stack([gp.weights for gp in gps], axis=1)
        self.inv_sq_lengths = np.stack([gp.inv_sq_lengths for gp in gps])
        self.signal_variances = np.array([gp.hyperparameters.signal_variance for gp in gps])
        self.y_mean = np.array([gp.y_mean for gp in gps])
        self.y_std = np.array([gp.y_std for gp in gps])
        return self

    @property
    def log_hyperparameters(self) -> List[np.ndarray]:
        """Fitted log-hyperparameters per state (usable as ``warm_starts``)."""
        return [gp.hyperparameters.to_log() for gp in self.gps]

    @property
    def prior_variances(self) -> np.ndarray:
        """Signal (prior) variance of each state GP's latent function, original units, ``(M,)``.

        The latent variance far from all training data; :meth:`latent_variance` relative to it
        says how much of a prediction still comes from data (0) rather than the prior (1).
        """
        self._require_fit()
        return self.signal_variances * self.y_std**2

    @property
    def noise_variances(self) -> np.ndarray:
        """Learned noise variance of each state's target, original units, shape ``(M,)``."""
        return np.array([gp.hyperparameters.noise_variance * gp.y_std**2 for gp in self.gps])

    def _require_fit(self) -> None:
        if not self.gps:
            raise ValueError("GPDynamicsModel is not fitted; call fit first")

    def step(self, x: np.ndarray, u: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Mean next state and its Jacobians for a batch of (state, input) pairs.

        Parameters
        ----------
        x : ndarray, shape (K, M)
        u : ndarray, shape (K, R)

        Returns
        -------
        x_next : ndarray, shape (K, M)
        a : ndarray, shape (K, M, M)
            ``d x_next / d x``.
        b : ndarray, shape (K, M, R)
            ``d x_next / d u``.
        """
        self._require_fit()
        v = (np.hstack([x, u]) - self.x_mean) / self.x_std
        mean_n, grad_n = se_mean_and_gradient(v, self.centres, self.weights, self.inv_sq_lengths,
                                              self.signal_variances)
        out = self.y_mean + self.y_std * mean_n + self.linear_part(np.hstack([x, u]))
        jac = grad_n * (self.y_std[None, :, None] / self.x_std[None, None, :]) + self.linear_gain.T[None]
        a = jac[:, :, : self.num_states]
        b = jac[:, :, self.num_states:]
        if self.increments:
            out = out + x
            a = a + np.eye(self.num_states)[None]
        return out, a, b

    def measured_step(self, x_measured: np.ndarray, u: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`step` at every measured sample, ``step(x_measured[:-1], u)``, remembered for
        the last trajectory: the anchored roll-outs of one update all start from it.

        Evaluated with :meth:`step_one`, the arithmetic of the single-trajectory roll-out, so
        that an anchored roll-out with ``delta = 0`` reproduces the measured trial exactly.

        Parameters
        ----------
        x_measured : ndarray, shape (N+1, M)
        u : ndarray, shape (N, R)

        Returns
        -------
        x_next, a, b
            As for :meth:`step` (read-only arrays shared between calls).
        """
        memo = self._measured_memo
        if memo is not None and memo[0].shape == x_measured.shape and memo[1].shape == u.shape \
                and np.array_equal(memo[0], x_measured) and np.array_equal(memo[1], u):
            return memo[2]
        self._require_fit()
        num_samples, m = u.shape[0], self.num_states
        out = np.empty((num_samples, m))
        jacobians = np.empty((num_samples, m, m + self.num_inputs))
        for n in range(num_samples):
            out[n] = self.step_one(x_measured[n], u[n], jacobians[n])
        result = (out, jacobians[:, :, :m], jacobians[:, :, m:])
        for array in result:
            array.setflags(write=False)
        self._measured_memo = (np.array(x_measured, copy=True), np.array(u, copy=True), result)
        return result

    def _single_constants(self) -> Tuple[np.ndarray, ...]:
        """Constants of :meth:`step_one` (reset by :meth:`use_gps` and :meth:`linear_only`)."""
        if self._single_cache is None:
            dim = self.num_states + self.num_inputs
            # a last column of ones in the differences makes one product give the gradient
            # sums and the means together
            centres = np.zeros((self.centres.shape[0], dim + 1))
            centres[:, :dim] = self.centres
            exponent = np.zeros((dim + 1, self.num_states))
            exponent[:dim] = -0.5 * self.inv_sq_lengths.T
            scaled_weights = self.weights * self.signal_variances  # (p, M)
            gradient_scale = -self.inv_sq_lengths * (self.y_std[:, None] / self.x_std[None, :])
            gain_t = np.ascontiguousarray(self.linear_gain.T)  # (M, D)
            buffer = np.ones(dim + 1)  # normalised [x; u; 1] of the current point
            self._identity = np.eye(self.num_states)
            self._single_cache = (centres, exponent, scaled_weights, gradient_scale, gain_t,
                                  self.y_mean + self.linear_offset, self.x_mean, 1.0 / self.x_std,
                                  buffer)
        return self._single_cache

    def step_one(self, x: np.ndarray, u: np.ndarray, jacobian: np.ndarray) -> np.ndarray:
        """Mean next state of one (state, input) pair; ``[df/dx, df/du]`` written to ``jacobian``.

        The roll-outs' sequential case: the arithmetic of :meth:`step` fused into a handful of
        numpy calls, since for one point the batched path's per-call overhead dominates (on
        the simulated SCARA, M = 4 and 300 centres, about 4x faster per step).

        Parameters
        ----------
        x : ndarray, shape (M,)
        u : ndarray, shape (R,)
        jacobian : ndarray, shape (M, M + R)
            Output: ``d x_next / d [x; u]``.

        Returns
        -------
        ndarray, shape (M,)
        """
        centres, exponent, scaled_weights, gradient_scale, gain_t, offset, x_mean, inv_std, buffer = \
            self._single_constants()
        m = self.num_states
        v = np.concatenate((x, u))
        np.multiply(v - x_mean, inv_std, out=buffer[:-1])  # buffer[-1] stays 1
        diff = buffer - centres  # (p, D + 1), last column 1
        kern = np.exp((diff * diff) @ exponent)  # (p, M); the ones column has exponent 0
        kern *= scaled_weights
        moments = kern.T @ diff  # (M, D + 1): gradient sums, and the means in the last column
        np.multiply(gradient_scale, moments[:, :-1], out=jacobian)
        jacobian += gain_t
        out = offset + self.y_std * moments[:, -1] + gain_t @ v
        if self.increments:
            out += x
            jacobian[:, :m] += self._identity
        return out

    def latent_variance(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Predictive variance of each state GP's latent function (no noise), original units.

        Parameters
        ----------
        x, u : ndarray
            Batch of states ``(K, M)`` and inputs ``(K, R)``, as for :meth:`step`.

        Returns
        -------
        ndarray, shape (K, M)
        """
        self._require_fit()
        v = (np.hstack([x, u]) - self.x_mean) / self.x_std
        return np.stack([gp.latent_variance_normalised(v) * gp.y_std**2 for gp in self.gps], axis=1)


def stable_linear_fit(
    regressors: np.ndarray, targets: np.ndarray, num_states: int, increments: bool
) -> Tuple[np.ndarray, np.ndarray]:
    """Least-squares linear map of the targets, its state part projected onto stable dynamics.

    Parameters
    ----------
    regressors : ndarray, shape (K, M + R)
        ``[x(n); u(n)]`` rows.
    targets : ndarray, shape (K, M)
        Increments (``increments=True``) or next states.
    num_states : int
        ``M``.
    increments : bool
        Whether the map's state Jacobian is ``I + gain`` (increments) or ``gain``.

    Returns
    -------
    gain : ndarray, shape (M + R, M)
        ``d target / d regressor``; the one-step state Jacobian it implies has every eigenvalue
        of modulus at most 1 (eigenvalues outside the unit disc are scaled onto it, their
        eigenvectors kept).
    offset : ndarray, shape (M,)
    """
    mean, std = regressors.mean(axis=0), regressors.std(axis=0)
    std = np.where(std > 0.0, std, 1.0)  # a constant regressor (e.g. an unused input) has no gain
    design = np.hstack([(regressors - mean) / std, np.ones((regressors.shape[0], 1))])
    # a ridge of 1e-6 per sample (normalised units): directions the data hardly excite get
    # hardly any gain instead of a noise-fitted one
    ridge = 1e-6 * regressors.shape[0] * np.eye(design.shape[1])
    coefficients = np.linalg.solve(design.T @ design + ridge, design.T @ (targets - targets.mean(axis=0)))
    gain = coefficients[:-1] / std[:, None]
    jacobian = gain[:num_states].T + (np.eye(num_states) if increments else 0.0)
    eigenvalues, vectors = np.linalg.eig(jacobian)
    modulus = np.abs(eigenvalues)
    if np.any(modulus > 1.0):
        inverse = np.linalg.pinv(vectors)
        jacobian = np.real(vectors @ np.diag(np.where(modulus > 1.0, eigenvalues / modulus, eigenvalues)) @ inverse)
        gain[:num_states] = (jacobian - (np.eye(num_states) if increments else 0.0)).T
    offset = targets.mean(axis=0) - mean @ gain
    return gain, offset

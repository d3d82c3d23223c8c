"""Autonomous initial excitation: band-limited noise whose size is searched trial by trial.

1. ``f0``: the largest significant frequency of the reference, i.e. the smallest frequency below
   which :data:`SIGNIFICANT_ENERGY` of the reference's spectral energy lies (after removing the
   straight line through its end points, so the periodic extension of the FFT has no jump).
2. Probe shape: zero-mean Gaussian noise through a zero-phase Butterworth low-pass with cut-off
   ``f0`` (``scipy.signal.sosfiltfilt``), scaled to standard deviation ``sigma_I`` per input.
3. Search: the first probe is small; after each probe the learner estimates the measurement
   noise of every output from that trial itself (the white-noise floor of the spectrum above
   the excited band, Hann-windowed) and the response's signal-to-noise ratio on the
   sample-to-sample changes of the output, the quantity the increment GPs learn from. Probing
   stops when every output's ratio reaches :data:`DETECTION_SNR`; otherwise ``sigma_I``
   doubles (:data:`PROBE_GROWTH`)::

       sigma_I(k+1) = 2 sigma_I(k)

   The growth is *not* extrapolated from the measured ratio (which assumes a linear response):
   below a friction break-away (stiction) the response is far weaker than linear, so a x100
   step computed from a barely detectable probe moves the plant by a large fraction of its
   range. Doubling (6 dB per probe) keeps every probe's input within twice that of a probe
   whose response was already measured; :data:`MAX_PROBES` = 8 still spans ``2^7 = 128``
   times the first probe, more than the factor 100 from the first probe (1 % of the half
   range) to the full input range.
   Probes are never made larger than the task: the scale-up is capped so the predicted
   output excursion stays below :data:`RESPONSE_CAP` times the reference's own excursion from
   the start, and probing stops once a probe reaches it (with very noisy sensors the ratio
   target would otherwise demand motions larger than the reference). Probe trials are trials:
   they are observed, counted and used as GP training data.
"""

from __future__ import annotations

from typing import Optional, Tuple

import numpy as np
from scipy.signal import butter, sosfiltfilt

#: Share of the reference's spectral energy below the significant frequency.
SIGNIFICANT_ENERGY = 0.99
#: "Clearly exceeds the noise": response increments at least this many noise standard deviations.
DETECTION_SNR = 3.0
#: Growth of ``sigma_I`` per probe: never extrapolated linearly from a weak (possibly
#: sub-break-away) response; doubling per probe, see the module notes.
PROBE_GROWTH = 2.0
#: Largest probe response as a fraction of the reference's RMS excursion from the start output.
RESPONSE_CAP = 0.25
#: Probing ends after this many probes even if the response stays weak (learning then starts);
#: 2^(8-1) = 128 > 100 lets doubling probes reach the full range from 1 % of it.
MAX_PROBES = 8
#: First probe's standard deviation relative to the admissible half range (or absolute).
INITIAL_RELATIVE_STD = 1e-2
INITIAL_ABSOLUTE_STD = 1e-2


def remove_end_line(signal: np.ndarray) -> np.ndarray:
    """Subtract, per column, the straight line through the first and last sample."""
    ramp = np.linspace(0.0, 1.0, signal.shape[0])[:, None]
    return signal - signal[:1] - ramp * (signal[-1:] - signal[:1])


def significant_frequency(reference: np.ndarray, sample_time: float) -> float:
    """Largest significant frequency ``f0`` of a reference (Hz).

    Parameters
    ----------
    reference : ndarray, shape (N, O)
    sample_time : float

    Returns
    -------
    float
        Between the frequency resolution ``1 / (N Ts)`` and 90 % of the Nyquist frequency.
    """
    num_samples = reference.shape[0]
    spectrum = np.abs(np.fft.rfft(remove_end_line(reference), axis=0)) ** 2
    energy = np.cumsum(spectrum.sum(1))
    freqs = np.fft.rfftfreq(num_samples, sample_time)
    nyquist = 0.5 / sample_time
    if energy[-1] <= 0.0:  # a constant or straight-line reference: nothing to resolve
        return float(min(freqs[1] if freqs.size > 1 else nyquist, 0.9 * nyquist))
    index = int(np.searchsorted(energy, SIGNIFICANT_ENERGY * energy[-1]))
    resolution = 1.0 / (num_samples * sample_time)
    return float(np.clip(freqs[min(index, freqs.size - 1)], resolution, 0.9 * nyquist))


def lowpass_noise(
    num_samples: int, num_inputs: int, cutoff: float, sample_time: float, rng: np.random.Generator
) -> np.ndarray:
    """Zero-mean Gaussian noise low-passed without phase shift, unit standard deviation.

    Parameters
    ----------
    num_samples, num_inputs : int
    cutoff : float
        Butterworth cut-off in Hz (below Nyquist).
    sample_time : float
    rng : numpy.random.Generator

    Returns
    -------
    ndarray, shape (N, R)
    """
    noise = rng.standard_normal((num_samples, num_inputs))
    wn = min(cutoff * 2.0 * sample_time, 0.99)
    sos = butter(4, wn, btype="low", output="sos")
    default_pad = 3 * (2 * len(sos) + 1 - min((sos[:, 2] == 0).sum(), (sos[:, 5] == 0).sum()))
    filtered = sosfiltfilt(sos, noise, axis=0, padlen=min(default_pad, num_samples - 1))
    filtered -= filtered.mean(0)
    std = filtered.std(0)
    return filtered / np.where(std > 0.0, std, 1.0)


def noise_std_estimate(outputs: np.ndarray, excited_fraction: float) -> np.ndarray:
    """White measurement-noise standard deviation per output from the high-frequency floor.

    Uses the Hann-windowed periodogram bins above ``max(2 f0, Nyquist / 2)`` (given as the
    fraction ``excited_fraction = f0 / Nyquist``), where a low-passed response has no energy:
    for white noise ``E|X_k|^2 = sigma^2 sum(h^2)``.

    Parameters
    ----------
    outputs : ndarray, shape (N, O)
    excited_fraction : float
        ``f0 / f_Nyquist``.

    Returns
    -------
    ndarray, shape (O,)
    """
    num_samples = outputs.shape[0]
    window = np.hanning(num_samples) if num_samples > 2 else np.ones(num_samples)
    spectrum = np.abs(np.fft.rfft(remove_end_line(outputs) * window[:, None], axis=0)) ** 2
    bins = spectrum.shape[0]
    start = int(np.floor(min(max(2.0 * excited_fraction, 0.5), 0.9) * (bins - 1)))
    band = spectrum[start:] if start < bins else spectrum[-1:]
    return np.sqrt(band.mean(0) / np.sum(window**2))


def increment_snr(outputs: np.ndarray, start_output: np.ndarray, noise_std: np.ndarray) -> np.ndarray:
    """Signal-to-noise ratio of the output's sample-to-sample changes, per output.

    ``sqrt(max(mean(d^2) - 2 sigma^2, 0)) / (sqrt(2) sigma)`` with ``d`` the first differences of
    ``[C x0; y]`` (white noise of std ``sigma`` has difference variance ``2 sigma^2``).
    """
    diffs = np.diff(np.vstack([start_output[None], outputs]), axis=0)
    excess = np.maximum(np.mean(diffs**2, axis=0) - 2.0 * noise_std**2, 0.0)
    with np.errstate(divide="ignore"):
        return np.where(noise_std > 0.0, np.sqrt(excess) / (np.sqrt(2.0) * noise_std), np.inf)


class ExcitationSearch:
    """Proposes probe inputs and decides, from each probe's outputs, when probing is done.

    Parameters
    ----------
    reference : ndarray, shape (N, O)
    sample_time : float
    num_inputs : int
    input_limits : (low, high) or None
        Probes are centred on the admissible input closest to zero and scaled so they stay
        inside the limits.
    seed : int
    """

    def __init__(
        self,
        reference: np.ndarray,
        sample_time: float,
        num_inputs: int,
        input_limits: Optional[Tuple[np.ndarray, np.ndarray]],
        seed: int,
    ) -> None:
        self.num_samples = reference.shape[0]
        self.num_inputs = num_inputs
        self.sample_time = sample_time
        self.cutoff = significant_frequency(reference, sample_time)
        self.reference = reference
        self.seed = seed
        self.probes_done = 0
        self.finished = False
        self.noise_std: Optional[np.ndarray] = None
        self.last_snr: Optional[np.ndarray] = None
        if input_limits is None:
            self.centre = np.zeros(num_inputs)
            self.room = np.full(num_inputs, np.inf)
        else:
            low, high = input_limits
            centre = np.clip(0.0, low, high)
            # zero on a bound leaves no room for zero-mean noise: centre in the box instead
            at_bound = ((centre == low) | (centre == high)) & np.isfinite(low) & np.isfinite(high)
            self.centre = np.where(at_bound, 0.5 * (low + high), centre)
            self.room = np.minimum(high - self.centre, self.centre - low)
        self.scale = np.where(np.isfinite(self.room), INITIAL_RELATIVE_STD * self.room, INITIAL_ABSOLUTE_STD)
        self._next = self._probe(self.scale)

    def _shape(self, index: int) -> np.ndarray:
        rng = np.random.default_rng([self.seed, index])
        return lowpass_noise(self.num_samples, self.num_inputs, self.cutoff, self.sample_time, rng)

    def _probe(self, std: np.ndarray) -> np.ndarray:
        shape = self._shape(self.probes_done)
        peak = np.abs(shape).max(0)
        capped = np.minimum(std, np.where(peak > 0.0, self.room / np.where(peak > 0.0, peak, 1.0), std))
        self.applied_std = capped
        return self.centre + capped * shape

    def next_probe(self) -> np.ndarray:
        """The next probe input, shape ``(N, R)``."""
        return self._next.copy()

    def proposal_after(self, outputs: np.ndarray, start_output: np.ndarray) -> "ExcitationSearch":
        """A copy of the search updated with one probe's outputs (the original is unchanged).

        Parameters
        ----------
        outputs : ndarray, shape (N, O)
            Measured ``y`` of the probe.
        start_output : ndarray, shape (O,)
            ``C x0`` of that trial.

        Returns
        -------
        ExcitationSearch
            ``finished`` tells whether learning should start.
        """
        new = object.__new__(ExcitationSearch)
        new.__dict__.update(self.__dict__)
        new.noise_std = noise_std_estimate(outputs, self.cutoff * 2.0 * self.sample_time)
        new.last_snr = increment_snr(outputs, start_output, new.noise_std)
        new.probes_done = self.probes_done + 1
        worst = float(np.min(new.last_snr))
        # output excursion of the probe against the task's own excursion (noise power removed)
        excursion = np.mean((outputs - start_output) ** 2) - 2.0 * np.mean(new.noise_std**2)
        response = np.sqrt(max(excursion, 0.0))
        task = np.sqrt(np.mean((self.reference - start_output) ** 2))
        room_to_cap = RESPONSE_CAP * task / max(response, float(np.sqrt(np.mean(new.noise_std**2))), 1e-300)
        saturated = bool(np.all(self.applied_std < self.scale))  # already at the input limits
        if (worst >= DETECTION_SNR or saturated or room_to_cap <= 1.0
                or new.probes_done >= MAX_PROBES):
            new.finished = True
            new._next = None
            return new
        new.scale = self.applied_std * min(PROBE_GROWTH, room_to_cap)
        new._next = new._probe(new.scale)
        return new

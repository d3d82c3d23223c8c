"""Excitation: significant frequency, zero-phase band limit, noise estimate, probe search."""

from __future__ import annotations

import numpy as np
import pytest

from aimole_core.excitation import (DETECTION_SNR, MAX_PROBES, PROBE_GROWTH, ExcitationSearch, lowpass_noise, noise_std_estimate,
                                    significant_frequency)

TS = 0.01
N = 1000


def test_significant_frequency_of_a_two_tone_reference():
    t = np.arange(N) * TS  # 10 s: 0.1 Hz bins
    reference = np.stack([np.sin(2 * np.pi * 0.5 * t), 0.5 * np.sin(2 * np.pi * 3.0 * t)], 1)
    assert significant_frequency(reference, TS) == pytest.approx(3.0, abs=0.11)
    quiet = np.stack([np.sin(2 * np.pi * 0.5 * t), 1e-3 * np.sin(2 * np.pi * 3.0 * t)], 1)
    assert significant_frequency(quiet, TS) == pytest.approx(0.5, abs=0.11)


def test_lowpass_noise_has_unit_std_and_no_content_above_the_cut_off():
    noise = lowpass_noise(N, 2, 2.0, TS, np.random.default_rng(0))
    np.testing.assert_allclose(noise.std(0), 1.0, rtol=1e-12)
    np.testing.assert_allclose(noise.mean(0), 0.0, atol=1e-12)
    # Hann window: the periodic extension's end jump would otherwise leak into every bin
    power = np.abs(np.fft.rfft(noise * np.hanning(N)[:, None], axis=0)) ** 2
    freqs = np.fft.rfftfreq(N, TS)
    assert power[freqs > 6.0].sum() < 1e-6 * power.sum()
    assert power[freqs < 2.0].sum() > 0.8 * power.sum()


def test_noise_estimate_recovers_white_noise_under_a_smooth_response():
    rng = np.random.default_rng(1)
    t = np.arange(N) * TS
    smooth = np.stack([0.3 * np.sin(2 * np.pi * 0.4 * t) + 0.1 * t, 0.2 * (1 - np.cos(2 * np.pi * t))], 1)
    sigma = np.array([1e-3, 3e-4])
    measured = smooth + sigma * rng.standard_normal((N, 2))
    estimate = noise_std_estimate(measured, excited_fraction=1.0 / 50.0)
    np.testing.assert_allclose(estimate, sigma, rtol=0.15)


class IntegratorPlant:
    """y(n+1) = y(n) + gain * Ts * u(n) plus white measurement noise."""

    def __init__(self, gain, noise):
        self.gain, self.noise, self.rng = gain, noise, np.random.default_rng(2)

    def outputs(self, u):
        y = np.cumsum(self.gain * TS * u, axis=0)
        return y + self.noise * self.rng.standard_normal(y.shape)


def run_search(plant, limits=None):
    t = np.arange(300) * TS
    reference = np.stack([np.sin(2 * np.pi * 0.5 * t), np.cos(2 * np.pi * 0.5 * t)], 1)
    search = ExcitationSearch(reference, TS, 2, limits, seed=0)
    probes = []
    while not search.finished:
        u = search.next_probe()
        probes.append(u)
        search = search.proposal_after(plant.outputs(u), np.zeros(2))
    return search, probes


def test_probing_raises_the_excitation_until_the_response_clearly_exceeds_the_noise():
    search, probes = run_search(IntegratorPlant(gain=0.5, noise=5e-4))
    assert len(probes) >= 2
    assert np.all(search.last_snr >= DETECTION_SNR)
    stds = [p.std() for p in probes]
    assert all(b > a for a, b in zip(stds, stds[1:]))
    np.testing.assert_allclose(search.noise_std, 5e-4, rtol=0.25)


def test_probes_respect_input_limits_and_stop_when_saturated():
    low, high = np.array([-0.05, -0.02]), np.array([0.05, 0.3])
    search, probes = run_search(IntegratorPlant(gain=0.01, noise=1e-2), (low, high))
    for p in probes:
        assert np.all(p >= low) and np.all(p <= high)
    assert search.finished and len(probes) <= MAX_PROBES


def test_on_a_stiction_plant_the_excitation_grows_at_most_by_the_documented_factor():
    from core_plants import StictionPlant

    plant = StictionPlant()
    t = np.arange(60) * plant.ts
    reference = np.stack([0.5 * np.sin(np.pi * t / t[-1]) ** 2, -0.3 * np.sin(np.pi * t / t[-1]) ** 2], 1)
    limits = (np.array([-20.0, -10.0]), np.array([20.0, 10.0]))
    search = ExcitationSearch(reference, plant.ts, 2, limits, seed=0)
    stds = []
    while not search.finished:
        u = search.next_probe()
        stds.append(u.std(0))
        x = plant.run_trial(u)
        search = search.proposal_after(x[1:, :2], x[0, :2])
    assert len(stds) >= 2  # the first probe (1 % of the range) is below break-away
    growth = np.array(stds[1:]) / np.array(stds[:-1])
    assert np.all(growth <= PROBE_GROWTH * (1 + 1e-9)), growth

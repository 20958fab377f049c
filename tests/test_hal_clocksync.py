"""Clock sync: GPIO marks land on the right sample despite USB jitter and drift."""

from __future__ import annotations

import numpy as np
import pytest

from hal.clocksync import ClockSync


def simulate(ppm, jitter=0.010, latency=0.0003, seconds=120.0, seed=0, ppm_end=None):
    """Board samples at 500 Hz * (1 - ppm), read by the host every ~10 ms; returns the
    clock sync and the true host time of every board sample (a function)."""
    rng = np.random.default_rng(seed)
    t0 = 5000.0
    ppm_end = ppm if ppm_end is None else ppm_end

    def true_time(c):
        # period drifts linearly from ppm to ppm_end over the run
        c = np.asarray(c, dtype=float)
        p0 = 0.002 * (1 + ppm * 1e-6)
        dp = 0.002 * (ppm_end - ppm) * 1e-6 / (seconds * 500)
        return t0 + p0 * c + 0.5 * dp * c * c

    cs = ClockSync(500.0)
    c = 0
    t = t0
    errors = []
    while t < t0 + seconds:
        t += rng.uniform(0.002, 0.012)  # when the host reads
        while true_time(c + 1) <= t:
            c += 1
        cs.update(c, max(t, true_time(c) + latency + rng.uniform(0, jitter)))
        if t > t0 + 10 and rng.random() < 0.05:  # a button edge, kernel-timestamped
            true_c = rng.uniform(c - 50, c)
            est = cs.host_to_counter(true_time(true_c))
            errors.append(est - true_c)
    return cs, np.array(errors)


@pytest.mark.parametrize("ppm", [-200.0, 0.0, 200.0])
def test_marks_land_within_one_sample_with_10ms_jitter(ppm):
    cs, err = simulate(ppm)
    assert np.abs(err).max() < 1.0  # samples (2 ms)
    assert cs.ppm == pytest.approx(ppm, abs=20)


def test_tracks_a_drifting_oscillator():
    cs, err = simulate(-200.0, ppm_end=200.0, seconds=300.0, seed=3)
    assert np.abs(err).max() < 1.0


def test_counter_and_host_time_are_inverse():
    cs, _ = simulate(100.0, seconds=20)
    c = np.array([100.0, 5000.0])
    assert cs.host_to_counter(cs.counter_to_host(c)) == pytest.approx(c)

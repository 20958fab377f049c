"""Sensor models: reproducibility, the individual error terms, vibration."""

import math
from dataclasses import replace

import numpy as np
import pytest

from hal.sim import simulate
from hal.sim.sensors import (
    DEG,
    SensorModel,
    Vibration,
    fog,
    ja5v,
    mems_accel,
    mems_gyro,
    vibration_gyro,
)
from ins.earth import G0


def test_seeds_reproduce_and_differ():
    a = simulate(seed=3, interval=None)
    b = simulate(seed=3, interval=None)
    c = simulate(seed=4, interval=None)
    np.testing.assert_array_equal(a.samples, b.samples)
    d = np.abs(a.samples[:, 1:] - c.samples[:, 1:])
    assert (d.max(axis=0) > 0).all()
    np.testing.assert_array_equal(a.samples[:, 0], c.samples[:, 0])


def test_perfect_sensors_output_the_ideal_signals():
    run = simulate(gyro="perfect", accel="perfect", vibration=False)
    np.testing.assert_array_equal(run.samples[:, 1:4], run.truth.f_b)
    np.testing.assert_array_equal(run.samples[:, 4:7], run.truth.w_ib_b)


def test_bias_only_mean_minus_truth_is_the_bias():
    acc, gyr = ja5v().only("bias"), vibration_gyro().only("bias")
    run = simulate(gyro=gyr, accel=acc, vibration=False)
    err = run.samples[:, 1:] - np.column_stack([run.truth.f_b, run.truth.w_ib_b])
    np.testing.assert_allclose(err.mean(axis=0)[:3], [0.005, 0.020, -0.002], atol=1e-12)
    np.testing.assert_allclose(err.mean(axis=0)[3:] / DEG, [0.788, 0.639, 0.082], atol=1e-12)
    np.testing.assert_allclose(err.std(axis=0), 0.0, atol=1e-12)


def test_vibration_is_exactly_zero_while_stopped():
    run = simulate(gyro="perfect", accel="perfect", vibration=True, interval=10.0)
    still = run.truth.speed == 0.0
    assert still.sum() > 0.3 * len(still)
    assert np.all(run.vibration[still] == 0.0)
    ideal = np.column_stack([run.truth.f_b, run.truth.w_ib_b])
    np.testing.assert_array_equal(run.samples[still, 1:], ideal[still])
    moving = run.truth.speed > 1.0
    rms = np.sqrt((run.vibration[moving] ** 2).mean(axis=0))
    assert (rms > 0.5 * np.array([0.1, 0.1, 0.3, DEG, DEG, 0.3 * DEG])).all()


def test_vibration_grows_with_speed():
    vib = Vibration()
    speed = np.concatenate([np.full(50000, 0.7), np.full(50000, 2.8)])
    f, w = vib.generate(speed, 500.0, seed=1)
    slow, fast = f[5000:45000].std(axis=0), f[55000:95000].std(axis=0)
    np.testing.assert_allclose(fast / slow, 4.0, rtol=0.1)


def test_saturation_clips_at_range_and_counts():
    m = SensorModel(name="clip", range=1.0)
    x = np.zeros((100, 3))
    x[10:20, 0] = 3.0
    x[30:35, 2] = -2.0
    y, sat = m.apply(x, 500.0)
    assert y.max() == 1.0 and y.min() == -1.0
    np.testing.assert_array_equal(sat, [10, 0, 5])
    # the fog preset clips at ±90 °/s
    y, sat = fog().only("range").apply(np.full((10, 3), 100 * DEG), 500.0)
    np.testing.assert_allclose(y, 90 * DEG)
    assert sat.tolist() == [10, 10, 10]


def test_quantisation_steps():
    m = SensorModel(resolution=0.5)
    y, _ = m.apply(np.array([[0.2, 0.3, -0.74]]), 500.0)
    np.testing.assert_array_equal(y, [[0.0, 0.5, -0.5]])


@pytest.mark.parametrize(
    "model, sigma", [(fog, 0.06 * DEG), (vibration_gyro, 0.1 * DEG), (ja5v, 1e-4 * G0)]
)
def test_resolution_is_the_noise_sigma_in_band(model, sigma):
    m = model().only("noise", "bandwidth")
    y, _ = m.apply(np.zeros((200000, 3)), 500.0, seed=7)
    np.testing.assert_allclose(y.std(axis=0), sigma, rtol=0.03)
    # and the low-frequency density is the noise density: the 1 s means scatter as N/√1s
    means = y[: 200000 // 500 * 500].reshape(-1, 500, 3).mean(axis=1)
    np.testing.assert_allclose(means.std(axis=0), m.noise_density, rtol=0.2)


def test_bandwidth_is_a_first_order_lowpass():
    m = SensorModel(bandwidth=20.0)
    t = np.arange(20000) / 500.0
    for f, gain in ((0.1, 1.0), (10.0, 1 / math.sqrt(1.25)), (20.0, 1 / math.sqrt(2))):
        x = np.column_stack([np.sin(2 * math.pi * f * t)] * 3)
        y, _ = m.apply(x, 500.0)
        amp = np.sqrt(2) * y[5000:].std(axis=0)
        np.testing.assert_allclose(amp, gain, rtol=0.01)
    y, _ = m.apply(np.ones((100, 3)), 500.0)  # unity DC gain from steady state
    np.testing.assert_allclose(y, 1.0, rtol=1e-14)


def test_scale_factor_and_misalignment():
    m = SensorModel(
        scale_factor=[0.01, 0.0, 0.0], misalignment=[[0, 0, 0], [0.002, 0, 0], [0, 0, 0]]
    )
    y, _ = m.apply(np.array([[2.0, 0.0, 0.0]]), 500.0)
    np.testing.assert_allclose(y, [[2.02, 0.004, 0.0]], atol=1e-15)


def test_a_g_sensitive_gyro_reads_the_specific_force_it_feels():
    """The BMI160's 0.1 deg/s/g: at rest under gravity a steady rate error (what its
    turn-on bias absorbs), under a foot's 4 g a transient one the bias does not."""
    m = mems_gyro().only("g_sensitivity")
    g = np.asarray(m.g_sensitivity)
    assert 0 < np.abs(g).max() <= 0.1 * DEG / G0 + 1e-18
    f = np.array([[0.0, 0.0, G0], [4 * G0, 0.0, G0]])
    y, _ = m.apply(np.zeros((2, 3)), 500.0, force=f)
    np.testing.assert_allclose(y, f @ g.T, rtol=1e-12)
    assert not fog().stream(500.0).needs_force  # a FOG's g-sensitivity is not modelled
    # the simulator gives it the specific force: standing, gravity's share on the rates
    kw = dict(route="paper", accel=mems_accel(), seed=2, vibration=False, align=2.0)
    on = simulate(gyro=mems_gyro(), **kw)
    off = simulate(gyro=mems_gyro().without("g_sensitivity"), **kw)
    rest = slice(10, 900)
    d = (on.samples[rest, 4:7] - off.samples[rest, 4:7]).mean(axis=0)
    np.testing.assert_allclose(d, g @ on.truth.f_b[rest].mean(axis=0), atol=2e-5)


def test_a_sensor_warming_up_drifts_by_its_tempco_first_order():
    m = replace(mems_accel().only("thermal"), warm_up=3.0)
    assert m.warm_up_tau == 600.0 and np.abs(m.tempco).max() == pytest.approx(1e-3 * G0)
    t = np.array([0.0, 600.0, 6000.0])
    y, _ = m.apply(np.zeros((30001, 3)), 5.0)  # 5 Hz: 6000 s
    np.testing.assert_allclose(y[(t * 5).astype(int)], np.outer(1 - np.exp(-t / 600), m.tempco) * 3)
    assert not np.any(mems_accel().only("thermal").apply(np.zeros((10, 3)), 5.0)[0])  # warmed


def test_switching_a_term_off_keeps_the_others_realisation():
    x = np.zeros((5000, 3))
    full, _ = fog().without("resolution", "range").apply(x, 500.0, seed=5)
    no_gm, _ = fog().without("resolution", "range", "bias_gm").apply(x, 500.0, seed=5)
    gm_only, _ = fog().only("bias_gm").apply(x, 500.0, seed=5)
    np.testing.assert_allclose(full - no_gm, gm_only, atol=1e-15)


def test_bias_random_walk_grows_like_sqrt_time():
    m = SensorModel(bias_rw=[1e-3, 1e-3, 1e-3])
    ends = [m.apply(np.zeros((5001, 3)), 500.0, seed=s)[0][-1] for s in range(300)]
    # after 10 s: sigma = 1e-3 * sqrt(10)
    assert np.std(ends) == pytest.approx(1e-3 * math.sqrt(10.0), rel=0.1)


def test_unknown_term_and_preset_raise():
    with pytest.raises(ValueError, match="unknown sensor error term"):
        fog().without("wobble")
    with pytest.raises(ValueError, match="unknown gyro preset"):
        simulate(gyro="laser")


def test_drawn_residuals_are_one_instrument_per_seed_within_the_bounds():
    base = ja5v()
    a, b, again = base.drawn(1), base.drawn(2), base.drawn(1)
    assert np.array_equal(a.scale_factor, again.scale_factor)
    assert not np.array_equal(a.scale_factor, b.scale_factor)
    assert np.all(np.abs(a.scale_factor) <= np.max(np.abs(base.scale_factor)))
    assert np.all(np.abs(a.misalignment) <= np.max(np.abs(base.misalignment)))
    assert np.all(np.diag(a.misalignment) == 0) and np.any(a.misalignment != 0)
    assert np.array_equal(a.bias, base.bias) and np.array_equal(a.noise_density, base.noise_density)
    fixed = simulate(interval=20.0, seed=4, residuals="fixed")
    drawn = simulate(interval=20.0, seed=4, residuals="drawn")
    assert np.array_equal(fixed.accel.scale_factor, base.scale_factor)
    assert np.array_equal(drawn.accel.scale_factor, base.drawn(4, 0).scale_factor)
    assert not np.array_equal(drawn.gyro.misalignment, fog().misalignment)
    assert np.array_equal(drawn.truth.r, fixed.truth.r)  # the same survey, another box
    with pytest.raises(ValueError, match="residuals"):
        simulate(interval=20.0, seed=4, residuals="random")

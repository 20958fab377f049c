"""The mems and tactical presets: their datasheet figures reach the simulated output."""

import math

import numpy as np
import pytest

from hal.sim import simulate
from hal.sim.sensors import (
    ACCEL_PRESETS,
    DEG,
    GYRO_PRESETS,
    accel_model,
    gyro_model,
    mems_accel,
    mems_gyro,
    tactical_accel,
    tactical_gyro,
)
from ins.earth import G0

RATE = 500.0
UG = 1e-6 * G0
DEG_H = DEG / 3600.0

# (preset, the datasheet's white-noise figure in its own unit, that unit in SI)
NOISE = [
    (mems_accel, 180.0, UG),  # µg/√Hz
    (mems_gyro, 0.007, DEG),  # °/s/√Hz
    (tactical_accel, 0.06, 1.0 / 60.0),  # m/s/√h (VRW)
    (tactical_gyro, 0.15, DEG / 60.0),  # °/√h (ARW)
]
ALL = [mems_accel, mems_gyro, tactical_accel, tactical_gyro]


def test_registered_by_name():
    assert ACCEL_PRESETS["mems"] is mems_accel and ACCEL_PRESETS["tactical"] is tactical_accel
    assert GYRO_PRESETS["mems"] is mems_gyro and GYRO_PRESETS["tactical"] is tactical_gyro
    assert accel_model("mems").name == gyro_model("mems").name == "mems"
    assert accel_model("tactical").name == gyro_model("tactical").name == "tactical"


@pytest.mark.parametrize("preset, figure, unit", NOISE)
def test_standstill_white_noise_is_the_datasheet_density(preset, figure, unit):
    m = preset().only("noise", "bandwidth")
    y, _ = m.apply(np.zeros((400_000, 3)), RATE, seed=11)
    # 1 s means scatter as N/sqrt(1 s) (the Allan deviation at 1 s of white noise),
    # read back in the datasheet's unit; point-sampled, the band above Nyquist folds
    # back by the factor the module documents (4 % at most here)
    a = math.exp(-2 * math.pi * m.bandwidth / RATE)
    alias = math.sqrt(math.pi * m.bandwidth / RATE * (1 + a) / (1 - a))
    assert 1.0 < alias < 1.045
    means = y.reshape(-1, int(RATE), 3).mean(axis=1)
    np.testing.assert_allclose(means.std(axis=0) / unit, figure * alias, rtol=0.08)
    # the band-limited sample noise: N^2 pi f_c
    np.testing.assert_allclose(
        y.std(axis=0), figure * unit * math.sqrt(math.pi * m.bandwidth), rtol=0.03
    )


def _bias_spread(m, t):
    """1-sigma of what moves a t-second standstill mean off the turn-on bias: the
    white noise, the wander (from 0 at switch-on) and the random walk."""
    return (
        m.noise_density / math.sqrt(t)
        + m.bias_gm_sigma * math.sqrt(1 - math.exp(-2 * t / m.bias_gm_tau))
        + m.bias_rw * math.sqrt(t)
    )


@pytest.mark.parametrize("preset", ALL)
def test_turn_on_bias_appears_at_standstill(preset):
    m = preset()
    t = 60.0
    y, sat = m.apply(np.zeros((int(t * RATE), 3)), RATE, seed=3)
    assert sat.tolist() == [0, 0, 0]
    off = np.abs(y.mean(axis=0) - m.bias)
    np.testing.assert_array_less(off, 4 * _bias_spread(m, t) + m.resolution)
    if m.name == "mems":  # large: it stands far out of the in-run wander
        assert np.all(np.abs(m.bias) > 20 * _bias_spread(m, t))


def test_mems_turn_on_bias_is_tens_of_mg_and_tenths_of_deg_per_s():
    a, g = mems_accel().bias, mems_gyro().bias
    assert np.all((np.abs(a) > 10e-3 * G0) & (np.abs(a) < 40e-3 * G0))  # BMI160 ±40 mg
    assert np.all((np.abs(g) > 0.1 * DEG) & (np.abs(g) < 3.0 * DEG))  # BMI160 ±3 °/s


@pytest.mark.parametrize(
    "preset, full",
    [
        (mems_accel, 16 * G0),
        (mems_gyro, 2000 * DEG),
        (tactical_accel, 10 * G0),
        (tactical_gyro, 400 * DEG),
    ],
)
def test_saturates_at_the_datasheet_range(preset, full):
    x = np.zeros((1000, 3))
    x[100:300, 0] = 1.5 * full
    x[400:450, 2] = -1.2 * full
    m = preset()
    _, sat = m.only("range").apply(x, RATE)
    np.testing.assert_array_equal(sat, [200, 0, 50])
    y, sat = m.apply(x, RATE, seed=1)  # all terms: the filter rounds the step's edge
    assert 190 <= sat[0] <= 200 and sat[1] == 0 and 45 <= sat[2] <= 50
    assert np.all(np.abs(y) <= full)
    np.testing.assert_allclose(y[120:300, 0], full, atol=m.resolution)
    np.testing.assert_allclose(y[420:450, 2], -full, atol=m.resolution)


@pytest.mark.parametrize(
    "preset, step", [(mems_accel, 32 * G0 / 65536), (mems_gyro, 4000 * DEG / 65536)]
)
def test_mems_output_is_16_bit_counts(preset, step):
    y, _ = preset().apply(np.full((2000, 3), 0.3), RATE, seed=2)
    counts = y / step
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
    assert len(np.unique(counts[:, 0])) > 3  # the noise dithers over several counts


@pytest.mark.parametrize(
    "preset, figure, unit",
    [
        (mems_accel, 40.0, UG),
        (mems_gyro, 5.0, DEG_H),
        (tactical_accel, 50.0, UG),
        (tactical_gyro, 1.0, DEG_H),
    ],
)
def test_bias_instability_wanders_with_its_sigma(preset, figure, unit):
    m = preset().only("bias_gm")
    rate = 2.0  # the wander only: 300 correlation times cheaply
    n = int(300 * m.bias_gm_tau * rate)
    y, _ = m.apply(np.zeros((n, 3)), rate, seed=5)
    np.testing.assert_allclose(y.std(axis=0) / unit, figure, rtol=0.2)


def test_a_survey_simulates_with_the_new_presets():
    run = simulate(gyro="mems", accel="mems", interval=None, seed=1)
    assert run.gyro.name == run.accel.name == "mems"
    still = run.truth.speed == 0.0
    err = run.samples[still, 4:7] - run.truth.w_ib_b[still]
    # the gyro's turn-on bias shows at the standstills, beyond the Earth rate, with
    # gravity's share through its g-sensitivity
    g = mems_gyro().g_sensitivity @ run.truth.f_b[still].mean(axis=0)
    np.testing.assert_allclose(err.mean(axis=0), mems_gyro().bias + g, atol=0.05 * DEG)

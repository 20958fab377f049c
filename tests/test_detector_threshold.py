"""The detector's thresholds from the IMU description and the rest measured
(ins.stationarity.threshold): the statistic's distribution at rest as the description
predicts it, a standstill noisier than described raising them, a set threshold kept."""

import numpy as np
import pytest

from hal.sim import simulate
from hal.sim.sensors import imu_spec
from ins.config import NavConfig
from ins.stationarity import (
    FALSE_MOTION,
    REST_SCALE,
    low_threshold,
    rest_quantile,
    rest_scale,
    stationary_stat,
    threshold,
    turn_ratio,
)

RATE = 500.0


PAIRS = [("ja5v", "fog"), ("mems", "mems"), ("tactical", "tactical"), ("ja5v", "vibration")]


@pytest.mark.parametrize("accel, gyro", PAIRS)
def test_the_rest_statistic_is_distributed_as_the_description_predicts(accel, gyro):
    sim = simulate(accel=accel, gyro=gyro, align=30.0, interval=50.0, seed=3)
    cfg = NavConfig(imu=imu_spec(accel, gyro))
    t = sim.samples[:, 0]
    rest = sim.samples[(t > 0.5) & (t < 29.5)]
    stat = stationary_stat(rest, cfg, RATE)[50:]
    gamma, low = threshold(cfg, RATE), low_threshold(cfg, RATE)
    # its median and 90 % point where the model puts them (each sensor's own noise,
    # its output filter, the largest axis as the scale), and never beyond the threshold
    assert np.median(stat) == pytest.approx(rest_quantile(cfg, RATE, 0.5), rel=0.04)
    assert np.quantile(stat, 0.9) == pytest.approx(low, rel=0.05)
    assert stat.max() < gamma < 3.0 * np.median(stat)
    # moving, the trailer's vibration is far above it
    moving = stationary_stat(sim.samples[(t > 32.0) & (t < 40.0)], cfg, RATE)[50:]
    assert np.quantile(moving, 0.01) > 3.0 * gamma
    # the standstill measured as described: the thresholds hardly move
    scale = rest_scale(rest, cfg, RATE)
    assert np.all(scale < 1.1) and threshold(cfg, RATE, scale) < 1.05 * gamma


def test_a_standstill_noisier_than_described_raises_the_thresholds():
    cfg = NavConfig()
    sa, sg = cfg.imu.sample_sigma(RATE)
    rng = np.random.default_rng(4)
    n = 2000
    x = np.column_stack(
        [np.arange(n) / RATE, rng.normal(0.0, 1.0, (n, 6)) * np.array([sa] * 3 + [sg] * 3)]
    )
    x[:, 4:7] *= [2.0, 2.0, 5.0]  # gyros 4 and 25 times their variance (white: the
    # described ones are filtered, so the accelerometers' white noise reads above 1 too)
    x[:, 1:4] *= 0.5
    scale = rest_scale(x, cfg, RATE)
    assert np.allclose(scale[:3], REST_SCALE[0])  # quieter than described: the description
    white = rest_scale(x[:, [0, 1, 2, 3, 4, 4, 4]] / [1, 1, 1, 1, 2, 2, 2], cfg, RATE)[3]
    assert scale[3:5] == pytest.approx([4.0 * white] * 2, rel=0.1)
    assert scale[5] == REST_SCALE[1]  # beyond what a standstill's noise can be: clamped
    assert threshold(cfg, RATE, scale) > 2.0 * threshold(cfg, RATE)
    assert rest_scale(x[:40], cfg, RATE) is None  # under two windows: no measure


def test_a_set_threshold_is_the_threshold_of_both_tests():
    cfg = NavConfig(detector_threshold=30.0)
    assert threshold(cfg, RATE, np.full(6, 5.0)) == 30.0
    assert low_threshold(cfg, RATE) == pytest.approx(12.0)
    assert turn_ratio(cfg, 30.0) == 1.0
    # derived, the turn test (a chi-square of 3 at rest) at its own quantile
    derived = NavConfig()
    gamma = threshold(derived, RATE)
    from ins.stationarity import _chi2_3_sf

    assert _chi2_3_sf(turn_ratio(derived, gamma) * gamma) == pytest.approx(FALSE_MOTION, rel=1e-6)
    assert _chi2_3_sf(7.814727903) == pytest.approx(0.05, rel=1e-6)  # the tables' figure

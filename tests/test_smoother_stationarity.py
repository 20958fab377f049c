"""The stationarity detector: stops found in the data, marks refined and flagged."""

import numpy as np
import pytest

from hal.sim import simulate
from hal.sim.sensors import imu_spec
from ins import metrics
from ins.config import NavConfig
from ins.imu import ImuSpec, SensorSpec
from ins.stationarity import auto_marks, refine_marks, stationary_stat
from ins.survey import run_survey

RATE = 500.0


def test_statistic_is_small_at_rest_and_large_moving():
    sim = simulate(interval=20.0, seed=1)
    noise = imu_spec(sim.accel, sim.gyro)
    stat = stationary_stat(sim.samples, NavConfig(imu=noise))
    moving = sim.truth.moving
    cruise = sim.truth.speed > 0.5
    assert np.median(stat[~moving][100:]) < 10
    assert np.percentile(stat[cruise], 1) > 100


def test_auto_marks_find_the_true_stops():
    sim = simulate(interval=20.0, seed=2)
    noise = imu_spec(sim.accel, sim.gyro)
    found = auto_marks(sim.samples, NavConfig(imu=noise))
    assert [k for k, _ in found] == [k for k, _ in sim.marks]
    dt = np.array([f[1] - m[1] for f, m in zip(found, sim.marks, strict=True)])
    # within 0.4 s (200 samples) of the truth, motion starts and ends gently
    assert np.all(np.abs(dt) * RATE < 200), dt


def test_refinement_undoes_a_persons_jitter_and_flags_a_false_mark():
    sim = simulate(interval=20.0, seed=3)
    noise = imu_spec(sim.accel, sim.gyro)
    rng = np.random.default_rng(0)
    jittered = [(k, t + rng.uniform(-0.3, 0.3)) for k, t in sim.marks]
    refined, notes = refine_marks(sim.samples, jittered, NavConfig(imu=noise))
    assert notes == []
    err_before = np.abs([a[1] - b[1] for a, b in zip(jittered, sim.marks, strict=True)])
    err_after = np.abs([a[1] - b[1] for a, b in zip(refined, sim.marks, strict=True)])
    assert np.mean(err_after) < np.mean(err_before)
    # a stop pressed in the middle of a cruise: nothing at rest near it
    mid = 0.5 * (sim.marks[1][1] + sim.marks[2][1]) - 12.0
    _, notes = refine_marks(
        sim.samples, [("go", sim.marks[0][1]), ("stop", mid)], NavConfig(imu=noise)
    )
    assert len(notes) == 1 and "stop mark" in notes[0]


def test_a_stop_whose_rest_settles_late_is_refined_from_the_whole_span():
    # moving, then 4.2 s between the two thresholds (still, but not yet at rest), then at
    # rest: the scan forward to the lower threshold runs past the prefix of the span the
    # statistic is first computed on, so the whole span decides
    rng = np.random.default_rng(5)
    cfg = NavConfig(detector_threshold=30.0)  # the two thresholds a set one gives
    sa, sg = cfg.imu.sample_sigma(RATE)
    sd = np.array([sa] * 3 + [sg] * 3)
    tm, n = 10.0, int(20.0 * RATE)
    t = np.arange(n) / RATE
    scale = np.where(t < tm - 0.2, 20.0, np.where(t < tm + 4.0, np.sqrt(3.5), 1.0))
    samples = np.column_stack([t, rng.normal(0.0, 1.0, (n, 6)) * sd * scale[:, None]])
    ((kind, new),) = refine_marks(samples, [("stop", tm)], cfg)[0]
    assert kind == "stop" and tm + 3.9 < new < tm + 4.1, new
    stat = stationary_stat(samples, cfg)
    settled = stat[int((tm + 4.1) * RATE) : int((tm + 6.0) * RATE)]
    between = stat[int((tm + 0.1) * RATE) : int((tm + 3.9) * RATE)]
    low = 0.4 * cfg.detector_threshold
    assert (settled < low).mean() > 0.99 and (between >= low).all()
    assert (between < cfg.detector_threshold).mean() > 0.99


def test_survey_with_auto_marks_matches_button_marks():
    sim = simulate(interval=20.0, seed=4)
    cfg = NavConfig(strategy="smoother", imu=imu_spec(sim.accel, sim.gyro))
    r = run_survey(sim.samples, "auto", cfg, sim.earth)
    k = len(sim.samples) - 1
    r_button = run_survey(sim.samples, sim.marks, cfg, sim.earth)
    e_auto = metrics.eps_h(r.corrected[k], sim.truth.r[k])
    e_button = metrics.eps_h(r_button.corrected[k], sim.truth.r[k])
    assert e_auto < 1.3 * e_button + 0.05


def test_the_window_statistic_is_its_formula_and_a_bad_sample_spoils_only_its_windows():
    rng = np.random.default_rng(4)
    x = rng.normal(0.0, 1e-3, (300, 6)) + [0.1, -0.2, -9.8, 1e-3, 0.0, 2e-3]
    x[120:160] += rng.normal(0.0, 0.3, (40, 6))  # a bump of vibration
    x[200, 4] = np.nan
    samples = np.column_stack([np.arange(300) / RATE, x])
    win, sa, sg = 25, 1e-3, 1e-3
    noise = ImuSpec(
        accel=SensorSpec(noise_density=sa / np.sqrt(np.pi * 50.0), bandwidth=50.0),
        gyro=SensorSpec(noise_density=sg / np.sqrt(np.pi * 20.0), bandwidth=20.0),
    )
    assert np.allclose(noise.sample_sigma(RATE), (sa, sg))
    st = stationary_stat(samples, NavConfig(imu=noise, detector_window=win / RATE))
    # the formula, in numpy: per channel the squared deviations from the window mean,
    # over the noise variance, summed and divided by win - 1
    ref = np.full(300, np.inf)
    for i in range(win - 1, 300):
        w = x[i - win + 1 : i + 1]
        dev = ((w - w.mean(axis=0)) ** 2).sum(axis=0)
        ref[i] = (dev[:3].sum() / sa**2 + dev[3:].sum() / sg**2) / (win - 1)
    spoiled = (np.arange(300) >= 200) & (np.arange(300) < 200 + win)
    assert np.isinf(st[: win - 1]).all() and np.isinf(st[spoiled]).all()
    ok = np.isfinite(ref)
    assert ok.sum() == 300 - (win - 1) - win and np.isfinite(st[ok]).all()
    np.testing.assert_allclose(st[ok], ref[ok], rtol=1e-9)
    assert st[ok].min() < 10 < st[140]  # at rest about 6, in the bump far above


@pytest.mark.parametrize("n", [4, 5, 11, 1000, 1001, 1500])
def test_sample_period_is_numpy_median_of_the_first_steps(n):
    from ins.stationarity import sample_period

    rng = np.random.default_rng(n)
    t = np.cumsum(rng.uniform(0.001, 0.003, n))
    t[n // 3] = np.nan  # a sample without a time does not count
    d = np.diff(t[:1000][np.isfinite(t[:1000])])
    assert sample_period(t) == float(np.median(d[d > 0]))  # bit for bit, odd and even
    assert sample_period(np.zeros(5)) == 0.002  # no step: the default

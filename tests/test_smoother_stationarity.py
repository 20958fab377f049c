"""The stationarity detector: stops found in the data, marks refined and flagged."""

import numpy as np

from hal.sim import simulate
from ins import metrics
from ins.imunoise import ImuNoise
from ins.navigator import NavConfig
from ins.stationarity import auto_marks, refine_marks, stationary_stat
from ins.survey import run_survey

RATE = 500.0


def test_statistic_is_small_at_rest_and_large_moving():
    sim = simulate(interval=20.0, seed=1)
    noise = ImuNoise.from_models(sim.accel, sim.gyro)
    stat = stationary_stat(sim.samples, noise)
    moving = sim.truth.moving
    cruise = sim.truth.speed > 0.5
    assert np.median(stat[~moving][100:]) < 10
    assert np.percentile(stat[cruise], 1) > 100


def test_auto_marks_find_the_true_stops():
    sim = simulate(interval=20.0, seed=2)
    noise = ImuNoise.from_models(sim.accel, sim.gyro)
    found = auto_marks(sim.samples, noise)
    assert [k for k, _ in found] == [k for k, _ in sim.marks]
    dt = np.array([f[1] - m[1] for f, m in zip(found, sim.marks, strict=True)])
    # within 0.4 s (200 samples) of the truth, motion starts and ends gently
    assert np.all(np.abs(dt) * RATE < 200), dt


def test_refinement_undoes_a_persons_jitter_and_flags_a_false_mark():
    sim = simulate(interval=20.0, seed=3)
    noise = ImuNoise.from_models(sim.accel, sim.gyro)
    rng = np.random.default_rng(0)
    jittered = [(k, t + rng.uniform(-0.3, 0.3)) for k, t in sim.marks]
    refined, notes = refine_marks(sim.samples, jittered, noise)
    assert notes == []
    err_before = np.abs([a[1] - b[1] for a, b in zip(jittered, sim.marks, strict=True)])
    err_after = np.abs([a[1] - b[1] for a, b in zip(refined, sim.marks, strict=True)])
    assert np.mean(err_after) < np.mean(err_before)
    # a stop pressed in the middle of a cruise: nothing at rest near it
    mid = 0.5 * (sim.marks[1][1] + sim.marks[2][1]) - 12.0
    _, notes = refine_marks(sim.samples, [("go", sim.marks[0][1]), ("stop", mid)], noise)
    assert len(notes) == 1 and "stop mark" in notes[0]


def test_survey_with_auto_marks_matches_button_marks():
    sim = simulate(interval=20.0, seed=4)
    cfg = NavConfig(strategy="smoother", noise=ImuNoise.from_models(sim.accel, sim.gyro))
    r = run_survey(sim.samples, "auto", cfg, sim.earth)
    k = len(sim.samples) - 1
    r_button = run_survey(sim.samples, sim.marks, cfg, sim.earth)
    e_auto = metrics.eps_h(r.corrected[k], sim.truth.r[k])
    e_button = metrics.eps_h(r_button.corrected[k], sim.truth.r[k])
    assert e_auto < 1.3 * e_button + 0.05


def test_the_numpy_window_statistic_is_the_kernels_and_a_bad_sample_spoils_only_its_windows():
    from ins.eskf import DET_MAX, window_stat, window_stats

    rng = np.random.default_rng(4)
    x = rng.normal(0.0, 1e-3, (300, 6)) + [0.1, -0.2, -9.8, 1e-3, 0.0, 2e-3]
    x[120:160] += rng.normal(0.0, 0.3, (40, 6))  # a bump of vibration
    x[200, 4] = np.nan
    win, sa, sg = 25, 1e-3, 1e-3
    st = window_stats(x, win, sa, sg)
    ref = np.empty(len(st))
    for i in range(len(st)):
        buf = np.zeros((DET_MAX, 6))
        buf[:win] = x[i : i + win]
        ref[i] = window_stat(buf, win, win, sa, sg)
    spoiled = (np.arange(len(st)) + win > 200) & (np.arange(len(st)) <= 200)
    assert np.isinf(st[spoiled]).all() and np.isfinite(st[~spoiled]).all()
    np.testing.assert_allclose(st[~spoiled], ref[~spoiled], rtol=1e-6)
    assert st[~spoiled].min() < 10 < st[120]  # at rest about 6, in the bump far above

"""The streaming stationarity detector (ins.detector.Detector): the exact statistics'
answers, bit for bit, whatever the batch split and however close to the threshold."""

import numpy as np
import pytest

from ins.config import NavConfig
from ins.detector import DET_MAX, Detector, window_stat, window_turn
from ins.stationarity import still_samples, threshold, turn_ratio

SA, SG = 1e-3, 1e-4  # per-sample noise, m/s^2 and rad/s


def stream(rng, n=3000, bumps=True):
    """A standstill with bumps of vibration and spikes, a slow turn and bad samples."""
    t = np.arange(n) / 500.0
    f = rng.normal(0.0, SA, (n, 3)) + [0.1, -0.2, 9.8]
    w = rng.normal(0.0, SG, (n, 3)) + [2e-4, -1e-4, 5e-5]
    for a in (n // 10, 2 * n // 3, 11 * n // 15) if bumps else ():
        f[a : a + 150] += rng.normal(0.0, 0.05, (150, 3))  # bumps of vibration
    if bumps:
        f[[n // 30, 3 * n // 10, 19 * n // 30], [0, 2, 1]] += [1e3, -50.0, 0.01]  # spikes
    a, b = 2 * n // 5, 8 * n // 15
    w[a:b, 2] += np.sin(np.linspace(0.0, np.pi, b - a)) * 2e-3  # a slow turn
    x = np.column_stack([t, f, w])
    x[5 * n // 6, 4] = np.nan
    x[9 * n // 10, 2] = np.inf
    return x


def exact(x, win, gamma, ref=None, var_m=None):
    """The answer of ``window_stat`` (and ``window_turn``) per sample, each window's
    statistic computed afresh."""
    ring = np.zeros((DET_MAX, 6))
    out = np.zeros(len(x), bool)
    for i in range(len(x)):
        ring[i % DET_MAX] = x[i, 1:7]
        if i + 1 >= win:
            s = window_stat(ring, i + 1, win, SA, SG) < gamma
            if s and var_m is not None:
                s = window_turn(ring, i + 1, win, ref, var_m) < gamma
            out[i] = s
    return out


def in_batches(det, x, ref, rng, sizes=(1, 2, 7, 50, 333, 4000)):
    out = np.zeros(len(x), np.uint8)
    i = 0
    while i < len(x):
        n = int(rng.choice(sizes))
        det.test(x[i : i + n], ref, out[i : i + n])
        i += n
    return out.view(bool)


@pytest.mark.parametrize("win", [2, 25, 60, DET_MAX])
def test_the_stream_gives_the_exact_answers_whatever_the_split(win):
    rng = np.random.default_rng(win)
    x = stream(rng, 3000, bumps=win < DET_MAX)  # a window of 1024 would hold a bump
    ref = np.array([2e-4, -1e-4, 5e-5])
    var_m = np.full(3, SG**2 / win)
    want = exact(x, win, 30.0, ref, var_m)
    assert 0.05 < want.mean() < 0.95  # still and not, both plenty
    for _ in range(3):
        got = in_batches(Detector(win, SA, SG, 30.0, var_m), x, ref, rng)
        assert np.array_equal(got, want)
    # without the turn test: the variance only, and the slow turn passes for still
    plain = exact(x, win, 30.0)
    assert np.array_equal(in_batches(Detector(win, SA, SG, 30.0), x, ref, rng), plain)
    if win == 25:
        assert plain[1300:1500].all() and not want[1300:1500].any()


def test_a_threshold_on_a_statistic_is_answered_exactly():
    # the threshold set to a window's own statistic, and one float either side: the
    # shortcut cannot tell, the exact function decides
    rng = np.random.default_rng(3)
    x = stream(rng, 800)
    win, ref, var_m = 25, np.array([2e-4, -1e-4, 5e-5]), np.full(3, SG**2 / 25)
    ring = np.zeros((DET_MAX, 6))
    stat, turn = np.full(len(x), np.inf), np.full(len(x), np.inf)
    for i in range(len(x)):
        ring[i % DET_MAX] = x[i, 1:7]
        if i + 1 >= win:
            stat[i] = window_stat(ring, i + 1, win, SA, SG)
            turn[i] = window_turn(ring, i + 1, win, ref, var_m)
    for values in (stat, turn):
        for k in rng.choice(np.nonzero(np.isfinite(values))[0], 5):
            for g in (np.nextafter(values[k], -np.inf), values[k], np.nextafter(values[k], np.inf)):
                if not 0 < g < np.inf:
                    continue
                want = (stat < g) & (turn < g)
                got = in_batches(Detector(win, SA, SG, float(g), var_m), x, ref, rng)
                assert np.array_equal(got, want)


def test_the_turn_statistic_is_its_formula():
    rng = np.random.default_rng(5)
    x = stream(rng, 600)
    win, ref, var_m = 25, np.array([2e-4, -1e-4, 5e-5]), np.array([1e-9, 2e-9, 4e-9])
    ring = np.zeros((DET_MAX, 6))
    for i in range(400):
        ring[i % DET_MAX] = x[i, 1:7]
    mean = x[400 - win : 400, 4:7].mean(axis=0)
    assert window_turn(ring, 400, win, ref, var_m) == pytest.approx(
        (((mean - ref) ** 2) / var_m).sum(), rel=1e-9
    )


def test_history_is_the_windows_of_the_samples_to_come():
    # samples pushed untested (where accepted) are the next windows' history, as if
    # the accepted ones had been tested
    rng = np.random.default_rng(9)
    x = stream(rng, 1500)
    ok = rng.random(1500) > 0.1
    ref, var_m = np.array([2e-4, -1e-4, 5e-5]), np.full(3, SG**2 / 25)
    want = exact(x[ok], 25, 30.0, ref, var_m)
    det = Detector(25, SA, SG, 30.0, var_m)
    k = int(ok[:700].sum())
    assert det.history(x[:700], ok[:700].view(np.uint8)) == k == det.count
    got = np.zeros(1500 - 700, np.uint8)
    det.test(x[700:][ok[700:]], ref, got)
    assert np.array_equal(got[: int(ok[700:].sum())].view(bool), want[k:])
    det.reset()
    assert det.count == 0
    one = np.zeros(1, np.uint8)
    for i in range(24):
        det.test(x[i : i + 1], ref, one)
        assert one[0] == 0  # no full window yet


def test_still_samples_is_the_stream_over_the_whole_array():
    rng = np.random.default_rng(2)
    x = stream(rng, 2000)
    cfg = NavConfig(detector_window=0.05)
    ref, bias_var = np.array([2e-4, -1e-4, 5e-5]), np.full(3, 1e-12)
    still = still_samples(x, cfg, 500.0, ref, bias_var)
    win = cfg.samples("detector_window", 500.0)
    sa, sg = cfg.imu.sample_sigma(500.0)
    gamma = threshold(cfg, 500.0)
    var_m = (np.square(cfg.imu.densities()[1]) / (win / 500.0) + bias_var) * turn_ratio(cfg, gamma)
    det = Detector(win, sa, sg, gamma, var_m)
    assert np.array_equal(in_batches(det, x, ref, rng), still)
    with pytest.raises(ValueError, match="needs bias_var"):
        still_samples(x, cfg, 500.0, ref)


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="window"):
        Detector(1, SA, SG, 30.0)
    with pytest.raises(ValueError, match="window"):
        Detector(DET_MAX + 1, SA, SG, 30.0)
    with pytest.raises(ValueError, match="var_m"):
        Detector(25, SA, SG, 30.0, [1e-9, 1e-9])
    with pytest.raises(ValueError, match="var_m"):
        Detector(25, SA, SG, 30.0, [1e-9, 0.0, 1e-9])
    with pytest.raises(ValueError, match="positive and finite"):
        Detector(25, 0.0, SG, 30.0)
    det = Detector(25, SA, SG, 30.0)
    with pytest.raises(ValueError, match="expected"):
        det.test(np.zeros((3, 7)), np.zeros(3), np.zeros(2, np.uint8))
    with pytest.raises(ValueError, match="expected"):
        det.history(np.zeros((3, 6)), np.ones(3, np.uint8))

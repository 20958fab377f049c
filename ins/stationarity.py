"""Stops found in the data: a stationarity detector and what it is used for.

The statistic (of the GLRT/SHOE family, with the unknown mean estimated): over a
trailing window of W raw samples, the sample variance of each accelerometer axis
over the sensor's in-band noise variance sa^2, plus each gyro axis over sg^2, summed
(``ins.detector.window_stat``). At rest it is about 6 whatever the biases and the tilt;
moving, a trailer on asphalt vibrates (tenths of m/s^2, degrees per second) and it
is hundreds to thousands. Note that an IMU cannot tell a stop from a perfectly
smooth cruise: the detector relies on the road's vibration, as the trailer does.

- ``stationary_stat``: the statistic per sample (trailing window, as live);
- ``refine_marks``: move each button mark to where motion really began (go) or
  ended (stop), within ``max_shift`` s; flag a mark the data contradicts;
- ``auto_marks``: marks from the data alone (``--marks auto``), of a whole array or
  (``auto_marks_stream``) of a survey in chunks.

The threshold is in units of the sensors' noise (``ins.imu.ImuSpec.sample_sigma``):
unless ``detector_threshold`` is set, the statistic's quantile at rest (``threshold``),
from the description (each axis's noise, its output filter, the window), and where a
standstill was measured (the alignment's), with each channel's variance there over the
described one (``rest_scale``). Onsets are located by backtracking to where the
statistic last was below a lower threshold (hysteresis), since motion from rest starts
gently.
"""

from __future__ import annotations

import math
from functools import lru_cache
from statistics import NormalDist

import numpy as np

from .config import DEFAULT_RATE_HZ, NavConfig
from .detector import Detector, stationary_series
from .marks import Mark
from .state import ST


def sample_period(t: np.ndarray) -> float:
    """The samples' period (s): the median step of the first thousand finite times
    (``DEFAULT_RATE_HZ``'s without two of them)."""
    t = t[: min(len(t), 1000)]
    d = np.diff(t[np.isfinite(t)])
    d = np.sort(d[d > 0])
    if not d.size:
        return 1.0 / DEFAULT_RATE_HZ
    # the median as np.median gives it (the middle, or the mean of the two middle
    # ones), without its NaN check, which imports numpy.ma (11 ms of every replay)
    k = d.size // 2
    return float(d[k]) if d.size % 2 else float((d[k - 1] + d[k]) / 2.0)


def stationary_stat(
    samples: np.ndarray, config: NavConfig, rate_hz: float | None = None
) -> np.ndarray:
    """Detector statistic per sample (n,), over a trailing window of
    ``config.detector_window`` s at ``rate_hz`` (default: the samples' own rate; inf
    until the window is full; NaN samples make their windows inf), in units of the
    noise of ``config.imu``."""
    samples = np.ascontiguousarray(samples, dtype=np.float64)
    rate = rate_hz or 1.0 / sample_period(samples[:, ST])
    sa, sg = config.imu.sample_sigma(rate)
    out = np.empty(samples.shape[0])
    stationary_series(samples, config.samples("detector_window", rate), sa, sg, out)
    out[~np.isfinite(out)] = np.inf
    return out


#: the chance that one window of samples at rest reads as motion: the threshold is the
#: rest statistic's quantile at 1 - this (at 500 Hz a false motion about once in half an
#: hour of rest, counting every window though they overlap)
FALSE_MOTION = 1e-6
#: the measured rest's variance over the described, per channel, is taken within this:
#: a sensor quieter than its description keeps the description's threshold, and a
#: standstill noisier than ten times it is no measure of the noise (it moved)
REST_SCALE = (1.0, 10.0)


@lru_cache(maxsize=64)
def _window_eigen(n: int, rho: float) -> np.ndarray:
    """The eigenvalues of ``_window_moments``' A S A: the sum of squared deviations of
    the window is sum_i e_i X_i^2, X_i independent standard normal."""
    k = np.arange(n)
    cov = rho ** np.abs(k[:, None] - k[None, :]) if rho > 0.0 else np.eye(n)
    a = np.eye(n) - 1.0 / n
    return np.clip(np.linalg.eigvalsh(a @ cov @ a), 0.0, None)


@lru_cache(maxsize=64)
def _window_moments(n: int, rho: float) -> tuple[float, float]:
    """(mean, variance) of a window's sum of squared deviations from its mean, sum_k
    (x_k - mean x)^2, for ``n`` samples of unit-variance Gaussian noise with the
    correlation ``rho`` ^ |i - j| (a first-order output filter, sampled): tr(A S) and
    2 tr((A S)^2), A the centring matrix."""
    k = np.arange(n)
    cov = rho ** np.abs(k[:, None] - k[None, :]) if rho > 0.0 else np.eye(n)
    m = cov - cov.mean(axis=0, keepdims=True)  # A S
    return float(np.trace(m)), float(2.0 * np.einsum("ij,ji->", m, m))


def _channels(imu, rate_hz: float):
    """Per channel (ax, ay, az, gx, gy, gz): its variance at rest over the detector's
    scale (``ImuSpec.sample_sigma``, the triad's largest axis): the in-band noise and
    the quantisation's step^2 / 12; and its samples' correlation (the output filter's,
    exp(-2 pi f_c / rate))."""
    ratio, rho = np.empty(6), np.empty(6)
    scales = imu.sample_sigma(rate_hz)
    for i, (s, dens) in enumerate(zip((imu.accel, imu.gyro), imu.densities(), strict=True)):
        var = np.square(dens) * (math.pi * s.bandwidth if s.bandwidth else rate_hz)
        if s.resolution:
            var = var + np.square(np.asarray(s.resolution, float)) / 12.0
        ratio[3 * i : 3 * i + 3] = var / scales[i] ** 2
        rho[3 * i : 3 * i + 3] = (
            math.exp(-2.0 * math.pi * s.bandwidth / rate_hz) if s.bandwidth else 0.0
        )
    return ratio, rho


#: the quantile at rest of the lower threshold (the hysteresis of a derived threshold):
#: above most of the rest, so that an onset backtracks to the rest's last samples
LOW_QUANTILE = 0.9


def threshold(config: NavConfig, rate_hz: float, scale=None) -> float:
    """The detector's threshold at ``rate_hz``: ``config.detector_threshold`` if set;
    else the statistic's (1 - FALSE_MOTION) quantile at rest (``rest_quantile``)."""
    if config.detector_threshold is not None:
        return float(config.detector_threshold)
    return rest_quantile(config, rate_hz, 1.0 - FALSE_MOTION, scale)


def _chi2_3_sf(x: float) -> float:
    """The chance that a chi-square of 3 degrees of freedom exceeds ``x``."""
    return math.erfc(math.sqrt(x / 2.0)) + math.sqrt(2.0 * x / math.pi) * math.exp(-x / 2.0)


def turn_ratio(config: NavConfig, gamma: float) -> float:
    """The turn test's threshold (``ins.detector.window_turn``, a chi-square of 3 degrees
    of freedom at rest) over the variance test's ``gamma``, the factor its variance at
    rest is multiplied by so that the one threshold serves both: with a threshold set,
    1 (both tests at it); derived, the turn statistic's (1 - FALSE_MOTION) quantile
    over ``gamma``."""
    if config.detector_threshold is not None:
        return 1.0
    lo, hi = 0.0, 200.0
    for _ in range(60):  # bisection: the survival function falls monotonically
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _chi2_3_sf(mid) > FALSE_MOTION else (lo, mid)
    return 0.5 * (lo + hi) / gamma


def low_threshold(config: NavConfig, rate_hz: float, low_ratio: float = 0.4, scale=None) -> float:
    """The lower threshold of the refinement's hysteresis: ``low_ratio`` of a threshold
    set; of a derived one, the statistic's LOW_QUANTILE at rest (``low_ratio`` of it
    would be under the rest's own values)."""
    if config.detector_threshold is not None:
        return low_ratio * float(config.detector_threshold)
    return rest_quantile(config, rate_hz, LOW_QUANTILE, scale)


def rest_quantile(config: NavConfig, rate_hz: float, p: float, scale=None) -> float:
    """The detector statistic's ``p`` quantile at rest, for the window's samples and the
    six channels of ``config.imu`` (each its own noise, over the detector's scale, and
    its output filter's correlation), each channel's variance times ``scale`` (6,: the
    rest measured over the description, ``rest_scale``; none: 1)."""
    n = config.samples("detector_window", rate_hz)
    ratio, rho = _channels(config.imu, rate_hz)
    if scale is not None:
        ratio = ratio * np.asarray(scale, float)
    return _quantile(
        n, tuple(float(r) for r in ratio), tuple(round(float(c), 12) for c in rho), float(p)
    )


@lru_cache(maxsize=256)
def _quantile(n: int, ratio: tuple, rho: tuple, p: float) -> float:
    """``rest_quantile``: the statistic at rest is a weighted sum of chi-squares of one
    degree of freedom, sum_i l_i X_i^2, the l_i each channel's ratio / (n - 1) times the
    eigenvalues of its window's centred correlation matrix; its quantile by the
    saddlepoint approximation of the tail (Lugannani and Rice), exact to a few per
    cent far into the tail where a scaled chi-square of its first two moments falls
    short."""
    lam = np.concatenate(
        [r / (n - 1) * _window_eigen(n, c) for r, c in zip(ratio, rho, strict=True)]
    )
    lam = lam[lam > 1e-12 * lam.max()]
    mean = float(lam.sum())
    if abs(p - 0.5) < 1e-9:
        p += 1e-6  # the approximation's removable singularity at the saddle point 0
    norm = NormalDist()

    def tail(s: float) -> tuple[float, float]:  # (x, P(X > x)) at the saddle point s
        d = 1.0 - 2.0 * lam * s
        x = float(np.sum(lam / d))
        k = -0.5 * float(np.sum(np.log(d)))
        k2 = 2.0 * float(np.sum(np.square(lam / d)))
        w = math.copysign(math.sqrt(max(2.0 * (s * x - k), 0.0)), s)
        u = s * math.sqrt(k2)
        if abs(w) < 1e-8 or abs(u) < 1e-8:
            return x, 0.5
        return x, 1.0 - norm.cdf(w) + norm.pdf(w) * (1.0 / u - 1.0 / w)

    hi = 0.5 / float(lam.max())  # the cumulant generating function's pole
    lo = -50.0 / mean
    for _ in range(200):  # the tail falls as the saddle point rises
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if tail(mid)[1] > 1.0 - p else (lo, mid)
        if hi - lo < 1e-12 * (abs(lo) + abs(hi)):
            break
    return tail(0.5 * (lo + hi))[0]


def rest_scale(rest: np.ndarray, config: NavConfig, rate_hz: float) -> np.ndarray | None:
    """Per channel (6,), the detector windows' variance over ``rest`` (m, 7: samples of
    a standstill, the alignment's) over what the description expects of them, within
    REST_SCALE; None when the standstill is shorter than two windows (or holds a
    non-finite value)."""
    n = config.samples("detector_window", rate_hz)
    x = np.asarray(rest, float)[:, ST + 1 : ST + 7]
    if x.shape[0] < 2 * n or not np.isfinite(x).all():
        return None
    x = x - x.mean(axis=0)  # the sums below without the offsets' cancellation
    c1 = np.concatenate([np.zeros((1, 6)), np.cumsum(x, axis=0)])
    c2 = np.concatenate([np.zeros((1, 6)), np.cumsum(x * x, axis=0)])
    s1, s2 = c1[n:] - c1[:-n], c2[n:] - c2[:-n]
    measured = ((s2 - s1 * s1 / n) / (n - 1)).mean(axis=0)  # each window's variance
    ratio, rho = _channels(config.imu, rate_hz)
    sa, sg = config.imu.sample_sigma(rate_hz)
    unit = np.repeat([sa * sa, sg * sg], 3) * ratio  # each channel's variance
    expected = unit * np.array([_window_moments(n, round(float(c), 12))[0] for c in rho]) / (n - 1)
    return np.clip(measured / expected, *REST_SCALE)


def still_samples(
    samples: np.ndarray, config: NavConfig, rate_hz: float, rest_rate=None, bias_var=None
) -> np.ndarray:
    """Per sample (n,) of ``samples`` (n, 7), whether the trailing detector window
    ending there is still: the window's variance statistic under the threshold and,
    with ``config.detector_turns`` and ``rest_rate`` (3,: what the gyros read at rest,
    their bias plus the Earth rate in body axes, rad/s), its mean rate within the
    threshold of it, ``bias_var`` (3,) being the variance of that bias, (rad/s)^2
    (the kernel's ``window_turn``). The first window - 1 samples have no full window:
    False. The whole-array face of ``detector``'s streaming detector."""
    samples = np.ascontiguousarray(samples, dtype=np.float64)
    turns = rest_rate is not None and config.detector_turns
    if turns and bias_var is None:
        raise ValueError("still_samples: the turn test needs bias_var with rest_rate")
    det = detector(config, rate_hz, bias_var if turns else None)
    out = np.zeros(samples.shape[0], np.uint8)
    ref = np.asarray(rest_rate if turns else np.zeros(3), dtype=np.float64)
    det.test(samples, ref, out)
    return out.view(np.bool_)


def detector(config: NavConfig, rate_hz: float, bias_var=None, scale=None) -> Detector:
    """The streaming stationarity detector (``ins.detector.Detector``) of ``config`` at
    ``rate_hz``, its thresholds those of the description and the rest measured
    (``scale``, ``rest_scale``; none: the description's); with ``bias_var`` (3,: the
    variance of the gyro bias estimate, (rad/s)^2) it tests the window's mean rate
    too, against a reference given per batch, its variance at rest the white noise
    averaged over the window (times the gyros' measured scale) plus that, times
    ``turn_ratio``."""
    win = config.samples("detector_window", rate_hz)
    sa, sg = config.imu.sample_sigma(rate_hz)
    var_m = None
    gamma = threshold(config, rate_hz, scale)
    if bias_var is not None:
        dens2 = np.square(config.imu.densities()[1])
        if scale is not None:
            dens2 = dens2 * np.asarray(scale, float)[3:]
        var_m = (dens2 / (win / rate_hz) + np.asarray(bias_var, float)) * turn_ratio(config, gamma)
    return Detector(win, sa, sg, gamma, var_m)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index runs where mask is True."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.nonzero(d == 1)[0], np.nonzero(d == -1)[0], strict=True))


def _onset(high, k):
    """Backtrack from a detection at k to the last sample whose statistic was below the
    lower threshold (``high``: at or above it)."""
    j = k
    while j > 0 and high[j - 1]:
        j -= 1
    return max(j - 1, 0)


def _rest_start(high, k, win):
    """First sample of rest for a quiet run found at k (the window's lag removed)."""
    j = k
    while j + 1 < len(high) and high[j]:
        j += 1
    return max(j - win + 1, 0)


#: s a refinement reads past its mark's ``max_shift + min_rest``: room for the scan
#: forward from a rest found to where its statistic falls under the lower threshold
#: (a real rest is there within a window or two)
REFINE_AFTER = 5.0


def refine_span(config: NavConfig, dt: float, max_shift=1.0, min_rest=0.5) -> tuple[float, float]:
    """(before, after) s of samples around a mark that its refinement reads, at sample
    period ``dt`` s. Before: ``max_shift`` and the detector's history (a go backtracked
    further is clamped to ``max_shift`` whatever the samples before); after: ``max_shift
    + min_rest`` and ``REFINE_AFTER``."""
    hist = (config.samples("detector_window", 1.0 / dt) + 2) * dt
    return max_shift + hist, max_shift + min_rest + REFINE_AFTER


def refine_marks(
    samples, marks, config: NavConfig, max_shift=1.0, min_rest=0.5, low_ratio=0.4, scale=None
):
    """Marks moved to the data, and notes on the marks the data contradicts.

    A go moves to the sample where motion began (the detector's first persistent
    detection within ``max_shift`` s of the mark, backtracked to where the statistic
    was last below the lower threshold); a stop to the first sample of a rest
    of at least ``min_rest`` s within ``max_shift`` s (the lower threshold:
    ``low_threshold``). Only earlier for a go and later
    for a stop: a press the data shows inside the motion. A mark with nothing of the
    kind near it is kept as it is and noted; one whose refinement would reach its
    neighbour (the previous one as refined, the next as pressed) too.

    Each mark reads only the samples of ``refine_span`` around it (``refine_mark``),
    so that a survey streamed in chunks refines its marks as the whole does.
    """
    t = samples[:, ST]
    dt = sample_period(t)
    before, after = refine_span(config, dt, max_shift, min_rest)
    out, notes = [], []
    for i, (kind, tm) in enumerate(marks):
        a, b = np.searchsorted(t, [tm - before, tm + after])
        lo = out[i - 1][1] if i > 0 else -np.inf
        hi = float(marks[i + 1][1]) if i + 1 < len(marks) else np.inf
        new, note = refine_mark(
            samples[a:b], kind, tm, config, dt, lo, hi, max_shift, min_rest, low_ratio, scale
        )
        out.append((kind, new))
        notes += note
    return out, notes


def refine_mark(
    samples,
    kind,
    tm,
    config: NavConfig,
    dt: float,
    lo=-np.inf,
    hi=np.inf,
    max_shift=1.0,
    min_rest=0.5,
    low_ratio=0.4,
    scale=None,
) -> tuple[float, list[str]]:
    """One mark of ``refine_marks``: its refined time and the notes on it, from the
    ``samples`` of its ``refine_span`` at period ``dt`` s, between its neighbours ``lo``
    (the previous mark as refined) and ``hi`` (the next as pressed); the thresholds'
    ``scale``: the rest measured (``rest_scale``), if it was."""
    samples = np.ascontiguousarray(samples, dtype=np.float64)
    t = samples[:, ST]
    gamma = threshold(config, 1.0 / dt, scale)
    low = low_threshold(config, 1.0 / dt, low_ratio, scale)
    win = config.samples("detector_window", 1.0 / dt)
    n_rest = max(1, int(round(min_rest / dt)))
    a = int(np.searchsorted(t, tm - max_shift))
    b = int(np.searchsorted(t, tm + max_shift))
    # a sample's statistic is its trailing window's, so a prefix of the span gives the
    # same values: computed as far as the tests below read (a third of the span), the
    # whole of it only for a stop whose scan forward to the lower threshold runs past
    m = min(len(t), b + n_rest + 2 * win)
    stat = stationary_stat(samples[:m], config, 1.0 / dt)
    still = stat < gamma
    new, notes = None, []
    if kind == Mark.GO:
        mv = np.nonzero(~still[a:b])[0]
        for c in mv:
            k = a + c
            if np.mean(~still[k : k + n_rest]) > 0.9:
                # a start of motion only after rest the detector saw: in a stay it never
                # saw still (a foot's stance, a vibrating engine), motion is everywhere
                # and says nothing of when the platform left
                if still[max(k - n_rest, 0) : k].sum() >= n_rest // 2:
                    new = t[_onset(stat >= low, k)]
                break
        if new is not None and new < tm - max_shift:
            new = tm - max_shift
    else:
        cs = np.concatenate([[0], np.cumsum(still[a : b + n_rest])])
        ok = np.nonzero(cs[n_rest:] - cs[:-n_rest] == n_rest)[0]
        ok = ok[ok < b - a]
        if ok.size:
            k = a + int(ok[0])
            high = stat >= low
            if m < len(t) and high[k:].all():  # the scan would go on past the prefix
                high = stationary_stat(samples, config, 1.0 / dt) >= low
            new = t[max(_rest_start(high, k, win), a)]
    if new is not None and (new > tm if kind == Mark.GO else new < tm):
        # only toward more of the motion in its segment: a go earlier, a stop later.
        # A segment with some rest at its ends is what the ZUPT assumes anyway; one
        # cut while the platform moves is not (a detector that misses a slow cart's
        # gentle start and end put the marks 0.7 s inside the motion on a hand cart)
        new = tm
    if new is None:
        notes.append(
            f"{kind} mark at t={tm:.3f} s: the data shows no "
            f"{'start of motion' if kind == Mark.GO else 'rest'} within "
            f"{max_shift:g} s; kept as marked"
        )
        new = tm
    new = float(new)
    # refinement must not reorder the marks
    if not lo < new < hi and new != float(tm):
        notes.append(
            f"{kind} mark at t={tm:.3f} s: refinement would reorder the marks; kept as marked"
        )
        new = float(tm)
    return new, notes


class NoStopError(ValueError):
    """``auto_marks`` found no stop in data that moves."""


def auto_marks(samples, config: NavConfig, min_stay=1.0, min_move=0.5, low_ratio=0.4):
    """Stop/go marks from the data alone: rests of at least ``min_stay`` s
    separated by motion of at least ``min_move`` s. The first rest is the
    alignment; the survey's first go ends it. (``auto_marks_stream`` of one chunk.)"""
    return auto_marks_stream([samples], config, min_stay, min_move, low_ratio)


#: every how many samples the statistic is kept for the median a NoStopError quotes
_MEDIAN_EVERY = 16


def auto_marks_stream(chunks, config: NavConfig, min_stay=1.0, min_move=0.5, low_ratio=0.4):
    """``auto_marks`` of a survey given as successive sample chunks (n_i, 7): the
    detector runs chunk by chunk (each with the previous one's last window as its
    history, so the statistic is the whole survey's); what is kept is the times and two
    bits a sample (10 bytes), not the samples."""
    gamma = low = math.nan
    ts, stills, highs, med = [], [], [], []
    hist, dt, win, seen = None, None, 0, 0
    for c in chunks:
        c = np.ascontiguousarray(c, dtype=np.float64)
        if not c.shape[0]:
            continue
        if dt is None:
            dt = sample_period(c[:, ST])
            win = config.samples("detector_window", 1.0 / dt)
            gamma = threshold(config, 1.0 / dt)
            low = low_threshold(config, 1.0 / dt, low_ratio)
            hist = c[:0]
        x = np.concatenate([hist, c]) if hist.shape[0] else c
        stat = stationary_stat(x, config, 1.0 / dt)[hist.shape[0] :]
        ts.append(c[:, ST].copy())
        stills.append(stat < gamma)
        highs.append(stat >= low)
        med.append(stat[(-seen) % _MEDIAN_EVERY :: _MEDIAN_EVERY].astype(np.float32))
        seen += c.shape[0]
        hist = x[-(win - 1) :] if win > 1 else x[:0]
    if dt is None:
        return []
    t, still, high = np.concatenate(ts), np.concatenate(stills), np.concatenate(highs)
    del ts, stills, highs
    moving = ~still
    # drop short motion blips, then short rests
    for a, b in _runs(moving):
        if (b - a) * dt < min_move:
            moving[a:b] = False
    rests = [(a, b) for a, b in _runs(~moving) if (b - a) * dt >= min_stay or a == 0]
    marks = []
    for i, (a, b) in enumerate(rests):
        # a rest's stop is where its statistic settles, its go where it last was low:
        # for a rest that only just passed min_stay they may cross; such a rest is none,
        # and a stop is never before the go it follows
        stop = float(t[_rest_start(high, a, win)]) if i > 0 else -math.inf
        go = float(t[_onset(high, b)]) if b < len(t) else math.inf
        if i > 0 and (stop >= go or stop <= marks[-1][1]):
            continue
        if i > 0:
            marks.append((Mark.STOP, stop))
        if b < len(t):
            marks.append((Mark.GO, go))
    if marks and marks[-1][0] == Mark.GO:
        marks.pop()
    if not any(k == Mark.STOP for k, _ in marks) and moving.any():
        # a survey of zero segments would look like a survey: say what the detector saw
        runs = [(b - a) * dt for a, b in _runs(~moving)]
        stat = np.concatenate(med)
        finite = stat[np.isfinite(stat)]
        m = float(np.median(finite)) if finite.size else float("nan")
        raise NoStopError(
            f"no stop found; the detector saw {float(still.mean()) * 100:.0f} % of "
            f"{(len(t) - 1) * dt:.1f} s still, its longest rest {max(runs, default=0.0):.2f} s "
            f"(a stop needs {min_stay:g} s after {min_move:g} s of motion); its statistic's "
            f"median {m:.3g} against the threshold {gamma:.3g} (window "
            f"{win} samples): mark the stops, or set navigation.detector_threshold"
        )
    return marks

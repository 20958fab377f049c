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

The threshold is in units of the sensors' noise (``ins.imu.ImuSpec.sample_sigma``);
onsets are located by backtracking to where the statistic last was below a lower
threshold (hysteresis), since motion from rest starts gently.
"""

from __future__ import annotations

import math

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


def stationary_stat(samples: np.ndarray, config: NavConfig,
                    rate_hz: float | None = None) -> np.ndarray:  # fmt: skip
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


def still_samples(samples: np.ndarray, config: NavConfig, rate_hz: float,
                  rest_rate=None, bias_var=None) -> np.ndarray:  # fmt: skip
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


def detector(config: NavConfig, rate_hz: float, bias_var=None) -> Detector:
    """The streaming stationarity detector (``ins.detector.Detector``) of ``config`` at
    ``rate_hz``; with ``bias_var`` (3,: the variance of the gyro bias estimate,
    (rad/s)^2) it tests the window's mean rate too, against a reference given per
    batch, its variance at rest the white noise averaged over the window plus that."""
    win = config.samples("detector_window", rate_hz)
    sa, sg = config.imu.sample_sigma(rate_hz)
    var_m = None
    if bias_var is not None:
        dens2 = np.square(config.imu.densities()[1])
        var_m = dens2 / (win / rate_hz) + np.asarray(bias_var, float)
    return Detector(win, sa, sg, config.detector_threshold, var_m)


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


def refine_marks(samples, marks, config: NavConfig, max_shift=1.0, min_rest=0.5,
                 low_ratio=0.4):  # fmt: skip
    """Marks moved to the data, and notes on the marks the data contradicts.

    A go moves to the sample where motion began (the detector's first persistent
    detection within ``max_shift`` s of the mark, backtracked to where the statistic
    was last below ``low_ratio * threshold``); a stop to the first sample of a rest
    of at least ``min_rest`` s within ``max_shift`` s. Only earlier for a go and later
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
        new, note = refine_mark(samples[a:b], kind, tm, config, dt, lo, hi, max_shift,
                                min_rest, low_ratio)  # fmt: skip
        out.append((kind, new))
        notes += note
    return out, notes


def refine_mark(samples, kind, tm, config: NavConfig, dt: float, lo=-np.inf, hi=np.inf,
                max_shift=1.0, min_rest=0.5, low_ratio=0.4) -> tuple[float, list[str]]:  # fmt: skip
    """One mark of ``refine_marks``: its refined time and the notes on it, from the
    ``samples`` of its ``refine_span`` at period ``dt`` s, between its neighbours ``lo``
    (the previous mark as refined) and ``hi`` (the next as pressed)."""
    samples = np.ascontiguousarray(samples, dtype=np.float64)
    t = samples[:, ST]
    threshold = config.detector_threshold
    low = low_ratio * threshold
    win = config.samples("detector_window", 1.0 / dt)
    n_rest = max(1, int(round(min_rest / dt)))
    a = int(np.searchsorted(t, tm - max_shift))
    b = int(np.searchsorted(t, tm + max_shift))
    # a sample's statistic is its trailing window's, so a prefix of the span gives the
    # same values: computed as far as the tests below read (a third of the span), the
    # whole of it only for a stop whose scan forward to the lower threshold runs past
    m = min(len(t), b + n_rest + 2 * win)
    stat = stationary_stat(samples[:m], config, 1.0 / dt)
    still = stat < threshold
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
        notes.append(f"{kind} mark at t={tm:.3f} s: the data shows no "
                     f"{'start of motion' if kind == Mark.GO else 'rest'} within "
                     f"{max_shift:g} s; kept as marked")  # fmt: skip
        new = tm
    new = float(new)
    # refinement must not reorder the marks
    if not lo < new < hi and new != float(tm):
        notes.append(f"{kind} mark at t={tm:.3f} s: refinement would reorder the marks; "
                     "kept as marked")  # fmt: skip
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
    threshold = config.detector_threshold
    low = low_ratio * threshold
    ts, stills, highs, med = [], [], [], []
    hist, dt, win, seen = None, None, 0, 0
    for c in chunks:
        c = np.ascontiguousarray(c, dtype=np.float64)
        if not c.shape[0]:
            continue
        if dt is None:
            dt = sample_period(c[:, ST])
            win = config.samples("detector_window", 1.0 / dt)
            hist = c[:0]
        x = np.concatenate([hist, c]) if hist.shape[0] else c
        stat = stationary_stat(x, config, 1.0 / dt)[hist.shape[0] :]
        ts.append(c[:, ST].copy())
        stills.append(stat < threshold)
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
            f"median {m:.3g} against the threshold {threshold:g} (window "
            f"{win} samples): mark the stops, or set navigation.detector_threshold")
    return marks

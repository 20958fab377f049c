"""The stationarity detector (a compiled module, see ``ins.kernels``): whether the
platform stands still, from the trailing window of raw samples.

``window_stat``: the window's variance statistic, per channel the squared deviations
from the window's mean over the sensor's noise variance, summed (about 6 at rest);
``window_turn``: the window's mean rate against what the gyros read at rest (a
platform turned smoothly by hand, which the variance does not see);
``stationary_series``: ``window_stat`` at every sample of an array; ``Detector``: both
tests over a stream fed in batches of any size, at a cost per sample that does not
grow with the window, with the same answers bit for bit. The filter
(``ins.eskf.run``), the paper's strategy and ``ins.stationarity`` use them.

Samples are rows (t, f (3), w (3)) as ``ins.state`` names their columns: specific
force m/s^2, angular rate rad/s, body frame.
"""

from __future__ import annotations

import numpy as np

from . import state as _s

try:
    import cython
except ImportError:  # not built and no Cython: the same code runs uncompiled
    from . import cyshim as cython

if cython.compiled:
    from cython.cimports.libc.math import INFINITY, fabs
else:
    from math import fabs
    from math import inf as INFINITY

_SF0 = cython.declare(cython.Py_ssize_t, _s.SF0)  # a sample's specific force column
DET_MAX = 1024  # largest detector window, samples (ins.config.DETECTOR_MAX)
_DET_MAX = cython.declare(cython.Py_ssize_t, DET_MAX)
_DET_MASK = cython.declare(cython.Py_ssize_t, DET_MAX - 1)  # DET_MAX is a power of 2


@cython.ccall
def window_stat(
    buf: cython.double[:, :],
    nfill: cython.Py_ssize_t,
    win: cython.Py_ssize_t,
    sa: cython.double,
    sg: cython.double,
) -> cython.double:
    """Stationarity statistic of the last ``win`` raw samples in the ring ``buf``
    (_DET_MAX, 6): per channel the squared deviations from the window's mean summed,
    accelerometers over sa^2 and gyros over sg^2, all over ``win - 1`` (about 6 at
    rest). A window holding a non-finite value gives a non-finite statistic."""
    n = min(nfill, win)
    if n < 2:
        return 0.0
    r: cython.Py_ssize_t = (nfill - 1) & _DET_MASK
    # newest to oldest, the six channels' sums side by side (each still in its own
    # order: six chains of additions that overlap, not one after the other), the
    # ring's slot stepped back with a mask
    m0: cython.double = 0.0
    m1: cython.double = 0.0
    m2: cython.double = 0.0
    m3: cython.double = 0.0
    m4: cython.double = 0.0
    m5: cython.double = 0.0
    for _k in range(n):
        m0 += buf[r, 0]
        m1 += buf[r, 1]
        m2 += buf[r, 2]
        m3 += buf[r, 3]
        m4 += buf[r, 4]
        m5 += buf[r, 5]
        r = (r - 1) & _DET_MASK
    m0 /= n
    m1 /= n
    m2 /= n
    m3 /= n
    m4 /= n
    m5 /= n
    s0: cython.double = 0.0
    s1: cython.double = 0.0
    s2: cython.double = 0.0
    s3: cython.double = 0.0
    s4: cython.double = 0.0
    s5: cython.double = 0.0
    d: cython.double
    r = (nfill - 1) & _DET_MASK
    for _k in range(n):
        d = buf[r, 0] - m0
        s0 += d * d
        d = buf[r, 1] - m1
        s1 += d * d
        d = buf[r, 2] - m2
        s2 += d * d
        d = buf[r, 3] - m3
        s3 += d * d
        d = buf[r, 4] - m4
        s4 += d * d
        d = buf[r, 5] - m5
        s5 += d * d
        r = (r - 1) & _DET_MASK
    va: cython.double = sa * sa
    vg: cython.double = sg * sg
    total: cython.double = 0.0
    total += s0 / va
    total += s1 / va
    total += s2 / va
    total += s3 / vg
    total += s4 / vg
    total += s5 / vg
    return total / (n - 1)


@cython.ccall
def window_turn(
    buf: cython.double[:, :],
    nfill: cython.Py_ssize_t,
    win: cython.Py_ssize_t,
    ref: cython.double[:],
    var_m: cython.double[:],
) -> cython.double:
    """Rotation statistic of the last ``win`` raw samples in the ring ``buf``: per gyro
    axis the squared difference of the window's mean rate from ``ref`` (what the gyro
    reads at rest: its bias plus the Earth rate, rad/s) over ``var_m``, that
    difference's variance at rest ((rad/s)^2: the white noise averaged over the
    window, N^2 / T, plus the bias estimate's variance), summed: about 3 at rest, large
    while the platform turns however smoothly (which the window's variance,
    ``window_stat``, does not see)."""
    n = min(nfill, win)
    if n < 1:
        return 0.0
    total: cython.double = 0.0
    m: cython.double
    d: cython.double
    r: cython.Py_ssize_t
    newest: cython.Py_ssize_t = (nfill - 1) & _DET_MASK
    for ch in range(3):
        m = 0.0
        r = newest
        for _k in range(n):
            m += buf[r, 3 + ch]
            r = (r - 1) & _DET_MASK
        d = m / n - ref[ch]
        total += d * d / var_m[ch]
    return total


def stationary_series(
    samples: cython.double[:, :],
    win: cython.Py_ssize_t,
    sa: cython.double,
    sg: cython.double,
    out: cython.double[:],
) -> cython.int:
    """``window_stat`` of the trailing window at every sample of ``samples`` (n, 7),
    into ``out`` (n,): inf until the window is full."""
    buf = np.zeros((DET_MAX, 6))
    bv: cython.double[:, :] = buf
    for i in range(samples.shape[0]):
        for ch in range(6):
            bv[i & _DET_MASK, ch] = samples[i, _SF0 + ch]
        out[i] = window_stat(bv, i + 1, win, sa, sg) if i + 1 >= win else INFINITY
    return 0


# The streaming detector's error bound: u the unit roundoff of float64, and the factor
# taken over the bound derived (see ``Detector``): its shortcut answers only where the
# exact statistic is certainly on the same side of the threshold
_U = cython.declare(cython.double, 2.0**-53)
_MARGIN = cython.declare(cython.double, 1024.0)
_REFRESH = cython.declare(cython.Py_ssize_t, 4)  # windows between fresh passes


@cython.cclass
class Detector:
    """The stationarity detector over a stream of samples, fed in batches of any size:
    per sample whether the trailing window of ``win`` samples is still, the variance
    statistic (``window_stat``) under ``gamma`` and, with ``var_m``, the mean rate
    within ``gamma`` of a reference too (``window_turn``). The same answers as those
    functions over the whole stream, bit for bit, whatever the split; the first
    ``win - 1`` samples (since ``reset``) have no full window: not still.

    The cost per sample does not grow with the window: per channel the window's
    running sum S1 and sum of squares S2 about a shift c (the window's mean at the last
    fresh pass, redone every ``_REFRESH`` windows so that rounding cannot pile up),
    updated by the sample entering and the one leaving. From them an approximate
    statistic A and a bound E on its distance from what ``window_stat``
    (``window_turn``) computes in floating point: when A is farther than E from
    ``gamma`` its side is the exact one's; otherwise (the few samples where the
    statistic crosses the threshold, a window holding a non-finite value) the exact
    function decides. Still or not, every answer is the exact function's.

    The bound, per channel with n = win, u the unit roundoff, m_y the largest |x - c|
    and m_x the largest |x| since the fresh pass (over its window too): each partial
    sum of the squares is at most (n + 1) m_y^2 and the sums take at most 9n roundings
    since the pass, so the running sums' error, that of S1^2 / n, the rounding of
    x - c and the exact two-pass statistic's own error add up to under
    30 (n + 1)^2 u m_y^2 + 2 n^3 u^2 m_x^2; the window's mean rate, to under
    10 (n + 1) u (m_x + m_y) + 2 u |mean - ref|. E is ``_MARGIN`` times those.
    """

    ring: cython.double[:, ::1]  # (DET_MAX, 6) the last raw samples, slot = count % DET_MAX
    # per channel ch (6): c, sum(x - c), sum((x - c)^2), m_x, m_y at [k * 6 + ch]
    mom: cython.double[::1]
    var_m: cython.double[::1]  # (3,) variance of the window's mean rate at rest, (rad/s)^2
    inv: cython.double[::1]  # (6,) 1 / the channels' noise variance
    rn: cython.double  # 1 / win
    rn1: cython.double  # 1 / (win - 1)
    row: cython.double[::1]  # (6,) the sample being pushed
    nfill: cython.Py_ssize_t  # samples pushed since the reset
    base: cython.Py_ssize_t  # nfill at the last fresh pass, -1: the sums are stale
    win: cython.Py_ssize_t
    sa: cython.double
    sg: cython.double
    gamma: cython.double
    turns: cython.bint

    def __init__(self, win, sa, sg, gamma, var_m=None):
        """``win`` samples (2 to ``DET_MAX``), ``sa`` and ``sg`` the per-sample noise
        (m/s^2, rad/s), ``gamma`` the threshold, ``var_m`` (3,) the variance at rest of
        the window's mean rate ((rad/s)^2; None: no turn test)."""
        if not 2 <= int(win) <= DET_MAX:
            raise ValueError(f"detector window: {win} samples, not within 2 to {DET_MAX}")
        vm = np.array(var_m if var_m is not None else np.ones(3), dtype=np.float64)
        if vm.shape != (3,) or not (vm > 0).all() or not np.isfinite(vm).all():
            raise ValueError(f"detector var_m: expected 3 positive variances, got {var_m!r}")
        if not (0 < sa < np.inf and 0 < sg < np.inf and 0 < gamma < np.inf):
            raise ValueError(
                f"detector: noise {sa!r}, {sg!r} and threshold {gamma!r} must be "
                "positive and finite"
            )
        self.ring = np.zeros((DET_MAX, 6))
        self.mom = np.zeros(30)
        self.row = np.zeros(6)
        self.turns = var_m is not None
        self.var_m = vm
        self.win, self.sa, self.sg, self.gamma = int(win), float(sa), float(sg), float(gamma)
        # the shortcut's scales (the exact functions divide, as they always did)
        self.inv = np.concatenate(
            [np.full(3, 1.0 / (self.sa * self.sa)), np.full(3, 1.0 / (self.sg * self.sg))]
        )
        self.rn, self.rn1 = 1.0 / self.win, 1.0 / (self.win - 1)
        self.nfill, self.base = 0, -1

    @property
    def count(self) -> int:
        """Samples pushed since the reset."""
        return self.nfill

    def reset(self) -> None:
        """Forget every sample: the next ``win - 1`` have no full window."""
        self.nfill, self.base = 0, -1

    @cython.ccall
    def history(self, samples: cython.double[:, :], ok: cython.uchar[:]) -> cython.Py_ssize_t:
        """Push the rows of ``samples`` (n, 7) where ``ok``, untested (the windows of
        the samples to come); returns how many."""
        slot: cython.Py_ssize_t
        k: cython.Py_ssize_t = 0
        if samples.shape[1] < 7 or ok.shape[0] < samples.shape[0]:
            raise ValueError("detector history: samples (n, 7) and ok (n,) expected")
        for i in range(samples.shape[0]):
            if ok[i]:
                slot = self.nfill & _DET_MASK
                for ch in range(6):
                    self.ring[slot, ch] = samples[i, _SF0 + ch]
                self.nfill += 1
                k += 1
        if k:
            self.base = -1
        return k

    @cython.ccall
    def test(
        self, samples: cython.double[:, :], ref: cython.double[:], out: cython.uchar[:]
    ) -> cython.Py_ssize_t:
        """Push every row of ``samples`` (n, 7), writing ``out[i]`` 1 where its window is
        still (``ref`` (3,) the gyros' reading at rest, rad/s, for the turn test);
        returns how many are."""
        k: cython.Py_ssize_t = 0
        s: cython.bint
        if samples.shape[1] < 7 or out.shape[0] < samples.shape[0] or ref.shape[0] < 3:
            raise ValueError("detector test: samples (n, 7), ref (3,) and out (n,) expected")
        for i in range(samples.shape[0]):
            for ch in range(6):
                self.row[ch] = samples[i, _SF0 + ch]
            s = self.push() and self.still_stat()
            if s and self.turns:
                s = self.still_turn(ref, self.var_m)
            out[i] = s
            k += s
        return k

    @cython.cfunc
    @cython.exceptval(check=False)
    def push(self) -> cython.bint:
        """Push ``row``; whether its window is full (the sums then hold it)."""
        slot: cython.Py_ssize_t = self.nfill & _DET_MASK
        old: cython.Py_ssize_t
        x: cython.double
        y: cython.double
        yo: cython.double
        c: cython.double
        fresh_since: cython.Py_ssize_t = self.nfill - self.base
        if self.nfill >= self.win and 0 <= self.base and fresh_since < _REFRESH * self.win:
            # the window slides by one: the new sample in, the oldest out (read before
            # the write: the same slot when win == DET_MAX)
            old = (self.nfill - self.win) & _DET_MASK
            for ch in range(6):
                x = self.row[ch]
                c = self.mom[ch]
                y = x - c
                yo = self.ring[old, ch] - c
                self.mom[6 + ch] = (self.mom[6 + ch] + y) - yo
                self.mom[12 + ch] = (self.mom[12 + ch] + y * y) - yo * yo
                self.mom[18 + ch] = max(self.mom[18 + ch], fabs(x))
                self.mom[24 + ch] = max(self.mom[24 + ch], fabs(y))
                self.ring[slot, ch] = x
            self.nfill += 1
            return True
        for ch in range(6):
            self.ring[slot, ch] = self.row[ch]
        self.nfill += 1
        if self.nfill < self.win:
            return False
        self.fresh()
        return True

    @cython.cfunc
    @cython.exceptval(check=False)
    def fresh(self) -> cython.int:
        """The sums of the full window afresh, about its mean (every ``_REFRESH`` windows
        and after untested samples)."""
        n: cython.Py_ssize_t = self.win
        newest: cython.Py_ssize_t = (self.nfill - 1) & _DET_MASK
        r: cython.Py_ssize_t
        s: cython.double
        s2: cython.double
        a: cython.double
        my: cython.double
        c: cython.double
        d: cython.double
        for ch in range(6):
            s = 0.0
            a = 0.0
            r = newest
            for _k in range(n):
                s += self.ring[r, ch]
                a = max(a, fabs(self.ring[r, ch]))
                r = (r - 1) & _DET_MASK
            c = s / n
            s = 0.0
            s2 = 0.0
            my = 0.0
            r = newest
            for _k in range(n):
                d = self.ring[r, ch] - c
                s += d
                s2 += d * d
                my = max(my, fabs(d))
                r = (r - 1) & _DET_MASK
            self.mom[ch] = c
            self.mom[6 + ch] = s
            self.mom[12 + ch] = s2
            self.mom[18 + ch] = a
            self.mom[24 + ch] = my
        self.base = self.nfill
        return 0

    @cython.cfunc
    @cython.exceptval(check=False)
    def still_stat(self) -> cython.bint:
        """``window_stat`` of the last full window under ``gamma``."""
        n: cython.double = self.win
        a: cython.double = 0.0
        b: cython.double = 0.0
        s1: cython.double
        mx: cython.double
        my: cython.double
        for ch in range(6):
            s1 = self.mom[6 + ch]
            mx = self.mom[18 + ch]
            my = self.mom[24 + ch]
            a += (self.mom[12 + ch] - s1 * s1 * self.rn) * self.inv[ch]
            b += (my * my + n * _U * mx * mx) * self.inv[ch]
        a *= self.rn1
        e = _MARGIN * _U * ((n + 1.0) * (n + 1.0) * b * self.rn1 + a)
        if a + e < self.gamma:
            return True
        if a - e > self.gamma:
            return False
        return window_stat(self.ring, self.nfill, self.win, self.sa, self.sg) < self.gamma

    @cython.cfunc
    @cython.exceptval(check=False)
    def still_turn(self, ref: cython.double[:], var_m: cython.double[:]) -> cython.bint:
        """``window_turn`` of the last full window under ``gamma`` (``ref``, ``var_m``:
        see there)."""
        n: cython.double = self.win
        t: cython.double = 0.0
        e: cython.double = 0.0
        d: cython.double
        dl: cython.double
        for k in range(3):
            d = (self.mom[3 + k] + self.mom[9 + k] * self.rn) - ref[k]
            dl = (
                _MARGIN
                * _U
                * ((n + 1.0) * (self.mom[21 + k] + self.mom[27 + k]) + fabs(d) + fabs(ref[k]))
            )
            t += d * d / var_m[k]
            e += (2.0 * fabs(d) + dl) * dl / var_m[k]
        e = e * (1.0 + _MARGIN * _U) + _MARGIN * _U * t
        if t + e < self.gamma:
            return True
        if t - e > self.gamma:
            return False
        return window_turn(self.ring, self.nfill, self.win, ref, var_m) < self.gamma

"""Map the board's sample counter to host CLOCK_MONOTONIC (and back).

The board's oscillator is off by up to +-200 ppm and the host only sees a sample
when a USB read returns, 0..10 ms late. As in Klipper's clocksync, the useful
information is in the *least delayed* observations: a receive time is always the
true time plus a non-negative delay. So the estimator keeps, per bin of
``bin_s`` host seconds, the observation with the smallest delay against the
current estimate (the lower envelope), and fits a straight line
``host = t0 + (counter - c0) * period`` to the last ``window_s`` of bin minima.
The constant part of the USB latency is not observable and stays in ``t0``;
at a few hundred microseconds it is far below one sample (2 ms).
"""

from __future__ import annotations

import statistics
from collections import deque

import numpy as np

from hal.frames import DEFAULT_RATE_HZ


class ClockSync:
    """Robust running fit of ``host_time = a + b * counter``.

    ``update(counter, host_time)`` after each read with the counter of the last
    sample of the read and the time the read returned. ``host_to_counter`` places a
    host event (a GPIO edge) on the board's timebase (fractional sample index).

    One thread updates (the navigator loop), others may convert (the GPIO thread):
    a conversion reads the fit as one snapshot (``_snap``, replaced whole after each
    fit), never a half-updated offset with a new period.
    """

    def __init__(
        self, rate_hz: float = DEFAULT_RATE_HZ, window_s: float = 30.0, bin_s: float = 0.5
    ):
        self.nominal_period = 1.0 / rate_hz
        self.window_s = window_s
        self.bin_s = bin_s
        self._bins: deque[tuple[float, float]] = deque()  # (counter, host) minima
        self._cur: tuple[float, float] | None = None  # best of the open bin
        self._cur_start = 0.0
        self._c0: float | None = None
        self._t0 = 0.0
        self.period = self.nominal_period
        self.offset = 0.0  # host time at counter c0 (relative to _t0)
        self.updates = 0
        self._snap: tuple[float, float, float, float] | None = None  # (c0, t0, offset, period)

    def _delay(self, c: float, t: float) -> float:
        return (t - self._t0) - (self.offset + (c - self._c0) * self.period)

    def update(self, counter: float, host_time: float) -> None:
        """One observation: sample ``counter`` was received by ``host_time`` (s)."""
        if self._c0 is None:
            self._c0, self._t0 = float(counter), float(host_time)
            self._cur, self._cur_start = (float(counter), float(host_time)), float(host_time)
            self.offset = 0.0
            self.updates = 1
            self._publish()
            return
        self.updates += 1
        obs = (float(counter), float(host_time))
        if self._cur is None or self._delay(*obs) < self._delay(*self._cur):
            self._cur = obs
        if host_time - self._cur_start >= self.bin_s:
            self._bins.append(self._cur)
            self._cur, self._cur_start = None, float(host_time)
            while self._bins and host_time - self._bins[0][1] > self.window_s:
                self._bins.popleft()
            self._fit()
            self._publish()

    def _fit(self) -> None:
        pts = self._bins
        if len(pts) < 2:
            c, t = pts[-1]
            self.offset = (t - self._t0) - (c - self._c0) * self.period
            return
        # a straight line by least squares on centred sums, in plain Python: for the
        # 60 points of a window a fifth of the time numpy's lstsq and medians take
        # (0.1 ms against 0.5 ms, twice a second in each of the daemon's two fits)
        c0, t0 = self._c0, self._t0
        c = [p[0] - c0 for p in pts]
        t = [p[1] - t0 for p in pts]
        for _ in range(2):  # refit without minima that sit well above the envelope
            n = len(c)
            mc, mt = sum(c) / n, sum(t) / n
            sxx = sxy = 0.0
            for ci, ti in zip(c, t, strict=True):
                dc = ci - mc
                sxx += dc * dc
                sxy += dc * (ti - mt)
            per = sxy / sxx
            off = mt - per * mc
            r = [ti - (off + per * ci) for ci, ti in zip(c, t, strict=True)]
            med = statistics.median(r)
            lim = med + 3 * max(statistics.median([abs(x - med) for x in r]), 1e-5)
            keep = [x < lim for x in r]
            if all(keep) or sum(keep) < 2:
                break
            c = [ci for ci, k in zip(c, keep, strict=True) if k]
            t = [ti for ti, k in zip(t, keep, strict=True) if k]
        if abs(per / self.nominal_period - 1) < 2e-3:  # reject nonsense (> 2000 ppm)
            self.period, self.offset = per, off
        # The fit runs through the middle of the minima; lower it onto the envelope.
        per, off = self.period, self.offset
        self.offset += min(0.0, min(ti - (off + per * ci) for ci, ti in zip(c, t, strict=True)))

    def _publish(self) -> None:
        self._snap = (self._c0, self._t0, self.offset, self.period)  # one atomic store

    @property
    def ready(self) -> bool:
        """True once at least two bins were fitted (a rate estimate exists)."""
        return len(self._bins) >= 2

    @property
    def ppm(self) -> float:
        """Estimated oscillator error: +100 means the board's samples are 100 ppm long."""
        return (self.period / self.nominal_period - 1) * 1e6

    def _snapshot(self) -> tuple[float, float, float, float]:
        fit = self._snap
        if fit is None:
            raise RuntimeError("clock sync has no observation yet")
        return fit

    def counter_to_host(self, counter) -> np.ndarray | float:
        """Host CLOCK_MONOTONIC time (s) of board sample ``counter``."""
        c0, t0, offset, period = self._snapshot()
        return t0 + offset + (np.asarray(counter, dtype=float) - c0) * period

    def host_to_counter(self, host_time) -> np.ndarray | float:
        """Fractional board sample index at host time ``host_time`` (s)."""
        c0, t0, offset, period = self._snapshot()
        return c0 + (np.asarray(host_time, dtype=float) - t0 - offset) / period

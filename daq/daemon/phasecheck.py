"""After a gap: is the survey's phase (moving, stopped) still the trailer's? The data says.

A toggle button alternates stop and go, so one press lost in a gap (a device loss, a
board restart, frames lost on the link) would invert stop and go for the rest of the
survey: stays integrated as motion, motion held as a stay, and published valid. After
every gap the pipeline arms a :class:`PhaseCheck`, which runs the stationarity detector
(``ins.stationarity``: the window statistic of the accelerometers and gyros over their
noise) on the samples and compares what it sees with the navigator's phase:

- rolling for ``ROLL_S`` while the survey is moving: they agree. Resolved: the check is
  disarmed, and positions are valid again from the next stop (a stay proves nothing: a
  go is pressed before the trailer rolls, a stop after it halts);
- rolling for ``ROLL_S`` while stopped (or aligning): a go was lost. The check gives a go
  at the start of the rolling, and keeps watching;
- at rest for ``REST_S`` while moving: a stop was lost (or a go was pressed long before
  rolling). It gives a stop at the start of the rest, and keeps watching.

Evidence counts only from the last phase change (a press, a derived mark) or the gap,
whichever is later, so the slack around a press (the trailer halts, then the crew
presses stop) is no evidence. A false derivation (the crew waited longer than ``REST_S``
after pressing go) is undone by the next: the trailer then rolls while stopped. Every
derived mark and the resolution re-synchronise the toggle with the survey, so the next
press means what the crew means.

The detector cannot tell a stop from a perfectly smooth cruise (it relies on the road's
vibration, as the trailer has it); a press shorter than the gap threshold
(``navigation.max_gap``, 20 ms) cannot hide in a smaller gap, and buttons are pressed for
far longer. Nothing here reads a clock: a replay re-derives the same marks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ins.config import NavConfig
from ins.marks import Phase
from ins.stationarity import sample_period, stationary_stat, threshold

ROLL_S = 1.0  # s of rolling that settle the phase
REST_S = 2.0  # s at rest while moving that make a stop
QUIET_S = 0.2  # s: a still moment shorter than this does not end a rolling run


@dataclass(frozen=True)
class Verdict:
    """``kind``: "agree" (resolved), "go" or "stop" (a mark to derive at ``t_mark``);
    ``t``: the sample it was decided on (s); ``since``: where the evidence began (s)."""

    kind: str
    t: float
    t_mark: float
    since: float


class PhaseCheck:
    """The detector against the navigator's phase, fed batch by batch while armed."""

    def __init__(self, config: NavConfig, rate_hz: float | None = None):
        self.config = config
        self.rate_hz = rate_hz  # the source's; else the samples' own, at the first feed
        self.win = config.samples("detector_window", rate_hz) if rate_hz else 0
        self.threshold = threshold(config, rate_hz) if rate_hz else None
        self.armed = False
        self.arms = 0
        self._tail = np.empty((0, 7))

    def arm(self, t: float) -> None:
        """A gap began after the sample at ``t`` (s): watch the samples after it (the
        detector's window starts afresh: samples across a hole are no window)."""
        self.armed = True
        self.arms += 1
        self._tail = np.empty((0, 7))
        self._anchor = t
        self._phase: int | None = None
        self._rest_t0: float | None = None
        self._roll_t0: float | None = None

    def feed(self, samples: np.ndarray, phase: np.ndarray) -> Verdict | None:
        """``samples`` (n, 7) calibrated (t, f, w) and the navigator's ``phase`` (n,) per
        sample; a verdict at the first sample that settles one, else None."""
        n = samples.shape[0]
        if not self.armed or n == 0:
            return None
        k = self._tail.shape[0]
        both = np.concatenate((self._tail, samples)) if k else samples
        if not self.rate_hz:
            self.rate_hz = 1.0 / sample_period(both[:, 0])
            self.win = self.config.samples("detector_window", self.rate_hz)
        if self.threshold is None:
            self.threshold = threshold(self.config, self.rate_hz)
        stat = stationary_stat(both, self.config, self.rate_hz)[k:]
        known = np.isfinite(stat)  # the window is full (and holds no bad sample)
        still = stat < self.threshold
        self._tail = both[-(self.win - 1) :].copy() if self.win > 1 else both[:0]
        t = samples[:, 0]
        for i in range(n):
            ti, s, ph = float(t[i]), bool(still[i]), int(phase[i])
            if ti <= self._anchor or not known[i]:
                continue
            if ph != self._phase:  # a press or a derived mark: evidence starts again
                self._phase = ph
                self._anchor = ti
                self._rest_t0 = ti if s else None
                self._roll_t0 = None if s else ti
                continue
            if s:
                if self._rest_t0 is None:
                    self._rest_t0 = ti
                if self._roll_t0 is not None and ti - self._rest_t0 >= QUIET_S:
                    self._roll_t0 = None
            else:
                self._rest_t0 = None
                if self._roll_t0 is None:
                    self._roll_t0 = ti
            moving = ph == Phase.MOVING
            if self._roll_t0 is not None and ti - self._roll_t0 >= ROLL_S:
                if moving:
                    self.armed = False
                    return Verdict("agree", ti, ti, self._roll_t0)
                return self._derive("go", ti, self._roll_t0)
            if moving and self._rest_t0 is not None and ti - self._rest_t0 >= REST_S:
                return self._derive("stop", ti, self._rest_t0)
        return None

    def _derive(self, kind: str, t: float, since: float) -> Verdict:
        # the mark changes the phase: the evidence for what comes next starts after it
        self._anchor = t
        self._phase = None
        return Verdict(kind, t, since, since)

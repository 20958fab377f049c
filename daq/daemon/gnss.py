"""GNSS fixes from the source to the navigator: the pipeline's side of the aiding.

:class:`GnssBridge` takes each fix (``hal.gnss.fix.GnssFix``) at its stream position and

1. places it on the sample timebase: its UTC (the receiver's epoch, never its arrival)
   through the survey's clock fit, the inverse of how the pipeline gives each sample
   its UTC (``utc = counter_to_host(counter) + utc_offset``, so
   ``t = host_to_counter(utc - utc_offset) / rate``); a fix that comes with its own ``t``
   (a file's) keeps it;
2. drops a fix older than ``latency_budget`` when it arrived (its UTC against the host's
   at arrival), or as far ahead (the host's clock and the receiver's disagree: the host
   needs its clock from GNSS, chrony with gpsd), counted with an event;
3. takes the first fix as the survey's origin on the Earth when none is configured;
4. turns it into the fixed frame Σ(XYZ) of the origin (``daq.outputs.geodesy``: X
   magnetic north, Y west, Z up, m), its sigmas per axis and its velocity, and hands it
   to the navigator once the samples have reached its time, through ONE call::

       verdict = nav.gnss_fix(t, r, sigma, v, sigma_vel=..., lever_arm=..., gate=...)

   (:class:`GnssAiding` below). A navigator without the call, or whose strategy takes
   no fixes, gets none: they are counted ``not_used``;
5. says when GNSS is lost (no fix for ``lost_after`` s of board time) and regained.

Everything here is a function of the records (fixes with their host arrival time, the
frames' clock fit), never of a clock read: replay decides the same, bit for bit.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Protocol

import numpy as np

from hal.gnss.config import GnssConfig
from hal.gnss.fix import GnssFix

SQRT2 = math.sqrt(2.0)
VERDICTS = ("used", "gated", "ignored", "late")


class GnssAiding(Protocol):
    """What the navigator is expected to offer (``ins.navigator.Navigator``, once its
    filter takes fixes).

    ``gnss_fix(t, r, sigma, v=None, *, sigma_vel=None, lever_arm, gate) -> str``:

    - ``t``: the fix's time on the sample timebase, s; at or before the last sample
      given to ``process`` (the bridge holds a fix until the samples reach it), by up
      to the latency budget plus a read's length;
    - ``r``: (3,) the antenna's position in Σ(XYZ), m (X magnetic north, Y west, Z up,
      from the survey's origin); ``r[2]`` NaN for a 2-D fix;
    - ``sigma``: (3,) 1-sigma of ``r`` per axis, m (``sigma_h / sqrt 2`` on X and Y,
      ``sigma_v`` on Z; NaN where ``r`` is NaN), floored at ``[gnss] sigma_floor``;
    - ``v``: (3,) the antenna's velocity in Σ(XYZ), m/s, or None; a NaN component
      (NMEA's vertical) is not measured;
    - ``sigma_vel``: (3,) its 1-sigma, m/s, or None (unknown: the filter's own);
    - ``lever_arm``: (3,) the antenna from the IMU in the body frame, m (x forward,
      y left, z up);
    - ``gate``: the chi-square threshold of the innovation gate (3 dof).

    Returns "used" (an update), "gated" (refused by the gate: a multipath jump),
    "ignored" (this strategy takes no fixes: the paper's stop-and-go) or "late"
    (older than the history the filter keeps). It must not keep the arrays."""

    def gnss_fix(
        self,
        t: float,
        r: np.ndarray,
        sigma: np.ndarray,
        v: np.ndarray | None = None,
        *,
        sigma_vel: np.ndarray | None = None,
        lever_arm: np.ndarray,
        gate: float,
    ) -> str: ...


class GnssBridge:
    """See the module docstring. ``event(text, t, accepted)`` publishes a ``gnss``
    event; ``set_origin(lat, lon, h)`` makes the first fix the survey's origin (called
    at most once, only when ``origin`` is None)."""

    def __init__(
        self, cfg: GnssConfig, nav, rate_hz: float, origin=None, event=None, set_origin=None
    ):
        self.cfg = cfg
        self.nav = nav
        self.rate = float(rate_hz)
        self.origin = origin
        self._event = event or (lambda text, t, accepted=True: None)
        self._set_origin = set_origin
        self.lever_arm = np.array(cfg.lever_arm, float)
        self._pending: deque = deque()  # (t, fix, args) waiting for the samples
        self.counts = {
            "fixes": 0,
            "used": 0,
            "gated": 0,
            "not_used": 0,
            "late": 0,
            "dropped_late": 0,
            "dropped_ahead": 0,
            "dropped_early": 0,
        }
        self.last: GnssFix | None = None  # the latest fix placed (not dropped)
        self.last_used: GnssFix | None = None  # the latest fix the navigator took
        self.last_verdict = ""
        self.lost = False
        self._drop_reason = ""  # the reason of the latest drop (one event per run)
        self._last_t = -math.inf  # board time of the latest fix placed
        # a navigator's strategy that takes no fixes says so at the first ("ignored"):
        # the rest are not offered
        self._takes = getattr(nav, "gnss_fix", None) is not None
        self.verdicts: list[tuple[float, str]] | None = None  # (t, verdict): tests, replay

    @property
    def takes(self) -> bool:
        """Whether the navigator takes fixes at all (else they are counted not_used)."""
        return self._takes

    # ------------------------------------------------------------------ in
    def place(self, fix: GnssFix, clock, utc_offset: float) -> GnssFix:
        """The fix with its board time ``t`` (its own if it has one; NaN before the
        first frame: no clock fit yet)."""
        if math.isfinite(fix.t):
            return fix
        if not clock.updates:
            return fix
        t = float(clock.host_to_counter(fix.utc - utc_offset)) / self.rate
        return fix.with_(t=t)

    def fix(self, fix: GnssFix, utc_offset: float, t_last: float) -> None:
        """One fix, placed (:meth:`place`), at this stream position; ``t_last`` the
        latest sample's time (s, -inf before any)."""
        self.counts["fixes"] += 1
        if not math.isfinite(fix.t):
            return self._drop("dropped_early", fix, "before the first sample: no clock yet")
        if math.isfinite(fix.arrival):
            age = fix.arrival + utc_offset - fix.utc
            budget = self.cfg.latency_budget
            if age > budget:
                return self._drop(
                    "dropped_late",
                    fix,
                    f"{age:.3f} s old when it arrived (gnss.latency_budget {budget:g} s)",
                )
            if age < -budget:
                return self._drop(
                    "dropped_ahead",
                    fix,
                    f"{-age:.3f} s ahead of the host's "
                    "clock: the host needs its time from GNSS (chrony with "
                    "gpsd) or the receiver's is wrong",
                )
        self._drop_reason = ""
        if self.origin is None and self._set_origin is not None:
            self.origin = self._set_origin(fix.lat, fix.lon, fix.h if math.isfinite(fix.h) else 0.0)
        if self.lost:
            self.lost = False
            self._event(
                f"GNSS regained after {fix.t - self._last_t:.1f} s: {self._quality(fix)}", fix.t
            )
        elif self.last is None:
            self._event(f"first fix: {self._quality(fix)}", fix.t)
        self.last, self._last_t = fix, fix.t
        self._pending.append(fix)
        self.release(t_last)

    def release(self, t_last: float) -> None:
        """Hand the navigator the fixes the samples have reached (``t <= t_last``)."""
        while self._pending and self._pending[0].t <= t_last:
            self._hand(self._pending.popleft())

    def check(self, t_last: float) -> None:
        """After each read: fixes due, and GNSS lost once ``lost_after`` s of samples
        have passed without one."""
        self.release(t_last)
        if not self.lost and self.last is not None and t_last - self._last_t > self.cfg.lost_after:
            self.lost = True  # at the moment it became so, whatever the read's length
            self._event(
                f"GNSS lost: no fix for {self.cfg.lost_after:g} s (the last at "
                f"t={self._last_t:.3f} s)",
                self._last_t + self.cfg.lost_after,
                accepted=False,
            )

    # ------------------------------------------------------------------ internals
    def _drop(self, what: str, fix: GnssFix, why: str) -> None:
        self.counts[what] += 1
        if what != self._drop_reason:  # one event for a run of drops of one kind
            self._drop_reason = what
            self._event(
                f"fix dropped: {why}", fix.t if math.isfinite(fix.t) else None, accepted=False
            )

    @staticmethod
    def _quality(fix: GnssFix) -> str:
        sats = f", {fix.satellites} satellites" if fix.satellites >= 0 else ""
        return (
            f"{fix.quality} {fix.mode}-D{sats}, sigma {fix.sigma_h:.3f} m h "
            f"{fix.sigma_v:.3f} m v ({fix.device or 'file'})"
        )

    def local(
        self, fix: GnssFix
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
        """The fix in the origin's fixed frame: (r, sigma, v, sigma_vel), see
        :class:`GnssAiding`."""
        from daq.outputs.geodesy import enu_to_local, geodetic_to_local

        fix = fix.floored(self.cfg.sigma_floor)
        three = math.isfinite(fix.h)
        h = fix.h if three else self.origin.height
        r = geodetic_to_local(fix.lat, fix.lon, h, self.origin)[0]
        s = fix.sigma_h / SQRT2
        sigma = np.array([s, s, fix.sigma_v if three else math.nan])
        if not three:
            r[2] = math.nan
        v = sv = None
        if fix.has_velocity:
            v = enu_to_local(np.array([fix.ve, fix.vn, -fix.vd]), self.origin.declination)[0]
            if math.isfinite(fix.sigma_vel):
                sv = np.full(3, fix.sigma_vel)
        return r, sigma, v, sv

    def _hand(self, fix: GnssFix) -> None:
        if not self._takes or self.origin is None:
            self.counts["not_used"] += 1
            self.last_verdict = "not used"
            return
        r, sigma, v, sv = self.local(fix)
        verdict = self.nav.gnss_fix(
            fix.t, r, sigma, v, sigma_vel=sv, lever_arm=self.lever_arm, gate=self.cfg.gate_chi2
        )
        if verdict not in VERDICTS:
            verdict = "used" if verdict is True else "gated" if verdict is False else "ignored"
        if self.verdicts is not None:
            self.verdicts.append((fix.t, verdict))
        self.last_verdict = verdict
        if verdict == "ignored":
            self._takes = False  # the strategy says so: the rest are not offered
            self.counts["not_used"] += 1
        else:
            self.counts[verdict] += 1
        if verdict == "used":
            self.last_used = fix
        if verdict == "gated":
            self._event(
                f"fix at t={fix.t:.3f} s gated (innovation beyond chi-square "
                f"{self.cfg.gate_chi2:g}): {self._quality(fix)}",
                fix.t,
                accepted=False,
            )

    def status(self, utc_now: float | None = None) -> dict:
        """The counters and the latest fix's quality (``age``: s from its UTC to
        ``utc_now``)."""
        f = self.last
        out = {
            **self.counts,
            "pending": len(self._pending),
            "lost": self.lost,
            "verdict": self.last_verdict,
            "takes": self._takes,
        }
        if f is not None:
            out.update(
                mode=f.mode,
                status=f.status,
                quality=f.quality,
                satellites=f.satellites,
                sigma_h=f.floored(self.cfg.sigma_floor).sigma_h,
                sigma_v=f.floored(self.cfg.sigma_floor).sigma_v,
                t=f.t,
                utc=f.utc,
                device=f.device,
                age=None if utc_now is None else utc_now - f.utc,
            )
        return out

"""Motion profile of the simulated trailer along its route: s(t) and its derivatives.

A survey is: a standstill of ``align`` s for the initial alignment; then segments,
each leaving a stop, ramping up to the cruise ``speed``, cruising, braking to the
next stop; a stay of ``stay`` s at each intermediate stop; a final stay of
``final_stay`` s at the end of the route.

Ramps are raised-cosine in acceleration: over a ramp of duration T to speed V,
    s̈ = (V/T)(1 - cos 2πu),  u = τ/T,  peak 2V/T = ``a_peak``,
so acceleration and jerk are continuous and zero at the ramp's ends: a strap-down
integrator sampling the specific force sees no steps at the moments the trailer
starts and stops. A segment too short to reach ``speed`` ramps up and down at
``a_peak`` to the lower speed it can reach.

Times in s, distances in m along the route (inclined arc length), speeds in m/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

_TWO_PI = 2.0 * math.pi
STAY, ACCEL, CRUISE, BRAKE = 0, 1, 2, 3


@dataclass(frozen=True)
class ProfileState:
    """Along-route motion at times ``t``: distance ``s`` (m), speed ``s_dot`` (m/s),
    acceleration ``s_ddot`` (m/s²), jerk ``s_dddot`` (m/s³)."""

    t: np.ndarray
    s: np.ndarray
    s_dot: np.ndarray
    s_ddot: np.ndarray
    s_dddot: np.ndarray

    @property
    def moving(self) -> np.ndarray:
        """True strictly between a go and the next stop (where the speed is > 0)."""
        return self.s_dot > 0.0


@dataclass(frozen=True)
class Profile:
    """Stop-and-go (``interval`` m) or nonstop (``interval=None``) motion over a
    route of ``length`` m.

    ``stops`` are the distances of the intermediate stops: multiples of
    ``interval``, or, with ``uniform=True``, ``round(length/interval)`` equal
    segments (the paper's "stopping points arranged uniformly ... about N m").
    """

    length: float
    speed: float = 1.4
    interval: float | None = 10.0
    stay: float = 5.0
    align: float = 10.0
    final_stay: float = 5.0
    a_peak: float = 0.8
    uniform: bool = False
    pieces: np.ndarray = field(init=False, repr=False)  # (t0, T, s0, V, kind)
    stops: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("length", "speed", "a_peak"):
            if not getattr(self, name) > 0:
                raise ValueError(f"profile: {name} must be > 0, got {getattr(self, name)}")
        for name in ("stay", "align", "final_stay"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"profile: {name} must be >= 0, got {getattr(self, name)}")
        if self.interval is not None and not self.interval > 0:
            raise ValueError(f"profile: interval must be > 0 or None, got {self.interval}")
        ends = self._segment_ends()
        pieces = []
        t, s0 = 0.0, 0.0
        if self.align > 0:
            pieces.append((t, self.align, 0.0, 0.0, STAY))
            t += self.align
        for i, s1 in enumerate(ends):
            d = s1 - s0
            v = self.speed
            ramp = 2.0 * v / self.a_peak
            if d < v * ramp:  # cannot reach the cruise speed: ramp up, ramp down
                v = math.sqrt(d * self.a_peak / 2.0)
                ramp = 2.0 * v / self.a_peak
            cruise = (d - v * ramp) / v
            s = s0
            pieces.append((t, ramp, s, v, ACCEL))
            t, s = t + ramp, s + v * ramp / 2.0
            if cruise > 1e-12:
                pieces.append((t, cruise, s, v, CRUISE))
                t, s = t + cruise, s + v * cruise
            pieces.append((t, ramp, s, v, BRAKE))
            t = t + ramp
            last = i == len(ends) - 1
            rest = self.final_stay if last else self.stay
            pieces.append((t, rest, s1, 0.0, STAY))
            t += rest
            s0 = s1
        object.__setattr__(self, "pieces", np.array(pieces, dtype=float))
        object.__setattr__(self, "stops", np.array(ends[:-1]))

    def _segment_ends(self) -> list[float]:
        L, n = self.length, self.interval
        if n is None or n >= L:
            return [L]
        if self.uniform:
            k = max(1, round(L / n))
            return [L * (i + 1) / k for i in range(k)]
        ends = list(n * np.arange(1, math.floor(L / n) + 1))
        if L - ends[-1] < 1e-9:  # the end falls on a multiple of the interval
            ends.pop()
        return [float(e) for e in ends] + [L]

    @property
    def duration(self) -> float:
        """Total time (s) from the start of the alignment to the end of the final stay."""
        p = self.pieces[-1]
        return float(p[0] + p[1])

    @property
    def marks(self) -> list[tuple[str, float]]:
        """True ("go", t) at each start of motion and ("stop", t) at each end, in s."""
        out = []
        for t0, dur, _s0, _v, kind in self.pieces:
            if kind == ACCEL:
                out.append(("go", float(t0)))
            elif kind == BRAKE:
                out.append(("stop", float(t0 + dur)))
        return out

    def evaluate(self, t) -> ProfileState:
        """s(t) and its derivatives at times ``t`` (s, array); constant before 0 and
        after the end."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        P = self.pieces
        j = np.clip(np.searchsorted(P[:, 0], t, side="right") - 1, 0, len(P) - 1)
        t0, dur, s0, v, kind = P[j].T
        tau = np.clip(t - t0, 0.0, dur)
        u = np.divide(tau, dur, out=np.zeros_like(tau), where=dur > 0)
        c2, s2 = np.cos(_TWO_PI * u), np.sin(_TWO_PI * u)
        safe = np.where(dur > 0, dur, 1.0)
        # the accelerating ramp from rest; the braking ramp mirrors it
        ramp_s = v * safe * (u * u / 2.0 + (c2 - 1.0) / _TWO_PI**2)
        ramp_v = v * (u - s2 / _TWO_PI)
        ramp_a = v / safe * (1.0 - c2)
        ramp_j = v / safe**2 * _TWO_PI * s2
        z = np.zeros_like(t)
        conds = [kind == ACCEL, kind == CRUISE, kind == BRAKE]
        s = s0 + np.select(conds, [ramp_s, v * tau, v * tau - ramp_s], z)
        sd = np.select(conds, [ramp_v, v, v - ramp_v], z)
        sdd = np.select(conds, [ramp_a, z, -ramp_a], z)
        sddd = np.select(conds, [ramp_j, z, -ramp_j], z)
        return ProfileState(t=t, s=s, s_dot=sd, s_ddot=sdd, s_dddot=sddd)

"""Strategy "smoother": the error-state filter through every stay and a
Rauch-Tung-Striebel smoother over each segment at each stop.

- Alignment as for the paper's method (leveling, measured gravity, rest biases) at
  the first go; the filter starts there with a covariance that knows leveling absorbs
  the horizontal accelerometer biases into the tilt (``initial_covariance``).
- The mechanization never pauses: in a stay the filter's updates hold it. An epoch
  (``epoch`` seconds of samples) takes the measurements at rest (ZUPT, ZARU, a known
  point: ``ins.measurements``) when the marks say stopped *and* the stationarity detector
  agrees on every sample of it, so a stop pressed early or a go pressed late costs no
  wrong update; while rolling, the non-holonomic constraint (``nhc``).
- ``settle`` seconds of updates into each stay (or at the go, if the stay was
  shorter), the smoother runs back over everything since the previous stay's settle
  point and publishes it as that segment, with smoothed 1-sigma and position
  covariance. The filter's own state is not changed by it, so the real-time output
  does not depend on when smoothing happens.
- A known point (``known_point``) becomes a position update at the next stationary
  epoch; at that stay's settle point the smoother runs back to the previous known
  point (or the start, or ``max_history`` seconds) and republishes every segment
  since, spreading the closure.
- A known point is first tested against the estimate (``known_point_gate``): its
  distance in units of the point's and the filter's position covariance, chi-square
  with 3 degrees. Beyond the gate it is a blunder (a wrong name, a typo) and refused
  with the figures: applied, an update of 100 m against centimetres of covariance
  drives the filter unstable (72 m/s while standing still).
- A GNSS fix (``gnss_fix``) is a position (and velocity) update of the antenna at the
  next epoch's close (``ins.measurements.Gnss``: the lever arm, the attitude error, the
  fix's time), behind a chi-square gate on its innovation; an epoch with a fix is, for
  the smoother, what a known point's is: the segments since the last fix before an
  outage are smoothed again and republished when fixes return. While aligning, the fixes
  give the start position. Where fixes come and no stop does, a segment ends at the
  first fix ``segment_max_s`` after the last smoothing (memory stays bounded); in an
  outage without stops, once the history held spans ``max_history + segment_max_s``,
  every ``segment_max_s`` without a fix, and the re-smoothing when fixes return reaches
  back over the segments ending within ``max_history`` of the last such end.
- Real-time states carry the filter's 1-sigma (``sigma_h``, ``sigma_v``).
- In a long batch (a file's chunk), on more than one core, a stay's smoothing runs on a
  thread of its own while the filter goes on (the compiled smoother lets the GIL go),
  on copies of its epochs; its segments are handed out at the next stay or
  ``pop_segments``, in order, and are the same bits. The daemon's short reads smooth in
  turn, on the caller's thread.
"""

from __future__ import annotations

import math
import os
import threading

import numpy as np

from .. import eskf, measurements, strapdown
from ..attitude import dcm_from_quat
from ..buffers import MEMORY, RowBuffer, Store, shift_front
from ..config import Gravity
from ..config import Strategy as StrategyName
from ..detector import Detector
from ..knownpoints import DEFAULT_SIGMA, KnownPointRefused
from ..marks import EPS_T, Phase
from ..matrix import pack_sym
from ..results import Segment
from ..smoother import COMPILED, correct_samples, rts
from ..state import (
    DBA,
    DBG,
    DK,
    DR,
    DR0,
    DV,
    DV0,
    H_EID,
    H_R,
    H_T,
    H_V,
    HIST_COLS,
    NX,
    O_R,
    O_T,
    O_V,
    PHI,
    PHI0,
    PRIMED,
    ST,
    W_PREV,
    Q,
    R,
    T,
    V,
)
from ..stationarity import rest_scale, threshold, turn_ratio
from .base import Rows, Strategy

BACKGROUND_MIN = 5000  # samples of the batch still to filter for a background smoothing
RTS_PIECE = 1 << 14  # epochs of a backward pass at a time (a long one, in pieces)
# a thread only gains where the smoothing lets the GIL go (compiled) and has a core to go to
THREADS = COMPILED and len(os.sched_getaffinity(0)) > 1


class Epochs:
    """Growable per-epoch records of the filter (global epoch index - offset): the
    transition inputs ``tr``, the packed covariance ``pf``, the correction ``dx``, the
    time ``t`` and the update kind ``upd`` (1.8 kB an epoch), in ``store``."""

    def __init__(self, cap: int = 1024, store: Store = MEMORY) -> None:
        self.offset = 0
        self.n = 0
        self.store = store
        self._grow(cap)

    def _grow(self, cap: int) -> None:
        """Room for ``cap`` epochs (``ins.buffers.enlarged``: in place where it can)."""
        for name, width in (("tr", eskf.TRC), ("pf", eskf.NP), ("dx", NX), ("t", 0), ("upd", 0)):
            a = self.__dict__.pop(name, None)
            if a is None:
                a = self.store.empty((cap, width) if width else cap)
            setattr(self, name, self.store.enlarged(a, cap, self.n))

    def reserve(self, extra: int) -> None:
        if self.n + extra > self.tr.shape[0]:
            self._grow(max(3 * self.tr.shape[0] // 2, self.n + extra))

    def drop_before(self, e: int) -> None:
        """Forget epochs before global index ``e`` (at least: the arrays are compacted
        only once an eighth of them is droppable, so a long survey's stops do not each
        copy the whole history)."""
        k = e - self.offset
        if k <= 0 or 8 * k < self.n:
            return
        for name in ("tr", "pf", "dx", "t", "upd"):
            shift_front(getattr(self, name), k, self.n)
        self.n -= k
        self.offset = e
        if self.tr.shape[0] > 2 * self.n + 1024:  # a long survey's peak is not kept
            self._grow(3 * self.n // 2 + 1024)


class FilterSmoother(Strategy):
    """See the module docstring."""

    name = StrategyName.SMOOTHER
    refines_marks = True
    takes_known_points = True
    takes_gnss = True

    def __init__(self, nav) -> None:
        super().__init__(nav)
        cfg = nav.config
        self.imu = cfg.imu
        self._known = measurements.KnownPoint()
        self._known_untested: tuple | None = None  # (r, sigma) given while moving
        self._gnss = measurements.Gnss()
        self._gnss_gated_run = 0  # fixes gated in a row
        self._gnss_said = 0  # problems said about fixes (a few, then counted)
        self._align_fix = None  # while aligning: (sum of positions, n, variance) of fixes
        self._align_arm = np.zeros(3)
        self._align_track = None  # (t, velocity, its 1-sigma) of the track's fix
        self._align_vel: list = []  # (t, velocity, its 1-sigma) of the aligning fixes
        self._align_sh = math.inf  # the latest aligning fix's horizontal 1-sigma, m
        self._said_motion = False
        self._t_fix_prev = -math.inf  # the latest fix taken, s
        self._turns_modelled = False
        self._astray = False  # fixes beyond the gate taken, widened, until one passes
        self._cut_armed = False  # eskf.run returns after a fix: a bounded span may end
        self._gnss_buf = (np.zeros((6, NX)), np.zeros(6), np.zeros(6))  # predict's rows
        self.measurements = self.make_measurements()
        self._nv = self.imu.vector()
        self._cfgv = np.zeros(eskf.CFG_SIZE)  # set at the first go, when the rate is known
        self.P = np.zeros((NX, NX))  # the filter's error covariance after the last epoch
        self._acc = eskf.new_acc()
        self._det = None  # the filter's stationarity detector, set at the first go
        self._kx = np.zeros(3)
        self._ws = eskf.Workspace(nav.state)
        self.store = getattr(nav, "store", MEMORY)  # where the records lie (ins.buffers)
        self._hist = RowBuffer(HIST_COLS, store=self.store)
        self.epochs = Epochs(store=self.store)
        self._smooth_end = 0  # global epoch up to which segments are published
        self._anchor = 0  # epoch of the last known point (or the start)
        self._known_in_window = False
        self._windows: list[tuple[int, int, int, float, float, bool]] = []
        self._t_stop = math.nan
        self._settle_epochs = 50
        self._stay_done = True
        self._job: _Smoothing | None = None  # the smoothing whose segments are not yet out
        self._left = 0  # samples of the batch after the ones being filtered
        # per sample of a run: the detector's answer and the epoch of the sample's interval
        self._stat = np.zeros(1024, np.uint8)
        self._eid = np.zeros(1024)
        self._scale = 1.0  # the covariance's inflation of the stay being smoothed
        self._unstill = 0  # stays in which the detector saw no rest
        self._stays = 0
        self._nis = [0.0, 0, 0]  # the survey's zero-velocity NIS, its rows, stays beyond
        self._stop_at: dict[int, tuple] = {}  # stop -> (position, 1-sigma): loop closures

    #: the non-holonomic constraint's NIS a row beyond which it does not hold (a row's
    #: chi-square 1-dof 99.7 % is 9; the mean over many rows is near 1 when it holds)
    NHC_NIS_MAX = 9.0
    NHC_ROWS_MIN = 500

    def make_measurements(self) -> list:
        """The filter's measurements, in the order it takes them (``ins.measurements``)."""
        cfg = self.nav.config
        m = measurements
        self._zupt = m.Zupt(cfg.zupt_sigma, cfg.zupt_lever)
        self._nhc = m.Nhc(cfg.nhc_sigma) if cfg.nhc else None
        return [self._zupt, m.Zaru(), self._known] + ([self._nhc] if cfg.nhc else []) + [self._gnss]

    def consistency(self) -> dict | None:
        """The zero-velocity updates' NIS over the survey so far: per row (about 1
        when the filter is right), how many rows, how many stays beyond their bound, and
        the dynamic error's variance now in units of the IMU description's."""
        nis, rows, bad = self._nis
        nhc = self._nhc
        return {
            "nis_per_row": nis / rows if rows else None,
            "rows": rows,
            "stays_beyond": bad,
            "stays": self._stays,
            "dynamic_scale": float(self._cfgv[eskf.C_DYN]) or 1.0,
            "nhc_nis_per_row": nhc.nis / nhc.nrows if nhc is not None and nhc.nrows else None,
        }

    @property
    def known_points_used(self) -> int:
        return self._known.used

    def known_point(self, r, sigma=DEFAULT_SIGMA) -> None:
        """A position update at the next epoch at rest of this stay (dropped, with a
        problem noted, at the go if none came). Stopped, it is tested against the
        estimate now; given while moving, at the stop it waits for. Refused beyond the
        gate: KnownPointRefused here (a pending point of the stay kept), a problem
        noted either way."""
        r = np.array(r, float).reshape(3)
        s = np.broadcast_to(np.asarray(sigma, float), (3,)).copy()
        tested = self.nav.phase == Phase.STOPPED
        if tested and np.all(np.isfinite(r)) and np.all(np.isfinite(s)) and np.all(s > 0):
            why = self._blunder(r, s)
            if why is not None:
                self.nav.problems.append(why)
                raise KnownPointRefused(why)
        self._known.set(r, sigma)
        self._known_untested = None if tested else (r, s)

    def _blunder(self, r: np.ndarray, s: np.ndarray, what: str = "known point") -> str | None:
        """Why the point ``r`` (m) of 1-sigma ``s`` (3,) m is a blunder, or None: the
        innovation (estimate - point) against the filter's position covariance plus the
        point's, chi-square with 3 degrees, beyond ``known_point_gate`` (0: no test).
        ``what`` names it in the message."""
        gate = self.nav.config.known_point_gate
        if not gate or self.nav.phase == Phase.ALIGN:  # no filter yet: the start is the origin
            return None
        d = self.nav.state[R] - r
        pr = self.P[DR, DR]
        S = pr + np.diag(s * s)
        try:
            chi2 = float(d @ np.linalg.solve(S, d))
        except np.linalg.LinAlgError:
            chi2 = math.inf
        if chi2 <= gate:
            return None
        sig = f"{s[0]:g}" if np.all(s == s[0]) else "/".join(f"{v:.3g}" for v in s)
        blunder = "a wrong name, a typo" if what == "known point" else "a wrong stop number"
        return (
            f"{what} refused: {math.hypot(d[0], d[1]):.3f} m horizontally and "
            f"{-d[2]:+.3f} m vertically from the estimate (its 1-sigma "
            f"{math.sqrt(max(pr[0, 0] + pr[1, 1], 0.0)):.3f} m horizontally, "
            f"{math.sqrt(max(pr[2, 2], 0.0)):.3f} m vertically; the point's {sig} m): "
            f"chi-square {chi2:.4g} over 3 degrees, beyond the gate {gate:g} "
            f"(known_point_gate; 16.27 is 99.9 %): a blunder ({blunder}?), not applied"
        )

    def same_as(self, stop: int) -> tuple[np.ndarray, np.ndarray]:
        """A loop closure as a position update: stop ``stop``'s coordinates as smoothed
        so far, with their 1-sigma per axis (both returned, (3,) m, fixed frame). Their
        error's correlation with the present one (the drift they share up to that stop)
        is not modelled: the closure is taken as a control point surveyed by the first
        occupation, as a traverse closed on a point it set out. Stopped, it is tested as
        a known point is (``known_point_gate``; the shared drift left out makes the test
        lenient): beyond it, KnownPointRefused and a problem, nothing applied."""
        self._collect()
        got = self._stop_at.get(int(stop))
        if got is None:
            made = sorted(self._stop_at)
            raise ValueError(
                f"same as stop {stop}: no such stop yet (stops {made[0]}..{made[-1]})"
                if made
                else f"same as stop {stop}: no stop yet"
            )
        if self.nav.phase == Phase.STOPPED:
            why = self._blunder(got[0], got[1], f"loop closure (same as stop {stop})")
            if why is not None:
                self.nav.problems.append(why)
                raise KnownPointRefused(why)
        self._known.set(*got)
        return got[0].copy(), got[1].copy()

    def _remember(self, segments: list) -> None:
        """Segments made: published, and each stop's smoothed position and 1-sigma per
        axis (m, fixed frame) kept for loop closures (40 bytes a stop)."""
        for i, seg in enumerate(segments):
            if len(seg.t) and seg.cov is not None:
                sig = np.sqrt(np.maximum(np.diagonal(seg.cov[-1]), 1e-12))
                self._stop_at[int(seg.index)] = (np.array(seg.pos[-1], float), sig)
            if i % 32 == 31:  # a row read of a segment in a file maps a block of it in
                self.store.release()
        self.segments += segments

    # ------------------------------------------------------------------ GNSS
    @property
    def gnss_used(self) -> int:
        return self._gnss.used

    def gnss_fix(self, t, r, sigma, v=None, *, sigma_vel=None, lever_arm, gate) -> str:
        """A fix of the antenna (``ins.navigator.Navigator.gnss_fix``): tested against
        the filter's prediction now (chi-square ``gate`` on the position's innovation,
        the velocity's apart: a velocity beyond it is left out) and, passed, an update at
        the next epoch's close. While aligning it gives the start position (the IMU at
        the fixes' mean minus the lever arm). ``GATE_RUN`` fixes gated in a row say the
        filter, not the fixes, has gone astray: the next is taken with its innovation
        as its spread (a problem says so)."""
        nav = self.nav
        r = np.asarray(r, float).reshape(3)
        var = np.square(np.asarray(sigma, float).reshape(3))
        var[~np.isfinite(r)] = np.nan
        arm = np.asarray(lever_arm, float).reshape(3)
        if not (np.all(np.isfinite(r[:2])) and np.all(var[:2] > 0)):
            raise ValueError("gnss fix: the horizontal position and its sigma must be finite")
        if nav.phase == Phase.ALIGN:
            verdict = self._align_gnss(r, var, arm, gate, t, v, sigma_vel)
            if verdict == "used":
                self._t_fix_prev = t
            return verdict
        if t < nav.t_last - LATE_S:
            return "late"
        # a fix's error is correlated over gnss_correlation s (multipath, the satellites'
        # geometry): the fixes of that span weigh as about one of independent error
        dt = t - self._t_fix_prev if t > self._t_fix_prev else math.inf
        var = var * (1.0 + nav.config.gnss_correlation / dt)
        anchor, v_anchor = self._anchor_at(t)
        if v is None:
            vel, var_v = np.zeros(3), np.full(3, np.nan)
        else:
            vel = np.asarray(v, float).reshape(3)
            sv = np.full(3, SIGMA_VEL) if sigma_vel is None else np.asarray(sigma_vel, float)
            var_v = np.square(sv) * np.ones(3)
            var_v[~np.isfinite(vel)] = np.nan
            vel = np.where(np.isfinite(vel), vel, 0.0)
        g = self._gnss
        g.set(t, anchor, v_anchor, np.where(np.isfinite(r), r, 0.0), var, vel, var_v, arm)
        H, z, rv = self._gnss_buf
        st = nav.state
        c = dcm_from_quat(st[Q])
        n = g.predict(st, c, st[W_PREV], H, z, rv)
        npos = int(np.count_nonzero(var > 0))
        nis_p = _nis(H[:npos], z[:npos], rv[:npos], self.P)
        if nis_p > gate:
            self._gnss_gated_run += 1
            if self._gnss_gated_run < GATE_RUN and not self._astray:
                g.drop()
                return "gated"
            # the filter has gone astray (a long outage beyond its covariance): taken
            # with the innovation as its spread, until a fix passes the gate again
            inn = np.zeros(3)
            inn[var > 0] = z[:npos]
            var = var + inn * inn
            if not self._astray:
                self._note(
                    f"GNSS fix at t={t:.3f} s: {GATE_RUN} fixes in a row beyond the "
                    f"gate (NIS {nis_p:.1f} > {gate:g}): the filter had gone astray; "
                    "the fixes taken with their innovations as their spread until "
                    "one passes the gate"
                )
            self._astray = True
        else:
            self._astray = False
        self._gnss_gated_run = 0
        self._t_fix_prev = t
        if not self._turns_modelled:
            self._model_turns()
        if n > npos and _nis(H[npos:n], z[npos:n], rv[npos:n], self.P) > gate:
            var_v[:] = np.nan  # a velocity jump: the position alone
        g.set(t, anchor, v_anchor, np.where(np.isfinite(r), r, 0.0), var, vel, var_v, arm)
        span = nav.t_last - self.epochs.t[self._smooth_end - self.epochs.offset]
        self._cut_armed = nav.phase == Phase.MOVING and span >= nav.config.segment_max_s
        return "used"

    def _model_turns(self) -> None:
        """From the first fix on, the gyros' scale-factor and misalignment residuals
        enter the attitude's process noise in proportion to the rate (``eskf.C_GDYN``):
        without them a MEMS triad's 0.5 % turns a 90 deg bend into 0.45 deg of heading
        the filter does not know of, and it refuses the fixes that show it. Each bound
        read as uniform (bound^2 / 3), correlated over ``GYRO_TURN_TAU`` s (a bend)."""
        self._turns_modelled = True
        g = self.imu.gyro
        sf2 = np.square(np.asarray(g.scale_factor, float))
        m2 = np.square(np.asarray(g.misalignment, float))
        # error about body axis i per rotation about j: its scale (i == j), else axis i's
        # misalignment
        m = np.where(np.eye(3, dtype=bool), sf2[None, :], m2[:, None])
        self._cfgv[eskf.C_GDYN0 : eskf.C_GDYN0 + 9] = (m / 3.0 * GYRO_TURN_TAU).ravel()

    def _align_gnss(self, r, var, arm, gate, t, v=None, sigma_vel=None) -> str:
        """A fix while aligning: the start position is the fixes' mean less the lever
        arm (the variance a fix's: their errors are correlated). While the platform
        already moves (no standstill: an alignment in motion), the latest fix is the
        start, and its velocity the track (``gnss_track``)."""
        if v is not None:  # the aligning fixes' velocities: the track and the window's change
            vel = np.asarray(v, float).reshape(3)
            sv = SIGMA_VEL if sigma_vel is None else float(np.max(sigma_vel))
            if np.all(np.isfinite(vel[:2])):
                self._align_vel.append((t, np.where(np.isfinite(vel), vel, 0.0), sv))
                del self._align_vel[:-TRACK_KEEP]
        if self.nav.align_moving:
            self._align_fix = (np.where(np.isfinite(r), r, 0.0), 1, var)
            self._place_start(arm)
            sh = math.sqrt(float(var[0] + var[1]))
            if sh > MOTION_ALIGN_SIGMA and not self._said_motion:
                self._said_motion = True
                self.nav.problems.append(
                    f"alignment in motion needs RTK-grade fixes (sigma_h <= "
                    f"{MOTION_ALIGN_SIGMA:g} m; these {sh:.3f} m): without a standstill "
                    "the gyros' turn-on biases outgrow poorer fixes; the survey waits for "
                    "a standstill or a go"
                )
            self._align_sh = sh
            return "used"
        if self._align_fix is not None:
            s, n, v0 = self._align_fix
            d = r - s / n
            ok = np.isfinite(d) & (v0 > 0)
            if float(np.sum(d[ok] ** 2 / (v0[ok] * (1 + 1 / n)))) > gate:
                return "gated"
            self._align_fix = (s + np.where(np.isfinite(r), r, 0.0), n + 1, np.fmin(v0, var))
        else:
            self._align_fix = (np.where(np.isfinite(r), r, 0.0), 1, var)
        self._place_start(arm)
        return "used"

    def gnss_track(self, t_from: float = -math.inf):
        """(t, heading, sigma, t0, v0, v) once the aligning fixes' track gives the
        heading within ``TRACK_SIGMA_MAX``: the course (rad clockwise from north, the
        trailer moving along its body x) of the latest fixes moving at ``TRACK_SPEED``
        or more (up to ``TRACK_FIXES`` of them, their velocities averaged where their
        courses agree: a straight start), its 1-sigma (the Doppler's over the speed,
        and ``TRACK_FLOOR`` for a crab or the lever's turn), the latest fix's time and
        velocity, and the earliest aligning fix at or after ``t_from`` with its velocity
        (the window's mean acceleration, which the levelling takes out); or None."""
        if not self._align_vel or not self._align_sh <= MOTION_ALIGN_SIGMA:
            return None
        t, v, sv = self._align_vel[-1]
        moving = []
        for x in reversed(self._align_vel[-TRACK_FIXES:]):
            if not math.hypot(x[1][0], x[1][1]) >= TRACK_SPEED:
                break
            moving.append(x)
        if not moving:
            return None
        course = np.array([math.atan2(-x[1][1], x[1][0]) for x in moving])
        speed = np.array([math.hypot(x[1][0], x[1][1]) for x in moving])
        one = math.sqrt(2.0) * sv / speed  # each course's 1-sigma, rad
        dev = np.abs(np.remainder(course - course[0] + math.pi, 2 * math.pi) - math.pi)
        k = (
            int(np.argmax(dev > 3.0 * one[0] + TRACK_FLOOR))
            if np.any(dev > 3.0 * one[0] + TRACK_FLOOR)
            else len(moving)
        )  # the straight stretch
        u = np.array([[x[1][0], x[1][1]] for x in moving[:k]]).sum(axis=0)
        sigma = math.hypot(
            math.sqrt(2.0) * sv / (float(speed[:k].mean()) * math.sqrt(k)), TRACK_FLOOR
        )
        if sigma > TRACK_SIGMA_MAX:
            return None
        self._align_track = (t, v, sv)
        t0, v0, _ = next((x for x in self._align_vel if x[0] >= t_from), self._align_vel[0])
        return t, math.atan2(-u[1], u[0]), sigma, t0, v0, v

    def _place_start(self, arm=None) -> None:
        """The IMU at the aligning fixes' mean less the lever arm (``C_b^f arm``)."""
        if arm is not None:
            self._align_arm = arm
        s, n, var = self._align_fix
        st = self.nav.state
        p = s / n - _rotate(dcm_from_quat(st[Q]), self._align_arm)
        known = np.isfinite(var) & (var > 0)
        st[R] = np.where(known, p, st[R])

    def _anchor_at(self, t: float):
        """The IMU's position and velocity at ``t`` (<= the last sample) on the current
        nominal: the state now less the history's velocity integrated from ``t``
        (trapezoids; the history's own positions jump at each correction)."""
        st = self.nav.state
        h = self._hist.view()
        k = int(np.searchsorted(h[:, H_T], t)) if h.shape[0] else 0
        if k >= h.shape[0] or t >= st[T]:
            dt = t - st[T]
            return st[R] + dt * st[V], st[V].copy()
        tt, vv = h[k:, H_T], h[k:, H_V]
        if k > 0:  # the piece from t to the first row at or after it
            t0, v0 = h[k - 1, H_T], h[k - 1, H_V]
            u = (t - t0) / (tt[0] - t0) if tt[0] > t0 else 1.0
            vt = v0 + u * (vv[0] - v0)
        else:
            vt = vv[0]
        tt = np.concatenate([[t], tt])
        vv = np.vstack([vt, vv])
        steps = 0.5 * (vv[1:] + vv[:-1]) * np.diff(tt)[:, None]
        disp = np.array([math.fsum(steps[:, i]) for i in range(3)])
        # the correction since the history's last row (an epoch closed at it) too
        return st[R] - disp - (st[T] - tt[-1]) * st[V], vt + (st[V] - vv[-1])

    def _note(self, text: str) -> None:
        self._gnss_said += 1
        if self._gnss_said <= MAX_NOTES:
            self.nav.problems.append(text)

    # ------------------------------------------------------------------ samples
    def run(self, rows: Rows) -> None:
        n = rows.j - rows.i
        if n > self._stat.shape[0]:
            self._stat = np.zeros(max(n, 2 * self._stat.shape[0]), np.uint8)
            self._eid = np.zeros(self._stat.shape[0])
        self._left = rows.after  # the batch's samples after these
        self._filter(
            rows.samples,
            rows.out,
            rows.flags,
            rows.sig,
            self._stat[:n],
            self._eid[:n],
            rows.valid,
            cuts=True,
        )

    def rerun(self, samples: np.ndarray) -> None:
        n = samples.shape[0]
        self._filter(
            samples,
            np.empty((n, strapdown.OUT_COLS)),
            np.zeros(n, np.uint8),
            np.empty((n, 2)),
            np.zeros(n, np.uint8),
            np.zeros(n),
        )

    def _filter(self, samples, out, flags, sig, stat, eid, valid=None, cuts=False) -> None:
        nav = self.nav
        k, n = 0, samples.shape[0]
        m = int(self._cfgv[eskf.C_M])
        phase_ok = nav.phase == Phase.STOPPED
        cfgv = self._cfgv
        cfgv[eskf.C_BREAK_GNSS] = 1.0 if self._cut_armed and cuts and not phase_ok else 0.0
        while k < n:
            ep = self.epochs
            ep.reserve((n - k) // m + 2)
            e0 = ep.n
            j, outage = n, False
            if cuts and self._t_fix_prev > -math.inf:  # a long outage ends a segment
                t_cut = self._outage_cut_from()
                if samples[k, 0] >= t_cut:  # due: to the open epoch's close
                    outage = True
                    j = k + max(1, m - int(self._acc[eskf.A_COUNT]))
                elif samples[n - 1, 0] >= t_cut:  # due in this run: up to it first
                    j = k + int(np.searchsorted(samples[k:, 0], t_cut))
            used, ne, nflag = eskf.run(
                nav.state,
                nav.params,
                nav.bias,
                self._kx,
                self.P,
                self._acc,
                self._nv,
                self._cfgv,
                self._det,
                samples[k:j],
                phase_ok,
                out[k:],
                flags[k:],
                sig[k:],
                stat[k:],
                eid[k:],
                nav.config.max_gap,
                ep.tr[e0:],
                ep.pf[e0:],
                ep.dx[e0:],
                ep.t[e0:],
                ep.upd[e0:],
                self.measurements,
                self._ws,
            )
            ep.n += ne
            known_now = False
            if ne and np.any(ep.upd[e0 : e0 + ne] > 1.5):
                self._known_in_window = True
                known_now = bool(np.any(ep.upd[e0 : e0 + ne] == eskf.UPD_KNOWN))
            rows = out[k : k + used]
            h = np.empty((used, HIST_COLS))
            h[:, H_T] = rows[:, O_T]
            h[:, H_R] = rows[:, O_R]
            h[:, H_V] = rows[:, O_V]
            h[:, H_EID] = eid[k : k + used]
            self._hist.append(h)
            if valid is not None:
                nav.account(flags[k : k + used], nflag, valid[k : k + used])
            k += used
            if known_now and self._stay_done and nav.phase == Phase.STOPPED:
                self._smooth_known()
            acc = self._acc
            if acc[eskf.A_SETTLE] >= 0 and acc[eskf.A_NSTAY] >= acc[eskf.A_SETTLE]:
                acc[eskf.A_SETTLE] = -1.0
                # the batch goes on for a while (a file's chunk, not the daemon's read):
                # smoothed beside the filter, on a core of its own
                self._smooth_stay(background=n - k + self._left >= BACKGROUND_MIN)
            elif cfgv[eskf.C_BREAK_GNSS] != 0.0 and ne and ep.upd[ep.n - 1] == eskf.UPD_GNSS:
                # a bounded span without a stop ends at this fix: its segment smoothed
                # and published, the samples from here on the next segment
                cfgv[eskf.C_BREAK_GNSS] = 0.0
                self._cut_armed = False
                self._smooth(
                    nav.segment,
                    nav.t_go,
                    float(ep.t[ep.n - 1]),
                    background=n - k + self._left >= BACKGROUND_MIN,
                )
                nav.cut(k)
            elif outage and ne and self._acc[eskf.A_COUNT] == 0.0:
                # a long outage without stops ends a segment too: the history held
                # stays bounded (``_outage_cut_from``)
                self._smooth(
                    nav.segment,
                    nav.t_go,
                    float(ep.t[ep.n - 1]),
                    background=n - k + self._left >= BACKGROUND_MIN,
                    outage=True,
                )
                nav.cut(k)

    def _outage_cut_from(self) -> float:
        """The sample time (s) from which a segment of an outage without stops (fixes
        taken before, none for ``segment_max_s``, the platform moving) ends at the open
        epoch's close (inf: none): once the history held (from the re-smoothing's
        anchor on) spans ``max_history + segment_max_s``, every ``segment_max_s``, as
        with fixes. So it holds at most about ``max_history + 2 segment_max_s`` (the
        first such segment's length more, until it is ``max_history`` behind), and an
        outage shorter than ``max_history`` is smoothed as it was (one segment to the
        first fix after it, re-smoothed back to the last fix before it)."""
        nav = self.nav
        ep = self.epochs
        i = self._smooth_end - ep.offset
        if nav.phase != Phase.MOVING or i >= ep.n:
            return math.inf
        cfg = nav.config
        held = float(ep.t[min(self._anchor, self._smooth_end) - ep.offset])
        return max(
            self._t_fix_prev + cfg.segment_max_s,
            float(ep.t[i]) + cfg.segment_max_s,
            held + cfg.max_history + cfg.segment_max_s,
        )

    # ------------------------------------------------------------------ phases
    def begin(self, rest: np.ndarray, t_go: float) -> None:
        self._start_filter(rest, t_go)
        self._leave_stay(t_go)

    def go(self, rest: np.ndarray, t_go: float) -> None:
        if not self._stay_done:
            self._smooth_stay(background=self._left >= BACKGROUND_MIN)
        self._leave_stay(t_go)

    def _leave_stay(self, t_go: float) -> None:
        self._known_untested = None
        if self._known.drop():
            # given too late in the stay for an epoch at rest: it must not land on the
            # next stop, which is another point
            self.nav.problems.append(
                f"known point dropped: no epoch at rest after it (go at t={t_go:.3f} s)"
            )
        self._acc[eskf.A_SETTLE] = -1.0

    def stop(self, t_stop: float) -> None:
        nav = self.nav
        self._t_stop = t_stop
        if self._known_untested is not None:  # a point given while moving: tested here
            why = self._blunder(*self._known_untested)
            self._known_untested = None
            if why is not None:
                self._known.drop()
                nav.problems.append(f"stop at t={t_stop:.3f} s: {why}")
        self._zupt.reset()  # the stay's consistency, from its first update on
        self._zupt.disagreed = 0
        self._acc[eskf.A_NSTAY] = 0.0
        self._acc[eskf.A_SETTLE] = float(self._settle_epochs)
        self._stay_done = False
        nav.valid = not nav.align_failed

    def stop_behind(self, t: float) -> None:
        """The filter cannot un-integrate: the phase changes from here on (the
        detector's gating covers the difference)."""
        self.nav.to_stopped(self.nav.t_last)

    def go_behind(self, t: float) -> None:
        self.nav.to_moving(self.nav.t_last)

    def _start_filter(self, rest: np.ndarray, t_go: float) -> None:
        nav = self.nav
        cfg, imu = nav.config, self.imu
        span = float(rest[-1, ST] - rest[0, ST]) if rest.shape[0] > 1 else 0.0
        measured = (rest.shape[0] - 1) / span if span > 0 else nav.sample_rate()
        rate = nav.rate_hz or measured  # the source's, else the alignment's
        sa, sg = imu.sample_sigma(rate)
        m, win = cfg.samples("epoch", rate), cfg.samples("detector_window", rate)
        # the detector's thresholds from the description and the standstill measured; the
        # turn test's variance (the gyro noise over C_TWIN) scaled by the gyros' measured
        # noise and to its own threshold (stationarity.detector's, the kernel's bias
        # variance term unscaled)
        scale = rest_scale(rest, cfg, rate)
        gamma = threshold(cfg, rate, scale)
        turn = turn_ratio(cfg, gamma) * (1.0 if scale is None else float(np.mean(scale[3:])))
        self._cfgv[
            [eskf.C_M, eskf.C_GAMMA, eskf.C_WIN, eskf.C_SA, eskf.C_SG, eskf.C_TWIN, eskf.C_TURNS]
        ] = (m, gamma, win, sa, sg, win / rate / turn, float(cfg.detector_turns))
        # the accelerometers' range (inf: none given, nothing is clipped)
        rng = imu.accel.range
        self._cfgv[eskf.C_RANGE_A] = math.inf if rng is None else float(np.min(rng))
        self._cfgv[eskf.C_DYN] = 1.0
        self._cfgv[eskf.C_DYN_X] = 0.0 if cfg.nhc else 1.0  # DK estimated with the NHC
        # the detector of the settings above (the filter gives the turn test's reference
        # and variance per sample, from its estimates)
        cv = self._cfgv
        self._det = Detector(int(cv[eskf.C_WIN]), cv[eskf.C_SA], cv[eskf.C_SG], cv[eskf.C_GAMMA])
        self._settle_epochs = max(1, int(math.ceil(cfg.settle * measured / m)))
        nav.state[V] = 0.0
        nav.state[PRIMED] = 0.0
        nav.state[T] = rest[-1, ST] if rest.shape[0] else -math.inf
        self.P = initial_covariance(
            nav.state[Q],
            imu,
            nav.earth.gamma0,
            max(span, 0.1),
            cfg.heading_sigma,
            cfg.zupt_sigma,
            cfg.gravity,
            body_x=cfg.nhc,
        )
        if nav.motion_align is not None:
            self._start_in_motion(span)
        if self._align_fix is not None:
            # the start from the fixes (the attitude now levelled): as uncertain as a fix
            self._place_start()
            var = self._align_fix[2]
            for i in range(3):
                if var[i] > 0:
                    self.P[DR0 + i, :] = 0.0
                    self.P[:, DR0 + i] = 0.0
                    self.P[DR0 + i, DR0 + i] = var[i]
        self._acc = eskf.new_acc()
        self._kx[:] = 0.0
        ep = self.epochs
        ep.reserve(1)
        ep.tr[0] = 0.0  # no transition into a segment's first epoch
        pack_sym(self.P, ep.pf[0])
        ep.dx[0], ep.t[0], ep.upd[0] = 0.0, t_go, 0.0
        ep.n = 1

    def _start_in_motion(self, span: float) -> None:
        """The filter of an alignment in motion (``Navigator.motion_align``): the
        velocity the track's, the heading's prior its sigma, the tilt levelled on a
        moving platform (``MOTION_TILT``), the gyro biases not measured at rest (their
        turn-on spread)."""
        nav, P = self.nav, self.P
        heading, sigma = nav.motion_align[:2]
        if self._align_track is not None:
            _, v, sv = self._align_track
            nav.state[V] = np.where(np.isfinite(v), v, 0.0)
            for i in range(3):
                P[DV0 + i, :] = 0.0
                P[:, DV0 + i] = 0.0
                P[DV0 + i, DV0 + i] = sv * sv
        P[PHI0 + 2, :] = 0.0
        P[:, PHI0 + 2] = 0.0
        P[PHI0 + 2, PHI0 + 2] = sigma * sigma
        P[PHI0, PHI0] += MOTION_TILT**2
        P[PHI0 + 1, PHI0 + 1] += MOTION_TILT**2
        P[DBG, DBG] = np.diag(self.imu.gyro_bias_var(max(span, 0.1), estimated=False))

    # ------------------------------------------------------------------ smoothing
    def _smooth_stay(self, background: bool = False) -> None:
        nav = self.nav
        self._stay_done = True
        self._scale = self._stay_consistency()
        self._smooth(nav.segment, nav.t_go, self._t_stop, background)
        self._scale = 1.0

    def _smooth_known(self) -> None:
        """A known point (or a loop closure) taken after the stay was smoothed: the
        traverse back to the previous one smoothed again now, the stay's window reaching
        to this epoch, so that the crew sees the adjusted stops before the go (else they
        would be published at the next stop only, or never at a survey's last)."""
        nav = self.nav
        w = self._windows[-1] if self._windows else None
        if w is not None and w[2] == nav.segment and w[1] == self._smooth_end:
            self._windows.pop()  # this stay's window, made again longer
            self._smooth_end, self._scale = w[0], w[6]
        self._smooth(nav.segment, nav.t_go, self._t_stop)
        self._scale = 1.0

    def _stay_consistency(self) -> float:
        """The stay's test of the filter against itself: its zero-velocity updates'
        normalised innovations squared, chi-square with a degree a row when the filter
        is right. Beyond the 99.9 % bound the segment before was worse than its
        covariance said: a problem noted and its smoothed covariance inflated by their
        mean (returned; 1.0 when consistent). The filter's own is left as it is: an
        inflation there changes what the next updates do, not what was published. Also notes (the
        first time, and counts for ``finish``) a stay whose updates all came from the
        marks, the detector seeing motion throughout."""
        nav, z = self.nav, self._zupt
        self._stays += 1
        if z.nrows and self._acc[eskf.A_NSTAY] == 0 and z.disagreed:
            self._unstill += 1
            if self._unstill == 1:
                nav.problems.append(
                    f"stop at t={self._t_stop:.3f} s: the detector saw the platform move "
                    "throughout the stay; its zero-velocity updates are weighted by the "
                    f"rate measured (lever {nav.config.zupt_lever:g} m), with no zero-rate "
                    "update and the attitude not held (said once; the survey's end counts "
                    "such stays)"
                )
        n, nis = z.nrows, z.nis
        z.reset()
        self._nis[0] += nis
        self._nis[1] += n
        if n < 3 or nis <= chi2_bound(n):
            return 1.0
        self._nis[2] += 1
        k = min(nis / n, MAX_INFLATION)
        # the motion outgrew the calibration residuals the description gives: the
        # dynamic error's variance taken up by the mean, for the segments to come
        cv = self._cfgv
        dyn = min(cv[eskf.C_DYN] * min(k, ADAPT_STEP), ADAPT_MAX)
        grown = dyn > cv[eskf.C_DYN]
        cv[eskf.C_DYN] = dyn
        nav.problems.append(
            f"stop at t={self._t_stop:.3f} s: its zero-velocity updates are beyond the "
            f"filter's spread (NIS {nis:.1f} over {n} rows, at most {chi2_bound(n):.1f} "
            f"expected at 99.9 %): the segment's covariance inflated {k:.3g}x (its 1-sigma "
            f"{math.sqrt(k):.3g}x)"
            + (
                f"; the dynamic error's variance now {dyn:.3g}x the IMU description's"
                if grown
                else ""
            )
        )
        return k

    def finish(self) -> None:
        """Smooth and publish whatever is not yet (call at the end of a survey)."""
        nav = self.nav
        if nav.phase != Phase.ALIGN:
            t_stop = self._t_stop if nav.phase == Phase.STOPPED else nav.t_last
            self._stay_done = True
            if nav.phase == Phase.STOPPED:
                self._scale = self._stay_consistency()
            self._smooth(nav.segment, nav.t_go, t_stop)
            self._scale = 1.0
        nhc = self._nhc
        rows = nhc.nrows if nhc is not None else 0
        if rows >= self.NHC_ROWS_MIN and nhc.nis > self.NHC_NIS_MAX * rows:
            nav.problems.append(
                f"non-holonomic constraint: its innovations are {nhc.nis / nhc.nrows:.0f} "
                f"times their predicted variance over {nhc.nrows} rows (about 1 when it "
                "holds): the platform slides, or turns about a point far from the IMU; "
                "the positions' sigma is understated: raise navigation.nhc_sigma, or "
                "--no-nhc"
            )
        if self._unstill > 1:
            nav.problems.append(
                f"{self._unstill} of {self._stays} stays: the detector saw the platform "
                "move throughout; their zero-velocity updates weighted by the rate "
                "measured, no zero-rate update, the attitude not held"
            )

    def _smooth(
        self,
        index: int,
        t_go: float,
        t_stop: float,
        background: bool = False,
        outage: bool = False,
    ) -> None:
        """Smooth back from the last closed epoch and publish the segments of the
        windows it covers; ``background``: on a thread of its own (``_Smoothing``), the
        filter going on meanwhile, the segments published at the next ``pop_segments``;
        ``outage``: a segment ended in an outage (``_outage_cut_from``), no fix at its
        end to anchor a later re-smoothing: the windows ending within ``max_history``
        are kept whole, for the re-smoothing when fixes return."""
        self._collect()  # the stay before's segments first: they are published in order
        nav = self.nav
        ep = self.epochs
        b = ep.offset + ep.n - 1  # last closed epoch
        a = self._smooth_end
        if b <= a:
            return
        resmooth = self._known_in_window and self._anchor < a
        lo = self._anchor if resmooth else a
        o = ep.offset
        hist = self._hist.view()
        s0 = int(np.searchsorted(hist[:, H_EID], lo + 0.5))
        s1 = int(np.searchsorted(hist[:, H_EID], b + 0.5))
        windows = ([w for w in self._windows if w[0] >= lo] if resmooth else []) + [
            (a, b, index, t_go, t_stop, nav.valid, self._scale)
        ]
        # the epochs lo..b and their samples; copied for a thread, since the filter goes
        # on meanwhile and compacts its records (the smoothing of copies: the same bits)
        inputs = [x[lo - o : b - o + 1] for x in (ep.tr, ep.pf, ep.dx, ep.t)]
        inputs += [hist[s0:s1], self._nv]
        beside = background and THREADS
        later = beside or self.lazy_smoothing
        if later:
            inputs = [self.store.copy(x) for x in inputs]
        job = _Smoothing(*inputs, lo, windows, nav.bias.copy(), self.store)
        if later:  # on a thread of its own now, or at the next pop_segments (lazy_smoothing)
            self._job = job
            if beside:
                job.start()
        else:  # here and now, before the records it reads are compacted below
            job.run()
            self._remember(job.result())
        self._windows.append((a, b, index, t_go, t_stop, nav.valid, self._scale))
        self._smooth_end = b
        if self._known_in_window and not outage:
            self._anchor = b
            self._known_in_window = False
            self._windows = []
        else:
            self._known_in_window = False
            # keep at most max_history seconds for a later re-smoothing
            t_keep = ep.t[ep.n - 1] - nav.config.max_history
            k = int(np.searchsorted(ep.t[: ep.n], t_keep))
            if outage:  # from the start of the first window ending after it
                o = ep.offset
                k = next((w[0] for w in self._windows if ep.t[w[1] - o] > t_keep), b) - o
            if k > 0 and ep.offset + k > self._anchor:
                self._anchor = ep.offset + k
                self._windows = [w for w in self._windows if w[0] >= self._anchor]
        keep = min(self._anchor, self._smooth_end)
        ep.drop_before(keep)
        s_keep = int(np.searchsorted(self._hist.view()[:, H_EID], ep.offset + 0.5))
        if s_keep:
            self._hist.drop_front(s_keep)

    def pop_segments(self) -> list:
        self._collect()
        return super().pop_segments()

    def _collect(self) -> None:
        """Publish the segments of the smoothing under way (waits for it), or of the one
        waiting to be run (``lazy_smoothing``: it runs now)."""
        job, self._job = self._job, None
        if job is not None:
            if job.ident is None:  # not started: lazy
                job.run()
            self._remember(job.result())


#: s: a fix older than this behind the last sample is "late" (not taken)
LATE_S = 2.0
#: fixes gated in a row after which the filter, not the fixes, is taken to be astray
GATE_RUN = 5
#: m/s: a fix's velocity 1-sigma where the receiver gives none
SIGMA_VEL = 0.1
#: problems said about the fixes at most (the rest counted by the bridge)
MAX_NOTES = 5
#: s: how long a gyro's scale-factor error in a turn stays correlated (about a bend)
GYRO_TURN_TAU = 10.0
#: m/s: the speed from which an aligning fix's velocity gives the heading (its track)
TRACK_SPEED = 0.5
#: rad: the track's course against the body's heading beyond the Doppler's noise (a
#: crab, the lever arm's turn, the IMU's boresight on the trailer)
TRACK_FLOOR = math.radians(1.0)
#: rad: 1-sigma of the tilt levelled on a moving platform (what the fixes' velocities
#: leave of its mean acceleration over the window, 0.1 m/s^2, is 0.6 deg)
MOTION_TILT = 0.01
#: the aligning fixes' velocities kept
TRACK_KEEP = 64
#: the track's heading is taken once its 1-sigma is within this (rad: 3 deg; a code
#: fix's Doppler at walking pace needs several fixes of a straight start)
TRACK_SIGMA_MAX = math.radians(3.0)
#: the latest moving fixes whose velocities the track averages at most
TRACK_FIXES = 10
#: m: an alignment in motion takes fixes this good or better (RTK fixed): with poorer
#: ones the paper's FOG, its turn-on biases not measured at rest, diverged (DGPS, code)
#: or strayed 33 m before it recovered (RTK float) on the simulated trailer
MOTION_ALIGN_SIGMA = 0.1


def _rotate(c, a) -> np.ndarray:
    """c @ a for a 3 x 3 ``c``, summed in a fixed order: a BLAS product's last bits
    depend on where its arrays lie in memory, and a replay must give the same bits."""
    return np.array([c[i, 0] * a[0] + c[i, 1] * a[1] + c[i, 2] * a[2] for i in range(3)])


def _nis(H, z, r, P) -> float:
    """z^T (H P H^T + diag r)^-1 z: the rows' normalised innovation squared."""
    if not len(z):
        return 0.0
    S = H @ P @ H.T + np.diag(r)
    return float(z @ np.linalg.solve(S, z))


#: the largest inflation of the covariance a stay's consistency test applies
MAX_INFLATION = 1e4
#: a stay found inconsistent multiplies the dynamic error's variance by its NIS mean,
#: at most this much at once and to at most ADAPT_MAX times the IMU description's
ADAPT_STEP, ADAPT_MAX = 4.0, 100.0


def chi2_bound(k: int, z: float = 3.090232) -> float:
    """The upper quantile of chi-square with ``k`` degrees (``z`` the normal quantile:
    99.9 % by default), by Wilson and Hilferty's cube-root approximation (within 1 %
    from k = 3 on)."""
    h = 2.0 / (9.0 * k)
    return k * (1.0 - h + z * math.sqrt(h)) ** 3


def initial_covariance(
    q, imu, g, t_align, heading_sigma_deg, zupt_sigma, gravity, body_x: bool = True
):
    """Error covariance (NX x NX) at the end of the alignment.

    Leveling makes the bias-corrected specific force exactly vertical, so a
    horizontal accelerometer bias b shows up as a tilt: phi = T b with
    phi_x = -(C b)_y / g, phi_y = (C b)_x / g, and the error -f x phi - C b = 0.
    The turn-on bias sets b's spread; with measured gravity the vertical bias is
    absorbed into |g| and only its wander remains. Gyro biases: the mean over the
    standstill (white noise averaged over ``t_align``) plus their wander
    (``ins.imu.ImuSpec``: ``imu`` the IMU description). The body-x sensitivity
    (``DK``) is a wheeled platform's (``body_x``: it moves along its body x, the
    non-holonomic constraint on); a carried one (a foot) swings every way, and there
    the states would take up errors they are not: their prior is zero (not estimated)
    and the residuals are the dynamic noise's (``ImuSpec.dynamic_var``).
    """
    c = dcm_from_quat(q)
    sb = imu.turn_on_sigma()[0].copy()
    if gravity == Gravity.MEASURED:
        sb[2] = imu.wander_sigma()[0][2]
    # accelerometer bias expressed in the fixed frame, then the tilt it causes
    # b_f = C b; phi = T b with T = S C, S picks the rows
    s = np.zeros((3, 3))
    s[0, 1] = -1.0 / g
    s[1, 0] = 1.0 / g
    t = s @ c
    pb = np.diag(sb**2)
    P = np.zeros((NX, NX))
    P[DR, DR] = np.eye(3) * 1e-10
    P[DV, DV] = np.eye(3) * zupt_sigma**2 * 1e-2
    P[PHI, PHI] = t @ pb @ t.T
    P[PHI, DBA] = t @ pb
    P[DBA, PHI] = (t @ pb).T
    P[DBA, DBA] = pb
    gd = imu.gyro_bias_var(t_align)
    # the tilt also carries the gyro-bias-driven drift of the standstill: small
    P[PHI0, PHI0] += 1e-10
    P[PHI0 + 1, PHI0 + 1] += 1e-10
    P[PHI0 + 2, PHI0 + 2] += math.radians(heading_sigma_deg) ** 2
    P[DBG, DBG] = np.diag(gd)
    # the body-x sensitivity of the accelerometers (S_x, M_yx, M_zx)
    if body_x:
        sf, mis = imu.residual_sigma()
        dk = np.array([sf, mis, mis])
        P[DK, DK] = np.diag(dk**2)
    return P


class _Smoothing(threading.Thread):
    """One smoothing of epochs lo..b (``ins.smoother``: it lets the GIL go) and the
    segments of its windows: run on the caller's thread (``run``) or started on its own;
    ``result`` waits for it and gives the segments (or raises what it raised). Its
    arrays are made, and its segments cut, on the caller's thread: the thread of its
    own allocates nothing large (a thread's allocations would go to a heap arena of its
    own, which keeps what it frees). Each window's samples are corrected into its
    segment's own arrays (in ``store``), only the epochs' position covariance kept."""

    def __init__(self, tr, pf, dx, et, rows, noise, lo, windows, bias, store=MEMORY) -> None:
        super().__init__(name="insd-smoother", daemon=True)
        self.inputs = (tr, pf, dx, et, rows, noise)
        self.lo, self.windows, self.bias, self.store = lo, windows, bias, store
        m = tr.shape[0]
        self.es, self.pr = store.empty((m, NX)), store.empty((m, 3, 3))
        self.carry = np.empty((NX, NX))  # a pass in pieces: the covariance between them
        # each window's rows p0:p1 of ``rows``, and its samples' epochs (relative to the
        # copies' first, lo), positions, velocities and position covariances, times and
        # 1-sigma (the last three filled by result)
        cuts = []
        for i, w in enumerate(windows):
            p0 = int(np.searchsorted(rows[:, H_EID], w[0] + 0.5))
            p1 = int(np.searchsorted(rows[:, H_EID], w[1] + 0.5))
            cuts.append((p0, p1) if p1 > p0 else None)
            if i % 64 == 63:  # the searches' pages of a long history
                store.release()
        k = [c[1] - c[0] for c in cuts if c is not None]
        arrays = iter(
            zip(
                *(
                    store.pieces(k, tail)
                    for tail in ((), (3,), (3,), (3, 3), (), (), ())  # eid pos vel cov t sh sv
                ),
                strict=True,
            )
        )
        self.spans = [None if c is None else (*c, *next(arrays)) for c in cuts]
        self._error: BaseException | None = None

    def run(self) -> None:
        tr, pf, dx, et, rows, noise = self.inputs
        es, pr, store = self.es, self.pr, self.store
        try:
            b = tr.shape[0] - 1
            if b <= RTS_PIECE:
                rts(tr, pf, dx, 0, b, es, pr, noise)
            else:  # in pieces from the last back, what was read let go of between them
                carry = self.carry
                a = max(b - RTS_PIECE, 0)
                rts(tr, pf, dx, a, b, es[a : b + 1], pr[a : b + 1], noise, carry, False)
                while a > 0:
                    b, a = a, max(a - RTS_PIECE, 0)
                    store.release()
                    rts(tr, pf, dx, a, b, es[a : b + 1], pr[a : b + 1], noise, carry, True)
            for span in self.spans:
                if span is not None:
                    p0, p1, eid, pos, vel, cov = span[:6]
                    np.subtract(rows[p0:p1, H_EID], self.lo, out=eid)
                    correct_samples(rows[p0:p1], eid, 0, es, dx, pr, et, pos, vel, cov)
                    store.release()
        except BaseException as e:  # noqa: BLE001 - raised by result, on the caller's thread
            self._error = e

    def result(self) -> list[Segment]:
        if self.ident is not None:
            self.join()
        if self._error is not None:
            raise self._error
        rows, store = self.inputs[4], self.store
        out = []
        for (_, _, idx, tg, ts, ok, scale), span in zip(self.windows, self.spans, strict=True):
            if span is None:
                continue
            p0, p1, _, pos, vel, c, t, sh, sv = span
            k_stop = min(int(np.searchsorted(rows[p0:p1, H_T], ts - EPS_T)), p1 - p0 - 1)
            if scale != 1.0:
                np.multiply(c, scale, out=c)
            t[:] = rows[p0:p1, H_T]
            np.sqrt(np.maximum(c[:, 0, 0] + c[:, 1, 1], 0.0), out=sh)
            np.sqrt(np.maximum(c[:, 2, 2], 0.0), out=sv)
            store.release()
            out.append(
                Segment(
                    idx,
                    tg,
                    ts,
                    t,
                    pos,
                    vel,
                    rows[p0 + k_stop, H_V] - vel[k_stop],
                    self.bias.copy(),
                    ok,
                    sh,
                    sv,
                    c,
                )
            )
        self.spans = []
        store.release()
        return out

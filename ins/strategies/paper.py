"""Strategy "stop-and-go": the paper's zero-velocity update and bias correction.

Over each segment [t_n, T_n] the trailer starts and ends at rest, so the velocity
integrated up to T_n is pure drift: ``ins.zupt.correct_segment`` removes it linearly
in time (the paper's a(t) - v_n / (T_n - t_n)). During a stay the position and the
velocity are held (the paper's ZUPT, by design), and so is the attitude wherever
the stationarity detector says the platform is still; where it says not (a cart
turned by hand at a stop: ``NavConfig.detector_turns``) the attitude follows the
gyros, so the next segment starts with the heading the platform has. With
``bias_correction`` the biases are re-estimated from the still samples of the last
``bias_window`` seconds of the stay before each go and subtracted in the next
segment; a stay with less than ``bias_window_min`` seconds of them keeps the
previous biases, and says so.
"""

from __future__ import annotations

import math

import numpy as np

from .. import strapdown
from ..alignment import rest_biases
from ..attitude import dcm_from_quat
from ..buffers import RowBuffer
from ..config import DEFAULT_RATE_HZ
from ..config import Strategy as StrategyName
from ..marks import EPS_T, MarkError, Phase
from ..results import Segment
from ..state import (
    BA,
    BG,
    F_PREV,
    O_OK,
    O_Q,
    O_R,
    O_RAW,
    O_T,
    O_V,
    OUT_COLS,
    SF,
    ST,
    SW,
    W_PREV,
    Q,
    R,
    T,
    V,
)
from ..stationarity import detector, rest_scale
from ..zupt import correct_segment
from .base import Rows, Strategy


class PaperZupt(Strategy):
    name = StrategyName.STOP_AND_GO
    holds_at_rest = True

    def __init__(self, nav) -> None:
        super().__init__(nav)
        # states of the current segment, with their raw samples (OUT_COLS)
        self._seg_out = RowBuffer(OUT_COLS)
        self._rate = 0.0  # Hz, set at the first go
        # the stationarity detector over the accepted samples since the first go (its
        # history: the last window of them), and one for a stay's bias window at its go;
        # set at the first go when the rate is known
        self._det = self._det_go = None
        self._still = np.zeros(1024, np.uint8)  # a stay batch's detector answers
        self._rest_key = None  # what the cached gyro reading at rest was computed from
        self._turn = None  # the stay's attitude integrator, a state vector (a turn at rest)
        self._t_stop = math.nan

    def begin(self, rest: np.ndarray, t_go: float) -> None:
        super().begin(rest, t_go)
        self._seg_out.clear()
        if not self._rate:
            nav = self.nav
            span = float(rest[-1, ST] - rest[0, ST]) if rest.shape[0] > 1 else 0.0
            self._rate = (
                nav.rate_hz
                or ((rest.shape[0] - 1) / span if span > 0 else 0.0)
                or nav.sample_rate()
                or DEFAULT_RATE_HZ
            )
            self._align_s = span
            if nav.config.detector_turns:
                # the threshold of the description and the standstill measured
                cfg = nav.config
                scale = rest_scale(rest, cfg, self._rate)
                self._det = detector(cfg, self._rate, self._bias_var(), scale)
                self._det_go = detector(cfg, self._rate, self._bias_var(), scale)

    def _bias_var(self) -> np.ndarray:
        """The variance of the gyro bias estimate (rad/s)^2: the standstill's average,
        or the turn-on bias without bias correction."""
        cfg = self.nav.config
        return cfg.imu.gyro_bias_var(max(self._align_s, 0.1), cfg.bias_correction)

    def _rest_rate(self) -> np.ndarray:
        """What the gyros read at rest (rad/s, body): the bias plus the Earth rate."""
        nav = self.nav
        return nav.bias[BG] + dcm_from_quat(nav.state[Q]).T @ nav.earth.omega

    def _rest_rates(self) -> tuple[np.ndarray, np.ndarray]:
        """``_rest_rate`` and the same less the gyro bias (the Earth rate in body axes,
        what a held sample's bias-corrected rate is), computed again only when the
        attitude, the bias or the Earth changed: a still stay costs no more."""
        nav = self.nav
        key = (nav.state[Q].tobytes(), nav.bias[BG].tobytes(), nav.earth)
        cached = self._rest_key
        if cached is None or cached[0] != key[0] or cached[1] != key[1] or cached[2] is not key[2]:
            rate = self._rest_rate()
            self._rest_key, self._rates = key, (rate, rate - nav.bias[BG])
        return self._rates

    def go(self, rest: np.ndarray, t_go: float) -> None:
        nav, cfg = self.nav, self.nav.config
        if cfg.bias_correction and rest.shape[0]:
            a = int(np.searchsorted(rest[:, ST], t_go - cfg.bias_window - EPS_T))
            window = rest[a:]
            if cfg.detector_turns and window.shape[0]:
                # only the still samples: the detector over the window, with the stay's
                # samples before it as the first windows' history (still_samples', with
                # a detector kept for it)
                win = cfg.samples("detector_window", self._rate)
                h = max(a - win + 1, 0)
                still = np.zeros(rest.shape[0] - h, np.uint8)
                self._det_go.reset()
                self._det_go.test(rest[h:], self._rest_rates()[0], still)
                window = window[still[a - h :].view(np.bool_)]
            seconds = window.shape[0] / self._rate
            if seconds < cfg.bias_window_min or not window.shape[0]:
                nav.problems.append(
                    f"stop at t={self._t_stop:.3f} s: {seconds:.2f} s still before the go at "
                    f"t={t_go:.3f} s, under bias_window_min ({cfg.bias_window_min:g} s): the "
                    "previous biases kept"
                )
            else:
                nav.bias = rest_biases(window, nav.state[Q], nav.earth, nav.state[R])
        self.begin(rest, t_go)

    def stop(self, t_stop: float) -> None:
        nav = self.nav
        self._t_stop = t_stop
        self._turn = None
        seg = self._seg_out.view()
        if seg.shape[0]:
            pos, vel, v_n = correct_segment(seg[:, O_T], seg[:, O_R], seg[:, O_V])
            self.segments.append(
                Segment(
                    nav.segment,
                    nav.t_go,
                    float(seg[-1, O_T]),
                    seg[:, O_T].copy(),
                    pos,
                    vel,
                    v_n,
                    nav.bias.copy(),
                    nav.valid,
                )
            )
            nav.state[R] = pos[-1]
        nav.state[V] = 0.0
        self._seg_out.clear()
        nav.valid = not nav.align_failed

    def run(self, rows: Rows) -> None:
        nav = self.nav
        if nav.phase == Phase.MOVING:
            nav.integrate(rows)
            self._seg_out.append(rows.out)
            if self._det is not None:
                self._det.history(rows.samples, rows.ok8)
        elif not nav.config.detector_turns:
            nav.hold(rows)
        else:
            self._stay_rows(rows)

    def _stay_rows(self, rows: Rows) -> None:
        """Rows of a stay: position and velocity held; the attitude held where the
        detector says still, integrated from the gyros where it says not (a turn, or the
        stop's own last motion)."""
        clean = rows.clean  # no sample of the batch rejected: all rows taken, no copy
        ok = None if clean else rows.ok
        accepted = rows.samples if clean else rows.samples[ok]
        self.nav.hold(rows)
        q = self._stay_attitude(accepted)
        if q is not None:
            if clean:
                rows.out[:, O_Q] = q
            else:
                rows.out[ok, O_Q] = q

    def _stay_attitude(self, rows: np.ndarray) -> np.ndarray | None:
        """The attitude through the accepted stay ``rows``: held where the detector says
        still, from the gyros where not; ``nav.state[Q]`` left at the last one. Returns
        the quaternion per row, None when all are held."""
        nav = self.nav
        n = rows.shape[0]
        if not n:
            return None
        rest_rate, earth_rate = self._rest_rates()
        if n > self._still.shape[0]:
            self._still = np.zeros(max(n, 2 * self._still.shape[0]), np.uint8)
        still = self._still[:n]
        n_still = self._det.test(rows, rest_rate, still)
        if self._turn is None:
            # the stay's attitude integrator, primed by the stop sample (the state after
            # the segment's last integrated sample)
            self._turn = nav.state.copy()
        st = self._turn
        if n_still == n:
            # the lean path: held; the integrator only keeps time (a held sample's
            # bias-corrected rate is the Earth rate)
            st[T] = rows[-1, ST]
            st[W_PREV] = earth_rate
            return None
        st[Q] = nav.state[Q]  # a re-levelling may have moved it
        held = rows.copy()
        held[still.view(np.bool_), SW] = rest_rate
        out = np.empty((held.shape[0], OUT_COLS))
        strapdown.integrate(
            st, nav.params, nav.bias, held, out, np.zeros(held.shape[0], np.uint8), math.inf
        )
        nav.state[Q] = st[Q]
        return out[:, O_Q]

    def rerun(self, samples: np.ndarray) -> None:
        self._seg_out.append(self.nav.integrate_samples(samples))

    def stop_behind(self, t: float) -> None:
        """Cut the segment back to ``t``: the samples after it were a stay."""
        nav = self.nav
        seg = self._seg_out.view()
        if seg.shape[0] == 0:
            nav.to_stopped(t)
            return
        if t < seg[0, O_T] - EPS_T:
            raise MarkError(f"stop mark at t={t:.3f} s: before the current segment")
        k = min(int(np.searchsorted(seg[:, O_T], t - EPS_T)), seg.shape[0] - 1)
        after = seg[k + 1 :][seg[k + 1 :, O_OK] > 0.5, O_RAW].copy()
        row = seg[k]
        nav.state[Q] = row[O_Q]
        nav.state[V] = row[O_V]
        nav.state[R] = row[O_R]
        ok_rows = seg[: k + 1][seg[: k + 1, O_OK] > 0.5]
        if ok_rows.shape[0]:
            # the integrator's previous sample: the last accepted one up to the stop
            raw = ok_rows[-1, O_RAW]
            nav.state[T] = raw[ST]
            nav.state[F_PREV] = raw[SF] - nav.bias[BA]
            nav.state[W_PREV] = raw[SW] - nav.bias[BG]
        self._seg_out.truncate(k + 1)
        if self._det is not None:
            # the detector's history as it was at the stop sample: its last window
            win = nav.config.samples("detector_window", self._rate)
            kept = ok_rows[-(win - 1) :, O_RAW]
            self._det.reset()
            self._det.history(kept, np.ones(kept.shape[0], np.uint8))
        nav.to_stopped(float(row[O_T]))
        if after.shape[0]:
            nav.rest.append(after)
            if nav.config.detector_turns:
                # the samples after the stop were a stay: its attitude, as if marked
                self._stay_attitude(after)

    def go_behind(self, t: float) -> None:
        self.nav.late_go(t)

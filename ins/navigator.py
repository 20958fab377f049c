"""The streaming navigator: marks, phases and the alignment, with a strategy doing the
rest (``ins.strategies``), fed samples in batches of any size.

Samples are rows (t, ax, ay, az, gx, gy, gz): time on the board's timebase (s),
specific force (m/s^2) and angular rate (rad/s) in the body frame. Marks (stop, go;
``ins.marks``) are times on the same timebase; a mark later than the last sample waits
for the samples to reach it, an earlier one is applied retroactively within the
current segment or stay.

Phases: ``ALIGN`` (the standstill before the first go: leveling), ``MOVING``
(segment n), ``STOPPED`` (the stay after segment n). A stop while aligning (a survey
begun on the move) starts the standstill again there; positions held at the start
while the data moves (or, ``started_moving``, until that stop) are invalid. What a
phase means for the samples (integrated, held, filtered) is the strategy's: the
paper's ZUPT (``stop-and-go``), free inertial (``nonstop``) or the filter and smoother
(``smoother``), chosen by ``NavConfig.strategy``.

Outputs: per sample a state (time, position, velocity, attitude, segment, phase,
validity, flags, 1-sigma where the strategy has one); corrected segments
(``pop_segments``). A sample with NaN/inf or a time that does not advance is
rejected (flagged, held, counted); a time step over ``max_gap`` while moving makes
positions invalid until the next stop. Inconsistent marks raise ``MarkError`` and
change nothing.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from . import strapdown
from .alignment import gravity_from_rest, level, rest_biases
from .attitude import euler_from_quat, level_from_specific_force, quat_from_euler, quat_mul
from .buffers import MEMORY, RowBuffer, Store
from .config import Gravity, NavConfig
from .earth import G0, Earth
from .knownpoints import DEFAULT_SIGMA
from .marks import EPS_T, Mark, MarkError, Phase, mark_kind
from .results import Segment, StateBlock
from .state import O_Q, O_R, O_T, O_V, OUT_COLS, SAMPLE_COLS, SENSORS, SF, ST, SW, Q, R, V
from .strategies import strategy_class
from .strategies.base import Rows

# what a platform aligning cannot show: a rate (rad/s, 10 deg/s: far over any gyro's bias
# at rest), a specific force off gravity (m/s^2, 0.1 g), or shaking (a batch's spread of
# the specific force, m/s^2, 15 mg: over any accelerometer's noise at rest)
MOVING_RATE = math.radians(10.0)
MOVING_FORCE = 1.0
MOVING_SHAKE = 0.15
# s the data may turn or shake before the first go without a word (a go pressed as the
# platform starts); longer, the go was pressed late: what moved is not in the survey
LATE_GO_S = 0.5
#: s: a go found from the data (no go marked, GNSS fixes) is this long before the first
#: sample seen moving (the thresholds above see a start late)
GO_LEAD = 0.5


def fatal_problem(problems: list[str]) -> str | None:
    """The first of a survey's ``problems`` that leaves it without trustworthy
    positions (an alignment too short to level, a survey that never left it although
    its data moves), or None: a command exits 2 with it. (A survey without a go whose
    GNSS fixes are taken goes when it moves: ``Navigator._go_from_motion``.)"""
    for p in problems:
        if (p.startswith("alignment: ") and "align_min" in p) or p.startswith("no go marked"):
            return p
    return None


class Navigator:
    """Streaming strap-down navigator (see the module docstring)."""

    def __init__(
        self,
        config: NavConfig | None = None,
        earth: Earth | None = None,
        rate_hz: float | None = None,
        store: Store = MEMORY,
    ) -> None:
        self.config = cfg = config or NavConfig()
        self.store = store  # where the strategy keeps what grows with a traverse
        # the samples' nominal rate (Hz) when the source knows it; None: from the data
        self.rate_hz = rate_hz
        self.earth = earth or cfg.earth()
        self.params = self.earth.params()
        self.state = strapdown.new_state()
        self.bias = np.zeros(6)
        self.phase = Phase.ALIGN
        self.segment = 0
        self.valid = True
        self.aligned = False
        self.align_failed = False  # the standstill's specific force was not gravity
        self.t_last = -math.inf  # the last accepted sample's time
        self.t_go = 0.0  # the current segment's go
        self._t_first: float | None = None
        self._pending: deque[tuple[Mark, float]] = deque()
        self._expect = Mark.GO  # the kind of the next mark, after the pending ones
        self._t_mark = -math.inf  # the time of the last mark taken (applied or pending)
        self._clean = True
        self.rest = RowBuffer(SAMPLE_COLS)  # accepted raw samples of the current standstill
        self.counts = {"samples": 0, "rejected": 0, "gaps": 0, "marks": 0}
        self.problems: list[str] = []
        self._next_level = -math.inf
        self._cut_at = -1  # the batch row a strategy's ``cut`` starts the next segment at
        # (heading rad clockwise from north, its 1-sigma rad, the window's start t0 s and
        # the velocities at it and at the go, m/s) of an alignment in motion
        # (``_go_from_motion``), None for one at rest
        self.motion_align: tuple[float, float] | None = None
        # motion seen while aligning: its first and last sample times, s (a survey that
        # never has a go and moves is no survey: ``finish`` says so)
        self._align_motion = (math.nan, math.nan)
        self._align_on_move = False  # begun on the move: aligning is invalid to a stop
        self._align_rolled = math.nan  # the first sample aligning that turned or shook, s
        self.strategy = strategy_class(cfg.strategy)(self)
        self._alloc(1024)

    # ------------------------------------------------------------------ buffers
    def _alloc(self, n: int) -> None:
        self._out = np.empty((n, OUT_COLS))
        self._flags = np.zeros(n, np.uint8)
        self._ok = np.zeros(n, np.bool_)
        self._limits = self.config.imu.limits()  # the screen's bounds, |f| and |w|
        self._ok8 = self._ok.view(np.uint8)  # the same bytes, as the compiled screen takes them
        self._tclean = np.empty(n)
        self._segno = np.empty(n, np.int32)
        self._phase = np.empty(n, np.uint8)
        self._valid = np.empty(n, np.bool_)
        self._sig = np.full((n, 2), np.nan)
        # what a strategy's run sees of these: rows i:j of the batch
        self._rows = Rows(self._out, self._flags, self._ok, self._tclean, self._sig, self._valid)

    # ------------------------------------------------------------------ marks
    def mark(self, kind, t: float, ahead: float | None = None) -> None:
        """Mark a stop or a go at time ``t`` (s, sample timebase).

        A mark after the last sample waits for the samples to reach it, and every later
        mark must come after it: ``ahead`` (s) bounds how far, for marks that should be
        "now" (a live daemon's software and GPIO marks: the last sample plus the read
        latency); None lets any time wait (whole-file processing gives every mark before
        the samples; the board's own din marks are exact). A mark before the first
        sample or the previous mark is refused too; a refused mark changes nothing."""
        kind = mark_kind(kind)
        if not math.isfinite(t):
            raise MarkError(f"{kind} mark at t={t}: not a finite time")
        at = f"{kind} mark at t={t:.3f} s" if abs(t) < 1e9 else f"{kind} mark at t={t:.6g} s"
        # a stop while aligning (no go yet): the platform was moving, the standstill starts
        # again there (``restart_standstill``); a toggle's stop, not two stops
        restart = (
            kind == Mark.STOP
            and self._expect == Mark.GO
            and self.phase == Phase.ALIGN
            and not self._pending
        )
        if kind != self._expect and not restart:
            what = "go without a stop" if kind == Mark.GO else "stop without a go (two stops?)"
            raise MarkError(f"{at}: {what}")
        if self._t_first is not None and t < self._t_first - EPS_T:
            raise MarkError(f"{at}: before the first sample")
        if ahead is not None and t > self.t_last + ahead:
            if self.t_last == -math.inf:
                raise MarkError(f"{at}: no sample yet")
            raise MarkError(
                f"{at}: {t - self.t_last:.6g} s after the last sample "
                f"({self.t_last:.3f} s); at most {ahead:g} s ahead"
            )
        last_pending = self._pending[-1][1] if self._pending else -math.inf
        if t < max(last_pending, self._t_mark) - EPS_T:
            raise MarkError(f"{at}: before the previous mark")
        if t > self.t_last or self._pending:
            self._pending.append((kind, t))
        elif restart:
            self.restart_standstill(t)
        elif kind == Mark.STOP:
            self.strategy.stop_behind(t)
        elif self.phase == Phase.ALIGN:
            self.late_go(t)
        else:
            self.strategy.go_behind(t)
        self._expect = Mark.STOP if kind == Mark.GO else Mark.GO
        self._t_mark = t
        self.counts["marks"] += 1

    def started_moving(self) -> None:
        """The survey begins on the move (a toggle button's last press, in the survey
        before, was a go): the positions held while aligning are invalid until a stop
        starts the standstill (``restart_standstill``)."""
        self._align_on_move = True

    @property
    def aligning_on_the_move(self) -> bool:
        """Begun on the move (``started_moving``) and waiting still for the stop that
        starts the standstill: the survey has the platform moving."""
        return self.phase == Phase.ALIGN and self._align_on_move

    def restart_standstill(self, t: float) -> None:
        """A stop while aligning (a survey begun on the move: ``insd survey new`` while
        rolling, a toggle's stop): the samples before ``t`` are no standstill, and the
        motion seen in them no longer counts; the alignment's standstill starts at
        ``t``."""
        rest = self.rest.view()
        k = int(np.searchsorted(rest[:, ST], t - EPS_T))
        if k:
            self.rest.drop_front(k)
        self._align_motion = (math.nan, math.nan)
        self._align_on_move = False
        self._align_rolled = math.nan
        self._next_level = -math.inf

    def late_go(self, t: float) -> None:
        """A go behind the last sample, at rest: the standstill's samples from the
        go on are run again as moving (their real-time states were given as resting;
        the aligning navigator's, and a strategy's that ``holds_at_rest``)."""
        rest = self.rest.view()
        if rest.shape[0] == 0 or t < rest[0, ST] - EPS_T:
            raise MarkError(f"go mark at t={t:.3f} s: before the current stay")
        j = int(np.searchsorted(rest[:, ST], t - EPS_T))
        again = rest[j:].copy()
        self.rest.truncate(j)
        self.to_moving(float(again[0, ST]) if again.shape[0] else t)
        if again.shape[0]:
            self.strategy.rerun(again)

    # ------------------------------------------------------------------ samples
    def process(self, samples: np.ndarray) -> StateBlock:
        """Feed a batch (n, 7) of samples; returns their states."""
        samples = np.ascontiguousarray(samples, dtype=np.float64)
        if samples.ndim != 2 or samples.shape[1] != SAMPLE_COLS:
            raise ValueError(f"samples: expected shape (n, 7), got {samples.shape}")
        n = samples.shape[0]
        if n > self._out.shape[0]:
            self._alloc(max(n, 2 * self._out.shape[0]))
        ok, tclean = self._ok[:n], self._tclean[:n]
        if strapdown.beyond(samples, self._limits):
            # beyond the IMU's range (or absurd, 1e308): no reading, rejected like a NaN
            over = (np.abs(samples[:, SENSORS]) > self._limits).any(axis=1)
            samples = samples.copy()
            samples[over, SENSORS] = np.nan
        t_before = self.t_last
        self.t_last, nbad = strapdown.screen(samples, self.t_last, tclean, self._ok8[:n])
        self._clean = nbad == 0
        self._rows.batch, self._rows.clean = samples, self._clean
        if self._t_first is None and self.t_last > t_before:
            self._start(float(samples[int(np.argmax(ok)), ST]))
        self.counts["samples"] += n
        i = 0
        while i < n:
            j, kind = n, None
            if self._pending and tclean[n - 1] >= self._pending[0][1] - EPS_T:
                kind, tm = self._pending[0]
                idx = i + int(np.searchsorted(tclean[i:n], tm - EPS_T))
                j = idx + 1 if kind == Mark.STOP else idx
            self._run(samples, i, j)
            if kind is not None:
                self._pending.popleft()
                t_mark = float(tclean[idx])
                if kind == Mark.STOP and self.phase == Phase.ALIGN:
                    self.restart_standstill(t_mark)
                elif kind == Mark.STOP:
                    self.to_stopped(t_mark)
                    if self.strategy.holds_at_rest:
                        # the stop sample is where the trailer stands: show it corrected
                        self._out[idx, O_R] = self.state[R]
                        self._out[idx, O_V] = 0.0
                        self._phase[idx] = Phase.STOPPED
                else:
                    self.to_moving(t_mark)
            i = j
        if (
            self.phase == Phase.ALIGN
            and self.counts.get("gnss_used")
            and not math.isnan(self._align_motion[0])
            and not self._pending
        ):
            self._go_from_motion()
        out = self._out
        return StateBlock(
            out[:n, O_T],
            out[:n, O_R],
            out[:n, O_V],
            out[:n, O_Q],
            self._segno[:n],
            self._phase[:n],
            self._valid[:n],
            self._flags[:n],
            self._sig[:n, 0],
            self._sig[:n, 1],
        )

    def _start(self, t0: float) -> None:
        self._t_first = t0
        early = [(k, tm) for k, tm in self._pending if tm < t0 - EPS_T]
        if early:
            # The sequence no longer fits the data; drop it loudly rather than guess.
            kind, tm = early[0]
            self.problems.append(
                f"{kind} mark at t={tm:.3f} s is before the first sample ({t0:.3f} s): "
                f"{len(self._pending)} pending mark(s) dropped"
            )
            self._pending.clear()
            self._expect, self._t_mark = Mark.GO, -math.inf
        a = self.config.align_seconds
        if a is not None and not self._pending and self._expect == Mark.GO:
            self._pending.append((Mark.GO, t0 + a))
            self._expect, self._t_mark = Mark.STOP, t0 + a

    def _run(self, samples: np.ndarray, i: int, j: int) -> None:
        if j <= i:
            return
        rows = self._rows
        rows.i, rows.j = i, j
        if self.phase == Phase.ALIGN:
            self.hold(rows)
            self._sig[i:j] = np.nan
            self._segno[i:j] = self.segment
        else:
            seg = self.segment
            self._cut_at = -1
            self.strategy.run(rows)
            self._segno[i:j] = seg
            if self.segment != seg:  # the strategy cut the segment (``cut``)
                self._segno[max(self._cut_at, i) : j] = self.segment
        self._phase[i:j] = self.phase

    # --- what a strategy does with rows (ins.strategies.base): hold them, or integrate
    def hold(self, rows: Rows) -> None:
        """Rows at rest: the state held (position, velocity, attitude), the accepted
        samples kept in ``rest``, the validity as it is."""
        i, j = rows.i, rows.j
        samples = rows.batch
        ok = self._ok[i:j]
        out = self._out[i:j]
        out[:, O_T] = self._tclean[i:j]
        out[:, O_R] = self.state[R]
        out[:, O_V] = 0.0
        out[:, O_Q] = self.state[Q]
        if self._clean or ok.all():
            self.rest.append(samples[i:j])
            self._flags[i:j] = 0
        else:
            self.rest.append(samples[i:j][ok])
            self._flags[i:j] = np.where(ok, 0, strapdown.FLAG_REJECTED)
            self.counts["rejected"] += int((~ok).sum())
        self._trim_rest()
        if self.phase == Phase.ALIGN:
            self._watch_align_motion(samples[i:j], ok)
        if self.phase == Phase.ALIGN and self.rest.n and self._tclean[j - 1] >= self._next_level:
            # a provisional leveling, refreshed once a second, for the live display
            self._next_level = self._tclean[j - 1] + 1.0
            self.state[Q] = level(
                self.rest.view()[:, SF].mean(axis=0), math.radians(self.config.heading)
            )
            out[:, O_Q] = self.state[Q]
        self._valid[i:j] = self.valid
        if self.phase == Phase.ALIGN and self._align_on_move:
            self._valid[i:j] = False
        elif self.phase == Phase.ALIGN and not math.isnan(self._align_rolled):
            # held at the start while the data moves: not where the platform is
            self._valid[i:j] &= self._tclean[i:j] < self._align_rolled

    def integrate(self, rows: Rows) -> None:
        """Rows integrated by the strap-down kernel (``state``, ``bias``); the flagged
        samples counted and the validity written (``account``)."""
        i, j = rows.i, rows.j
        flags = self._flags[i:j]
        nflag = strapdown.integrate(
            self.state,
            self.params,
            self.bias,
            rows.batch[i:j],
            self._out[i:j],
            flags,
            self.config.max_gap,
        )
        if nflag:
            self.account(flags, nflag, self._valid[i:j])
        else:  # account's common case, without its call (a sample a call at 500 Hz)
            self._valid[i:j] = self.valid

    def integrate_samples(self, samples: np.ndarray) -> np.ndarray:
        """``samples`` (n, 7) outside the batch (a late go's, given as resting before)
        integrated by the strap-down kernel: their rows (n, OUT_COLS); the flagged ones
        counted, the validity left as it is."""
        n = samples.shape[0]
        out, flags = np.empty((n, OUT_COLS)), np.zeros(n, np.uint8)
        nflag = strapdown.integrate(
            self.state, self.params, self.bias, samples, out, flags, self.config.max_gap
        )
        if nflag:
            self._count(flags, nflag)
        return out

    def account(self, flags: np.ndarray, nflag: int, valid: np.ndarray) -> None:
        """Rows integrated with ``nflag`` of their ``flags`` set (``ins.strapdown``
        FLAG_*): the rejected samples and the gaps counted, and their validity written
        into ``valid``: a time step over ``max_gap`` makes the positions from it on
        invalid until the next stop."""
        if not nflag:
            valid[:] = self.valid
            return
        gaps = self._count(flags, nflag)
        if gaps and self.valid:
            self.valid = False
            valid[:] = np.cumsum(flags & strapdown.FLAG_GAP) == 0
        else:
            valid[:] = self.valid

    def _count(self, flags: np.ndarray, nflag: int) -> int:
        """Count ``nflag`` flagged samples, rejected or gaps; returns the gaps."""
        gaps = int(np.count_nonzero(flags & strapdown.FLAG_GAP))
        self.counts["gaps"] += gaps
        self.counts["rejected"] += nflag - gaps
        return gaps

    def _trim_rest(self) -> None:
        rest = self.rest.view()
        keep = self.config.max_rest_buffer
        if rest.shape[0] > 1 and rest[-1, ST] - rest[0, ST] > 2 * keep:
            self.rest.drop_front(int(np.searchsorted(rest[:, ST], rest[-1, ST] - keep)))

    # ------------------------------------------------------------------ transitions
    def to_moving(self, t_go: float) -> None:
        """The phase changes to moving at ``t_go`` (a go mark's sample): the alignment
        at the first, the strategy's ``begin`` or ``go``, the next segment."""
        rest = self.rest.view()
        if self.phase == Phase.ALIGN:
            self._check_late_go(rest, t_go)
            self._align(rest, t_go)
            self.strategy.begin(rest, t_go)
        else:
            self.strategy.go(rest, t_go)
        self.rest.clear()
        self.phase = Phase.MOVING
        self.segment += 1
        self.t_go = t_go

    def _check_late_go(self, rest: np.ndarray, t_go: float) -> None:
        """The first go: a problem noted when the stationarity detector saw the standstill's
        last ``LATE_GO_S`` or more move (a go pressed late: a fake board's trailer keeps
        its own timetable, a crew watching the page presses after it rolled)."""
        if rest.shape[0] < 2:
            return
        from .stationarity import rest_scale, stationary_stat, threshold

        cfg = self.config
        rate = self.rate_hz or self.sample_rate()
        # the threshold as the filter takes it, its noise measured on the standstill's
        # first half (a late go moves its end)
        gamma = threshold(cfg, rate, rest_scale(rest[: rest.shape[0] // 2], cfg, rate))
        still = stationary_stat(rest, cfg, rate) < gamma
        k = int(np.flatnonzero(still)[-1]) if still.any() else 0
        moved = t_go - float(rest[k, ST])
        if moved >= LATE_GO_S:
            self.problems.append(
                f"alignment: the data moves from t={float(rest[k, ST]):.3f} s, {moved:.2f} s "
                f"before the go at t={t_go:.3f} s (the go pressed late?): what moved before "
                "it is not in the survey, and the leveling took it in"
            )

    def to_stopped(self, t_stop: float) -> None:
        """The phase changes to stopped at ``t_stop`` (a stop mark's sample): the
        strategy's ``stop``."""
        self.strategy.stop(t_stop)
        self.phase = Phase.STOPPED

    def _align(self, rest: np.ndarray, t_go: float = math.nan) -> None:
        cfg = self.config
        self.align_failed = False
        n = rest.shape[0]
        span = float(rest[-1, ST] - rest[0, ST]) if n > 1 else 0.0
        seconds = span * n / (n - 1) if n > 1 else 0.0  # n samples of a period each
        moving = self.motion_align is not None
        if n == 0 or (not moving and cfg.align_min > 0 and (n < 2 or seconds < cfg.align_min)):
            # too few samples to level and to know the biases by: navigated, but flagged
            self.problems.append(
                f"alignment: {seconds:.2f} s of standstill ({n} samples) before the go at "
                f"t={t_go:.3f} s, under align_min ({cfg.align_min:g} s): positions invalid"
            )
            self.align_failed, self.valid = True, False
            if n == 0:
                self.aligned = False
                return
        if moving:
            f_mean = self._moving_level_force(rest)
        else:
            f_mean = rest[:, SF].mean(axis=0)
        fn = float(np.linalg.norm(f_mean))
        # an alignment whose |f| is not within half of standard gravity fails
        if not 0.5 * G0 < fn < 1.5 * G0:
            # no level and no |g| from this: flag the survey rather than navigate on it
            self.problems.append(
                f"alignment: the specific force at rest is {fn:.3f} m/s^2, not gravity "
                "(accelerometers dead, unpowered or miscalibrated?): positions invalid"
            )
            self.aligned, self.align_failed, self.valid = False, True, False
            return
        q = level(f_mean, self.motion_align[0] if moving else math.radians(cfg.heading))
        if cfg.gravity == Gravity.MEASURED:
            self.earth = self.earth.with_g0(gravity_from_rest(f_mean))
            self.params = self.earth.params()
        self.state[Q] = q
        self.bias = (
            rest_biases(rest, q, self.earth, self.state[R])
            if cfg.bias_correction and not moving
            else np.zeros(6)
        )
        self.aligned = True

    def _moving_level_force(self, rest: np.ndarray) -> np.ndarray:
        """The mean specific force of an alignment in motion's window (from the first
        aligning fix with a velocity to the go) less its kinematic acceleration, the
        fixes' change of velocity over it, in body axes by the track's heading (level to
        first order): what is left is gravity to level on."""
        heading, _, t0, v0, v1 = self.motion_align
        k = int(np.searchsorted(rest[:, ST], t0))
        win = rest[k:] if rest.shape[0] - k > 1 else rest
        span = float(win[-1, ST] - win[0, ST]) if win.shape[0] > 1 else 0.0
        f = win[:, SF].mean(axis=0)
        if span <= 0.0:
            return f
        a = (v1 - v0) / span  # fixed frame: X north, Y west, Z up
        c, s = math.cos(heading), math.sin(heading)
        # body x forward (cos, -sin, 0), y left (sin, cos, 0), z up
        return f - np.array([a[0] * c - a[1] * s, a[0] * s + a[1] * c, a[2]])

    def relevel(self, min_seconds: float = 0.5) -> bool:
        """Re-level the attitude (roll, pitch; yaw kept) from the standstill so far.

        Only at rest (aligning, or stopped with a strategy that holds its stays) with
        at least ``min_seconds`` of accepted samples; returns whether it was done
        (``relevel_refusal`` says why not).
        """
        if self.relevel_refusal(min_seconds):
            return False
        rest = self.rest.view()
        roll, pitch = level_from_specific_force(rest[:, SF].mean(axis=0))
        yaw = float(euler_from_quat(self.state[Q])[2])
        # Level against the local vertical, which away from the origin is tilted
        # by about d/R from the fixed frame's Z: turn Z onto it.
        up = -self.earth.gravity(self.state[R])
        up /= np.linalg.norm(up)
        tilt = np.array([1.0 + up[2], -up[1], up[0], 0.0])  # half-way quaternion Z -> up
        tilt /= np.linalg.norm(tilt)
        self.state[Q] = quat_mul(tilt, quat_from_euler(roll, pitch, yaw))
        return True

    def relevel_refusal(self, min_seconds: float = 0.5) -> str:
        """Why ``relevel`` would not re-level now ('' if it would)."""
        if self.phase == Phase.MOVING:
            return "moving: re-level at rest (aligning, or stopped)"
        if self.phase == Phase.STOPPED and not self.strategy.holds_at_rest:
            return (
                f"strategy '{self.strategy.name}' levels the attitude itself at every "
                "stop (its zero-velocity updates observe the tilt; its gyros followed "
                "the trailer set down): nothing to re-level; re-level while aligning, "
                "or at the stops of strategy 'stop-and-go'"
            )
        rest = self.rest.view()
        span = float(rest[-1, ST] - rest[0, ST]) if rest.shape[0] > 1 else 0.0
        if span < min_seconds:
            return (
                f"not at rest long enough: {span:.2f} s of standstill so far, at least "
                f"{min_seconds:g} s"
            )
        return ""

    # ------------------------------------------------------------------ strategy's
    def known_point(self, r, sigma=DEFAULT_SIGMA) -> None:
        """The platform stands on a point of known coordinates ``r`` (m, fixed frame)
        with 1-sigma ``sigma`` (m): a position update of strategies that take them
        (``smoother``); ValueError otherwise."""
        self.strategy.known_point(r, sigma)

    def same_as(self, stop: int) -> tuple[np.ndarray, np.ndarray]:
        """A loop closure: the platform stands where it stood at stop ``stop`` (the stay
        after segment ``stop``): the stop's coordinates and 1-sigma per axis taken for
        it ((3,) m each, fixed frame); ValueError for a strategy that takes no position
        updates, or a stop not yet made."""
        return self.strategy.same_as(stop)

    def gnss_fix(
        self, t: float, r, sigma, v=None, *, sigma_vel=None, lever_arm, gate: float
    ) -> str:
        """A GNSS fix of the antenna at ``t`` (s, at or before the last sample): ``r``
        (3,) m in the fixed frame (``r[2]`` NaN: 2-D), 1-sigma ``sigma`` (3,) m, velocity
        ``v`` (3,) m/s or None (NaN components not measured) and ``sigma_vel``,
        ``lever_arm`` (3,) m the antenna in the body frame, ``gate`` the innovation
        gate's chi-square (3 dof). Returns "used", "gated", "ignored" (the strategy takes
        no fixes) or "late" (``daq.daemon.gnss.GnssAiding``)."""
        verdict = self.strategy.gnss_fix(
            t, r, sigma, v, sigma_vel=sigma_vel, lever_arm=lever_arm, gate=gate
        )
        if verdict == "used":
            self.counts["gnss_used"] = self.counts.get("gnss_used", 0) + 1
        return verdict

    def _go_from_motion(self) -> None:
        """No go marked, the data moving and GNSS fixes taken while aligning: the
        survey goes at the motion's start (``GO_LEAD`` s before the first sample seen
        moving), as a late go mark would, and a note says so. Stops are not needed
        where fixes come; a mark still may be given after (a stop)."""
        rest = self.rest.view()
        if not rest.shape[0]:
            return
        first = self._align_motion[0]
        t = float(max(first - GO_LEAD, rest[0, ST]))
        still = t - float(rest[0, ST])
        if self.config.align_min > 0 and still < self.config.align_min:
            # no standstill to align on: in motion, at a fix whose track gives the heading
            track = getattr(self.strategy, "gnss_track", lambda t: None)(float(rest[0, ST]))
            if track is None:
                return  # not yet: the fixes' speed must allow it
            t, heading, sigma, t0, v0, v1 = track
            if t <= t0 or t < float(rest[0, ST]):
                return
            self.problems.append(
                f"alignment in motion at t={t:.3f} s: no standstill ({still:.2f} s before "
                f"the motion from t={first:.3f} s); levelled from the accelerometers, "
                f"heading {math.degrees(heading) % 360.0:.2f} deg from the GNSS track "
                f"(1-sigma {math.degrees(sigma):.2f} deg), no biases from rest"
            )
            self.motion_align = (heading, sigma, t0, np.asarray(v0), np.asarray(v1))
        else:
            self.problems.append(
                f"go at t={t:.3f} s from the data: no go marked, the "
                f"platform moves from t={first:.3f} s and GNSS fixes are "
                "taken"
            )
        self.late_go(t)
        self._expect, self._t_mark = Mark.STOP, t

    @property
    def align_moving(self) -> bool:
        """Aligning, and the data has shown motion already (a survey that may go in
        motion: ``_go_from_motion``)."""
        return self.phase == Phase.ALIGN and not math.isnan(self._align_motion[0])

    def cut(self, k: int) -> None:
        """Moving on, the rows being run from row ``k`` on (``Rows``: from ``i + k``) are
        the next segment (a strategy's bounded span without a stop)."""
        self._cut_at = self._rows.i + k
        self.segment += 1
        self.t_go = self.t_last

    def _watch_align_motion(self, samples: np.ndarray, ok: np.ndarray) -> None:
        """Note when samples while aligning show motion: a rate over ``MOVING_RATE``, a
        specific force off gravity by more than ``MOVING_FORCE``, or a batch shaking
        beyond ``MOVING_SHAKE`` (no platform stands like that; a car driving, a walker
        does)."""
        s = samples if ok.all() else samples[ok]
        if not s.shape[0]:
            return
        w = np.abs(s[:, SW]).max(axis=1)
        fn = np.sqrt(np.square(s[:, SF]).sum(axis=1))
        # turning or shaking: the platform moves (a force off gravity may be a dead sensor)
        rolled = w > MOVING_RATE
        if s.shape[0] > 1 and float(s[:, SF].std(axis=0).max()) > MOVING_SHAKE:
            rolled[:] = True
        moving = rolled | (np.abs(fn - self.earth.gamma0) > MOVING_FORCE)
        if moving.any():
            t = s[moving, ST]
            first = self._align_motion[0]
            self._align_motion = (float(t[0]) if math.isnan(first) else first, float(t[-1]))
        if math.isnan(self._align_rolled) and rolled.any():
            self._align_rolled = float(s[rolled, ST][0])

    #: s of motion after the last go, not closed by a stop, beyond which the end is said
    OPEN_END_S = 30.0

    def finish(self) -> None:
        """The survey is over: the strategy publishes what is not yet. A survey that
        never left its alignment although its data moves is said to be none."""
        a, b = self._align_motion
        if self.phase == Phase.ALIGN and not math.isnan(a):
            self.problems.append(
                f"no go marked: the data moves from t={a:.3f} s to {b:.3f} s ({b - a:.1f} "
                "s) but the survey never left its alignment, no position was navigated: "
                "mark the stops and goes, use --marks auto, or give GNSS"
            )
        open_s = self.t_last - self.t_go
        aided = self.counts.get("gnss_used", 0) > 0  # the fixes bound what no stop closed
        if self.phase == Phase.MOVING and open_s > self.OPEN_END_S and not aided:
            self.problems.append(
                f"the survey ends moving: no stop after the go at t={self.t_go:.3f} s, its "
                f"last {open_s:.1f} s were never closed by a stop (free-inertial error)"
            )
        self.strategy.finish()

    def pop_segments(self) -> list[Segment]:
        """Corrected segments completed since the last call."""
        return self.strategy.pop_segments()

    # ------------------------------------------------------------------ results
    def sample_rate(self) -> float:
        """The samples' rate so far (Hz, accepted and rejected alike), 0 before two."""
        span = self.t_last - (self._t_first if self._t_first is not None else math.inf)
        return (self.counts["samples"] - 1) / span if span > 0 else 0.0

    def pending_marks(self) -> list[tuple[Mark, float]]:
        return list(self._pending)

    @property
    def expected_mark(self) -> Mark:
        """The kind the next mark must be (after the pending ones): go when aligning or
        stopped, stop when moving."""
        return self._expect

    @property
    def position(self) -> np.ndarray:
        return self.state[R].copy()

    @property
    def velocity(self) -> np.ndarray:
        return self.state[V].copy()

    @property
    def quaternion(self) -> np.ndarray:
        return self.state[Q].copy()


def make_navigator(
    config: NavConfig | None = None,
    earth: Earth | None = None,
    rate_hz: float | None = None,
    store: Store = MEMORY,
) -> Navigator:
    """The navigator for ``config`` (its strategy from ``config.strategy``); ``rate_hz``
    the samples' nominal rate where the source knows it (else measured from them);
    ``store``: where the smoother's records lie (``ins.buffers.Store``)."""
    return Navigator(config, earth, rate_hz, store)

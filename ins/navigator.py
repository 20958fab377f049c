"""The streaming navigator: alignment, strap-down integration, stop-and-go ZUPT and
bias correction, fed samples in batches of any size.

Samples are rows (t, ax, ay, az, gx, gy, gz): time in the board's timebase (s),
specific force (m/s^2) and angular rate (rad/s) in the body frame. Marks ("stop",
"go") are times in the same timebase. A mark takes effect on the first sample at or
after its time (the sample where the button input changed): a stop sample is the
last one integrated in its segment, a go sample the first.

Phases: ``ALIGN`` (standstill before the first go: leveling), ``MOVING`` (segment n,
integrating), ``STOPPED`` (the stay after segment n: velocity held at zero, attitude
held, samples kept for the bias estimate). With the ``nonstop`` strategy the
integration never pauses and no correction is made: marks only set the phase.

Outputs: per sample a state (time, position, velocity, attitude, segment, phase,
validity, flags); at each stop the ZUPT-corrected segment (``pop_segments``).
A sample with NaN/inf or a time that does not advance is rejected (flagged, held,
counted); a time step over ``max_gap`` while moving makes positions invalid until
the next stop. Inconsistent marks raise ``MarkError`` and change nothing.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from . import strapdown
from .alignment import gravity_from_rest, level, rest_biases
from .attitude import euler_from_quat, level_from_specific_force, quat_from_euler, quat_mul
from .buffers import RowBuffer
from .earth import Earth
from .imunoise import ImuNoise
from .zupt import correct_segment

ALIGN, MOVING, STOPPED = 0, 1, 2
PHASE_NAMES = ("align", "moving", "stopped")
STRATEGIES = ("nonstop", "stop-and-go", "smoother")
GRAVITY_SOURCES = ("measured", "normal")
EPS_T = 1e-9  # s: a mark at a sample's time belongs to that sample
G_NOMINAL = 9.80665  # m/s^2: an alignment whose |f| is not within half of it fails


class MarkError(ValueError):
    """A stop/go mark that contradicts the survey so far; the navigator ignores it."""


@dataclass(frozen=True)
class NavConfig:
    """What the navigator needs to know. Angles in degrees, as configured.

    strategy: "stop-and-go" (the paper's ZUPT) or "nonstop" (free inertial).
    bias_correction: estimate sensor biases at rest (the whole alignment standstill
        before the first go, the last ``bias_window`` seconds before each later go)
        and subtract them during the next segment.
    gravity: "measured" (|g| from the alignment standstill, absorbing the vertical
        accelerometer's bias and scale error) or "normal" (the normal-gravity formula).
    align_seconds: if set, the survey starts this long after the first sample even
        without a go mark (for data with no button).
    max_gap: a step longer than this while moving (s) invalidates positions.
    max_rest_buffer: seconds of standstill kept for alignment and retroactive marks.

    Strategy "smoother" only (see ``ins.smoothnav``): ``noise`` the sensors' noise
    model, from which the filter's process and measurement noise follow;
    ``epoch_samples`` samples per filter epoch; ``zupt_sigma`` (m/s) of a
    zero-velocity update; ``settle`` s of zero-velocity updates in a stay before its
    segment is smoothed and published; ``detector_window`` (samples) and
    ``detector_threshold`` (in units of the sensor model's noise variance, about 6
    at rest) of the stationarity detector; ``heading_sigma`` (deg) of the initial
    heading; ``nhc``: the non-holonomic constraint of a wheeled trailer while moving
    (body-frame lateral and vertical velocity zero, 1-sigma ``nhc_sigma`` m/s, once
    per epoch; see ``ins.eskf``; on by default: lower eps_h at 10-50 m stops in
    ``insd experiment smoother``, NEES no worse); ``refine_marks``: move button marks to
    where the data says motion ended or began (whole-survey processing);
    ``max_history`` s of filter epochs kept for re-smoothing after a known point (a
    closure spreads back to the previous known point, the start, or this far; 1.6 kB
    per epoch and 64 B per sample, 36 MB for the default 300 s at 50 Hz epochs).
    """

    strategy: str = "stop-and-go"
    bias_correction: bool = True
    bias_window: float = 1.0
    gravity: str = "measured"
    heading: float = 0.0
    latitude: float = 35.7
    height: float = 0.0
    declination: float = 0.0
    align_seconds: float | None = None
    max_gap: float = 0.02
    max_rest_buffer: float = 60.0
    noise: ImuNoise = field(default_factory=ImuNoise)
    epoch_samples: int = 10
    zupt_sigma: float = 0.005
    settle: float = 1.0
    detector_window: int = 25
    detector_threshold: float = 30.0
    heading_sigma: float = 0.05
    nhc: bool = True
    nhc_sigma: float = 0.05
    refine_marks: bool = True
    max_history: float = 300.0

    def __post_init__(self) -> None:
        if self.strategy not in STRATEGIES:
            raise ValueError(f"strategy: {self.strategy!r} is not one of {STRATEGIES}")
        if self.gravity not in GRAVITY_SOURCES:
            raise ValueError(f"gravity: {self.gravity!r} is not one of {GRAVITY_SOURCES}")
        if not self.bias_window > 0:
            raise ValueError("bias_window: must be > 0 s")
        if not -90.0 <= self.latitude <= 90.0:
            raise ValueError("latitude: must be within [-90, 90] degrees")
        if self.align_seconds is not None and not self.align_seconds > 0:
            raise ValueError("align_seconds: must be > 0 s")
        if not self.max_gap > 0:
            raise ValueError("max_gap: must be > 0 s")
        if not 1 <= self.epoch_samples <= 1000:
            raise ValueError("epoch_samples: must be within [1, 1000]")
        if not 2 <= self.detector_window <= 256:
            raise ValueError("detector_window: must be within [2, 256] samples")
        if not (self.zupt_sigma > 0 and self.settle >= 0 and self.detector_threshold > 0):
            raise ValueError("zupt_sigma, detector_threshold: must be > 0; settle >= 0")
        if not self.nhc_sigma > 0:
            raise ValueError("nhc_sigma: must be > 0 m/s")

    def earth(self) -> Earth:
        return Earth(math.radians(self.latitude), self.height, math.radians(self.declination))


@dataclass
class StateBlock:
    """Per-sample states of one batch. Arrays are views into the navigator's
    buffers, valid until its next call: copy what you keep."""

    t: np.ndarray  # (n,) s
    pos: np.ndarray  # (n, 3) m, fixed frame (X north, Y west, Z up)
    vel: np.ndarray  # (n, 3) m/s, fixed frame
    quat: np.ndarray  # (n, 4) body to fixed
    segment: np.ndarray  # (n,) int32: 0 while aligning, n in segment n and its stay
    phase: np.ndarray  # (n,) uint8: ALIGN, MOVING, STOPPED
    valid: np.ndarray  # (n,) bool: False after a gap while moving, until the next stop
    flags: np.ndarray  # (n,) uint8: strapdown.FLAG_* bits
    sigma_h: np.ndarray | None = None  # (n,) m, 1-sigma horizontal (sqrt of the XY variances)
    sigma_v: np.ndarray | None = None  # (n,) m, 1-sigma vertical; NaN: no covariance

    def __post_init__(self) -> None:
        if self.sigma_h is None:
            self.sigma_h = np.full(self.t.shape[0], np.nan)
        if self.sigma_v is None:
            self.sigma_v = np.full(self.t.shape[0], np.nan)

    def __len__(self) -> int:
        return self.t.shape[0]

    @property
    def moving(self) -> np.ndarray:
        return self.phase == MOVING

    def euler(self) -> np.ndarray:
        """(n, 3) roll, pitch, yaw in rad (see ins.attitude for the convention)."""
        return euler_from_quat(self.quat)

    def copy(self) -> StateBlock:
        return StateBlock(*(np.array(getattr(self, f)) for f in self.__dataclass_fields__))


@dataclass
class Segment:
    """One segment [t_go, t_stop] after the ZUPT: corrected positions and velocities
    (fixed frame) and the drift v_n that was removed."""

    index: int
    t_go: float
    t_stop: float
    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    v_drift: np.ndarray
    bias: np.ndarray = field(default_factory=lambda: np.zeros(6))
    valid: bool = True
    sigma_h: np.ndarray | None = None  # (m,) m, smoothed 1-sigma horizontal ("smoother")
    sigma_v: np.ndarray | None = None  # (m,) m, smoothed 1-sigma vertical
    cov: np.ndarray | None = None  # (m, 3, 3) m^2, smoothed position covariance


class Navigator:
    """Streaming strap-down navigator (see the module docstring)."""

    def __init__(self, config: NavConfig | None = None, earth: Earth | None = None) -> None:
        self.config = cfg = config or NavConfig()
        self.earth = earth or cfg.earth()
        self._params = self.earth.params()
        self._state = strapdown.new_state()
        self.bias = np.zeros(6)
        self.phase = ALIGN
        self.segment = 0
        self.valid = True
        self.aligned = False
        self.align_failed = False  # the standstill's specific force was not gravity
        self._t_last = -math.inf
        self._t_first: float | None = None
        self._pending: deque[tuple[str, float]] = deque()
        self._expect = "go"  # the kind of the next mark, after the pending ones
        self._clean = True
        self._rest = RowBuffer(7)  # accepted raw samples of the current standstill
        # states of the current segment, with their raw samples (strapdown.OUT_COLS)
        self._seg_out = RowBuffer(strapdown.OUT_COLS)
        self._segments: list[Segment] = []
        self._t_go = 0.0
        self.counts = {"samples": 0, "rejected": 0, "gaps": 0, "marks": 0}
        self.problems: list[str] = []
        self._next_level = -math.inf
        self._alloc(1024)

    # ------------------------------------------------------------------ buffers
    def _alloc(self, n: int) -> None:
        self._out = np.empty((n, strapdown.OUT_COLS))
        self._flags = np.zeros(n, np.uint8)
        self._ok = np.zeros(n, np.bool_)
        self._tclean = np.empty(n)
        self._segno = np.empty(n, np.int32)
        self._phase = np.empty(n, np.uint8)
        self._valid = np.empty(n, np.bool_)
        self._sig = np.full((n, 2), np.nan)

    # ------------------------------------------------------------------ marks
    def mark(self, kind: str, t: float) -> None:
        """Mark a stop or a go at time ``t`` (s, sample timebase).

        A mark later than the last sample waits for the samples to reach it; an
        earlier one is applied retroactively within the current segment or stay.
        """
        if kind not in ("stop", "go"):
            raise MarkError(f"mark kind {kind!r}: expected 'stop' or 'go'")
        if not math.isfinite(t):
            raise MarkError(f"{kind} mark at t={t}: not a finite time")
        if kind != self._expect:
            what = "go without a stop" if kind == "go" else "stop without a go (two stops?)"
            raise MarkError(f"{kind} mark at t={t:.3f} s: {what}")
        if self._t_first is not None and t < self._t_first - EPS_T:
            raise MarkError(f"{kind} mark at t={t:.3f} s: before the first sample")
        last_pending = self._pending[-1][1] if self._pending else -math.inf
        if t < last_pending:
            raise MarkError(f"{kind} mark at t={t:.3f} s: before the previous mark")
        if t > self._t_last or self._pending:
            self._pending.append((kind, t))
        else:
            self._retro(kind, t)
        self._expect = "stop" if kind == "go" else "go"
        self.counts["marks"] += 1

    def _retro(self, kind: str, t: float) -> None:
        """Apply a mark whose time is already behind the last sample."""
        if kind == "stop":
            seg = self._seg_out.view()
            k = int(np.searchsorted(seg[:, 0], t - EPS_T)) if seg.shape[0] else 0
            if self.config.strategy == "nonstop" or seg.shape[0] == 0:
                self._to_stopped(t)
                return
            if t < seg[0, 0] - EPS_T:
                raise MarkError(f"stop mark at t={t:.3f} s: before the current segment")
            k = min(k, seg.shape[0] - 1)
            after = seg[k + 1 :][seg[k + 1 :, 11] > 0.5, 12:19].copy()
            row = seg[k]
            self._state[0:4] = row[7:11]
            self._state[4:7] = row[4:7]
            self._state[7:10] = row[1:4]
            self._seg_out.truncate(k + 1)
            self._to_stopped(float(row[0]))
            if after.shape[0]:
                self._rest.append(after)
        else:
            if self.phase == MOVING or (self.config.strategy == "nonstop" and self.phase != ALIGN):
                self._to_moving(t)
                return
            self._late_go(t)

    def _late_go(self, t: float) -> None:
        """A go behind the last sample, at rest: the standstill's samples from the
        go on are run again as moving (their real-time states were given as resting)."""
        rest = self._rest.view()
        if rest.shape[0] == 0 or t < rest[0, 0] - EPS_T:
            raise MarkError(f"go mark at t={t:.3f} s: before the current stay")
        j = int(np.searchsorted(rest[:, 0], t - EPS_T))
        again = rest[j:].copy()
        self._rest.truncate(j)
        self._to_moving(float(again[0, 0]) if again.shape[0] else t)
        if again.shape[0]:
            self._rerun(again)

    def _rerun(self, samples: np.ndarray) -> None:
        n = samples.shape[0]
        self._integrate(samples, np.empty((n, strapdown.OUT_COLS)), np.zeros(n, np.uint8))

    # ------------------------------------------------------------------ samples
    def process(self, samples: np.ndarray) -> StateBlock:
        """Feed a batch (n, 7) of samples; returns their states."""
        samples = np.ascontiguousarray(samples, dtype=np.float64)
        if samples.ndim != 2 or samples.shape[1] != 7:
            raise ValueError(f"samples: expected shape (n, 7), got {samples.shape}")
        n = samples.shape[0]
        if n > self._out.shape[0]:
            self._alloc(max(n, 2 * self._out.shape[0]))
        ok, tclean = self._ok[:n], self._tclean[:n]
        t_before = self._t_last
        self._t_last, nbad = strapdown.screen(samples, self._t_last, tclean, ok)
        self._clean = nbad == 0
        if self._t_first is None and self._t_last > t_before:
            self._start(float(samples[int(np.argmax(ok)), 0]))
        self.counts["samples"] += n
        i = 0
        while i < n:
            j, kind = n, None
            if self._pending and tclean[n - 1] >= self._pending[0][1] - EPS_T:
                kind, tm = self._pending[0]
                idx = i + int(np.searchsorted(tclean[i:n], tm - EPS_T))
                j = idx + 1 if kind == "stop" else idx
            self._run(samples, i, j)
            if kind is not None:
                self._pending.popleft()
                t_mark = float(tclean[idx])
                if kind == "stop":
                    self._to_stopped(t_mark)
                    if self.config.strategy == "stop-and-go":
                        # the stop sample is where the trailer stands: show it corrected
                        self._out[idx, 1:4] = self._state[7:10]
                        self._out[idx, 4:7] = 0.0
                        self._phase[idx] = STOPPED
                else:
                    self._to_moving(t_mark)
            i = j
        out = self._out
        return StateBlock(
            out[:n, 0], out[:n, 1:4], out[:n, 4:7], out[:n, 7:11],
            self._segno[:n], self._phase[:n], self._valid[:n], self._flags[:n],
            self._sig[:n, 0], self._sig[:n, 1],
        )  # fmt: skip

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
            self._expect = "go"
        a = self.config.align_seconds
        if a is not None and not self._pending and self._expect == "go":
            self._pending.append(("go", t0 + a))
            self._expect = "stop"

    def _run(self, samples: np.ndarray, i: int, j: int) -> None:
        if j <= i:
            return
        ok = self._ok[i:j]
        integrating = self.phase == MOVING or (
            self.config.strategy == "nonstop" and self.phase == STOPPED
        )
        if integrating:
            nflag = self._integrate(samples[i:j], self._out[i:j], self._flags[i:j])
            self._segno[i:j] = self.segment
            self._phase[i:j] = self.phase
            self._valid[i:j] = self._valid_after(i, j) if nflag else self.valid
        else:
            out = self._out[i:j]
            out[:, 0] = self._tclean[i:j]
            out[:, 1:4] = self._state[7:10]
            out[:, 4:7] = 0.0
            out[:, 7:11] = self._state[0:4]
            if self._clean or ok.all():
                self._rest.append(samples[i:j])
                self._flags[i:j] = 0
            else:
                self._rest.append(samples[i:j][ok])
                self._flags[i:j] = np.where(ok, 0, strapdown.FLAG_REJECTED)
                self.counts["rejected"] += int((~ok).sum())
            self._trim_rest()
            if self.phase == ALIGN and self._rest.n and self._tclean[j - 1] >= self._next_level:
                # a provisional leveling, refreshed once a second, for the live display
                self._next_level = self._tclean[j - 1] + 1.0
                self._state[0:4] = level(
                    self._rest.view()[:, 1:4].mean(axis=0), math.radians(self.config.heading)
                )
                out[:, 7:11] = self._state[0:4]
            self._segno[i:j] = self.segment
            self._phase[i:j] = self.phase
            self._valid[i:j] = self.valid

    def _integrate(self, samples, out, flags) -> int:
        nflag = strapdown.integrate(
            self._state, self._params, self.bias, samples, out, flags, self.config.max_gap
        )
        if nflag:
            gaps = int(np.count_nonzero(flags & strapdown.FLAG_GAP))
            self.counts["gaps"] += gaps
            self.counts["rejected"] += nflag - gaps
        if self.config.strategy == "stop-and-go":
            self._seg_out.append(out)
        return nflag

    def _valid_after(self, i: int, j: int) -> np.ndarray | bool:
        gap = self._flags[i:j] & strapdown.FLAG_GAP
        if not self.valid or not gap.any():
            return self.valid
        self.valid = False
        return np.cumsum(gap) == 0

    def _trim_rest(self) -> None:
        rest = self._rest.view()
        keep = self.config.max_rest_buffer
        if rest.shape[0] > 1 and rest[-1, 0] - rest[0, 0] > 2 * keep:
            self._rest.drop_front(int(np.searchsorted(rest[:, 0], rest[-1, 0] - keep)))

    # ------------------------------------------------------------------ transitions
    def _to_moving(self, t_go: float) -> None:
        rest = self._rest.view()
        cfg = self.config
        if self.phase == ALIGN:
            self._align(rest)
        elif cfg.bias_correction and cfg.strategy == "stop-and-go" and rest.shape[0]:
            window = rest[rest[:, 0] >= t_go - cfg.bias_window - EPS_T]
            if window.shape[0]:
                self.bias = rest_biases(window, self._state[0:4], self.earth, self._state[7:10])
        if cfg.strategy == "stop-and-go" or self.phase == ALIGN:
            self._state[4:7] = 0.0
            self._state[17] = 0.0  # the go sample primes the integrator
            self._state[10] = rest[-1, 0] if rest.shape[0] else -math.inf
        self._rest.clear()
        self._seg_out.clear()
        self.phase = MOVING
        self.segment += 1
        self._t_go = t_go

    def _align(self, rest: np.ndarray) -> None:
        cfg = self.config
        if rest.shape[0] == 0:
            self.aligned = False
            return
        f_mean = rest[:, 1:4].mean(axis=0)
        fn = float(np.linalg.norm(f_mean))
        if not 0.5 * G_NOMINAL < fn < 1.5 * G_NOMINAL:
            # no level and no |g| from this: flag the survey rather than navigate on it
            self.problems.append(
                f"alignment: the specific force at rest is {fn:.3f} m/s^2, not gravity "
                "(accelerometers dead, unpowered or miscalibrated?): positions invalid"
            )
            self.aligned, self.align_failed, self.valid = False, True, False
            return
        self.align_failed = False
        q = level(f_mean, math.radians(cfg.heading))
        if cfg.gravity == "measured":
            self.earth = self.earth.with_g0(gravity_from_rest(f_mean))
            self._params = self.earth.params()
        self._state[0:4] = q
        self.bias = (
            rest_biases(rest, q, self.earth, self._state[7:10])
            if cfg.bias_correction
            else np.zeros(6)
        )
        self.aligned = True

    def _to_stopped(self, t_stop: float) -> None:
        if self.config.strategy == "stop-and-go":
            seg = self._seg_out.view()
            if seg.shape[0]:
                pos, vel, v_n = correct_segment(seg[:, 0], seg[:, 1:4], seg[:, 4:7])
                self._segments.append(
                    Segment(
                        self.segment,
                        self._t_go,
                        float(seg[-1, 0]),
                        seg[:, 0].copy(),
                        pos,
                        vel,
                        v_n,
                        self.bias.copy(),
                        self.valid,
                    )  # fmt: skip
                )
                self._state[7:10] = pos[-1]
            self._state[4:7] = 0.0
            self._seg_out.clear()
            self.valid = not self.align_failed
        self.phase = STOPPED

    def relevel(self, min_seconds: float = 0.5) -> bool:
        """Re-level the attitude (roll, pitch; yaw kept) from the standstill so far.

        Only at rest (aligning, or stopped in stop-and-go) with at least
        ``min_seconds`` of accepted samples; returns whether it was done.
        """
        rest = self._rest.view()
        if self.phase == MOVING or rest.shape[0] < 2 or self.config.strategy == "nonstop":
            return False
        if rest[-1, 0] - rest[0, 0] < min_seconds:
            return False
        roll, pitch = level_from_specific_force(rest[:, 1:4].mean(axis=0))
        yaw = float(euler_from_quat(self._state[0:4])[2])
        # Level against the local vertical, which away from the origin is tilted
        # by about d/R from the fixed frame's Z: turn Z onto it.
        up = -self.earth.gravity(self._state[7:10])
        up /= np.linalg.norm(up)
        tilt = np.array([1.0 + up[2], -up[1], up[0], 0.0])  # half-way quaternion Z -> up
        tilt /= np.linalg.norm(tilt)
        self._state[0:4] = quat_mul(tilt, quat_from_euler(roll, pitch, yaw))
        return True

    # ------------------------------------------------------------------ results
    def pop_segments(self) -> list[Segment]:
        """Corrected segments completed since the last call."""
        out, self._segments = self._segments, []
        return out

    def pending_marks(self) -> list[tuple[str, float]]:
        return list(self._pending)

    @property
    def position(self) -> np.ndarray:
        return self._state[7:10].copy()

    @property
    def velocity(self) -> np.ndarray:
        return self._state[4:7].copy()

    @property
    def quaternion(self) -> np.ndarray:
        return self._state[0:4].copy()


def make_navigator(config: NavConfig | None = None, earth: Earth | None = None):
    """The navigator for ``config.strategy``: ``Navigator`` for "nonstop" and
    "stop-and-go", ``ins.smoothnav.SmootherNavigator`` for "smoother". Both have the
    same face (mark, process, pop_segments, position)."""
    config = config or NavConfig()
    if config.strategy == "smoother":
        from .smoothnav import SmootherNavigator

        return SmootherNavigator(config, earth)
    return Navigator(config, earth)

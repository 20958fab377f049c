"""The face between the navigator and its strategies: what each asks of the other.

The navigator (``ins.navigator.Navigator``) owns what every strategy shares: the
samples' screening, the marks and the phases they set, the alignment standstill and
its leveling, the per-sample outputs and the counts. A strategy decides what happens
to the samples after the alignment and at each mark (integrate or hold them, correct
at a stop, filter, smooth) and hands out corrected segments.

What the navigator asks of a strategy (``Strategy``; the defaults are below):

- ``begin(rest, t_go)``: the first go, after the leveling; ``go(rest, t_go)``:
  leaving a stay; ``stop(t_stop)``: arriving at a stop;
- ``run(rows)``: samples ``i:j`` of a batch, all in one phase (``Rows``);
- ``rerun(samples)``: samples given as resting, now moving (a go behind them);
- ``stop_behind(t)``, ``go_behind(t)``: a mark behind the last sample;
- ``known_point(r, sigma)``, ``same_as(stop)``: a position update (refused unless
  ``takes_known_points``); ``gnss_fix(t, r, sigma, v, ...)``: a GNSS fix of the antenna
  (``"ignored"`` unless ``takes_gnss``, said once in ``problems``);
- ``finish()``: the survey is over; ``pop_segments()``: the corrected segments made
  since the last call;
- ``gnss_track(t_from)`` where it has one: the heading the aligning fixes' track
  gives, for an alignment in motion (``Navigator._go_from_motion``);
- and what it is (class attributes): ``name`` (its ``ins.config.Strategy``),
  ``holds_at_rest``, ``refines_marks``, ``takes_known_points``, ``takes_gnss``,
  ``corrects``.

What a strategy may use of the navigator (public, and nothing else):

- to read: ``config``, ``earth``, ``params`` (``Earth.params()``), ``rate_hz``,
  ``sample_rate()``, ``phase``, ``segment``, ``t_go``, ``t_last``, ``align_failed``,
  ``align_moving`` (aligning, and the data already moves) and ``motion_align`` (an
  alignment in motion's heading, its sigma and its window, or None);
- to read and change: ``state`` (the strap-down state, slots in ``ins.state``),
  ``bias`` (6: ``ins.state.BA``, ``BG``), ``valid``, ``rest`` (the current stay's
  accepted samples, an ``ins.buffers.RowBuffer``), ``problems`` (notes for the
  user), ``counts``;
- to do: ``hold(rows)`` (the rows at rest: the state held, the accepted samples kept
  in ``rest``), ``integrate(rows)`` (the rows integrated by the strap-down kernel),
  ``integrate_samples(samples)`` (samples outside the batch: their output rows),
  ``account(flags, nflag, valid)`` (the counts and validity of rows a strategy
  integrated itself), ``to_stopped(t)``, ``to_moving(t)`` (the phase changes, as at
  a mark), ``late_go(t)`` (a go behind the last sample of a held stay: its samples
  from ``t`` on run again as moving) and ``cut(k)`` (moving on, the samples from row
  ``k`` of the rows being run are the next segment: a strategy that ends its segments
  at a bounded span where there is no stop).

The navigator writes each row's segment and phase itself, after ``run``.

Extending: a new strategy is a subclass registered in ``ins.strategies.STRATEGIES``
under a new ``ins.config.Strategy``; a new kind of update from outside (as a known
point is) is a method here that refuses it by default, as ``known_point`` does, a flag
saying who takes it, and the navigator's method that hands it on. The measurements
the filter takes at its epochs are ``ins.measurements``' (a GNSS fix joins as one
there, handed to the filter's strategy through this face), not the navigator's.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from ..config import Strategy as StrategyName
from ..state import PRIMED, SAMPLE_COLS, ST, T, V

if TYPE_CHECKING:
    from ..navigator import Navigator


class Rows:
    """Samples ``i:j`` of the batch being processed and the navigator's per-sample
    outputs for them: what a strategy's ``run`` reads and writes. Each attribute is a
    view of the navigator's arrays, made when read (nothing is allocated per call),
    and holds only during the call.

    - ``samples`` (n, 7): the samples as given (t, f, w; ``ins.state`` ST, SF, SW),
      a rejected one as it came;
    - ``t`` (n,): a non-decreasing time per sample (the last accepted one's where a
      sample is rejected), s;
    - ``ok`` (n,) bool: accepted by the screen (finite, later than every accepted one
      before it); ``ok8`` the same bytes as uint8; ``clean``: no sample of the batch
      was rejected (``ok`` is all True);
    - ``out`` (n, OUT_COLS): the strap-down rows published (``ins.state`` O_*);
    - ``flags`` (n,) uint8: ``ins.strapdown`` FLAG_*; ``valid`` (n,) bool; ``sig``
      (n, 2): 1-sigma horizontal and vertical position, m (NaN where the strategy
      has none);
    - ``after``: how many samples of the batch come after these.
    """

    __slots__ = (
        "_flags",
        "_ok",
        "_ok8",
        "_out",
        "_sig",
        "_t",
        "_valid",
        "batch",
        "clean",
        "i",
        "j",
    )

    def __init__(
        self,
        out: np.ndarray,
        flags: np.ndarray,
        ok: np.ndarray,
        t: np.ndarray,
        sig: np.ndarray,
        valid: np.ndarray,
    ) -> None:
        self._out, self._flags, self._ok, self._t = out, flags, ok, t
        self._ok8 = ok.view(np.uint8)
        self._sig, self._valid = sig, valid
        self.batch = np.empty((0, SAMPLE_COLS))  # the whole batch (n, 7), set by the navigator
        self.clean = True
        self.i = self.j = 0

    @property
    def samples(self) -> np.ndarray:
        return self.batch[self.i : self.j]

    @property
    def t(self) -> np.ndarray:
        return self._t[self.i : self.j]

    @property
    def ok(self) -> np.ndarray:
        return self._ok[self.i : self.j]

    @property
    def ok8(self) -> np.ndarray:
        return self._ok8[self.i : self.j]

    @property
    def out(self) -> np.ndarray:
        return self._out[self.i : self.j]

    @property
    def flags(self) -> np.ndarray:
        return self._flags[self.i : self.j]

    @property
    def valid(self) -> np.ndarray:
        return self._valid[self.i : self.j]

    @property
    def sig(self) -> np.ndarray:
        return self._sig[self.i : self.j]

    @property
    def after(self) -> int:
        return self.batch.shape[0] - self.j


class Strategy:
    """Base class: see the module docstring. The class attributes say what the
    navigator (and whoever chooses a strategy) may ask of it."""

    name: ClassVar[StrategyName]
    refines_marks: ClassVar[bool] = False  # whole-survey processing refines button marks
    holds_at_rest: ClassVar[bool] = False  # stays are held (not integrated): a stop sample
    # is shown at its corrected position and a stay can be re-levelled
    takes_known_points: ClassVar[bool] = False
    takes_gnss: ClassVar[bool] = False
    corrects: ClassVar[bool] = True  # its segments correct samples already given out

    def __init__(self, nav: Navigator) -> None:
        self.nav = nav
        self.segments: list = []  # corrected segments not yet popped
        # a stay's smoothing run at the next pop_segments, not inside process(): a live
        # loop publishes the read's states first (the same segments, the same bits)
        self.lazy_smoothing = False

    # ---------------------------------------------------------------- phases
    def begin(self, rest: np.ndarray, t_go: float) -> None:
        """The first go, after the leveling (``rest``: the alignment standstill's
        samples): the integrator starts from rest at the go sample."""
        s = self.nav.state
        s[V] = 0.0
        s[PRIMED] = 0.0  # the go sample primes the integrator
        s[T] = rest[-1, ST] if rest.shape[0] else -math.inf

    def go(self, rest: np.ndarray, t_go: float) -> None:
        """Leaving a stay (``rest``: the stay's accepted samples)."""

    def stop(self, t_stop: float) -> None:
        """Arriving at a stop at ``t_stop``."""

    def run(self, rows: Rows) -> None:
        """Samples ``rows.i:rows.j`` of the batch, after the alignment, in one phase:
        write their outputs (``rows.out``, ``flags``, ``valid``, ``sig``)."""
        raise NotImplementedError

    def rerun(self, samples: np.ndarray) -> None:
        """Integrate samples already given as resting, now moving (a late go)."""
        raise NotImplementedError

    # ---------------------------------------------------------------- late marks
    def stop_behind(self, t: float) -> None:
        """A stop mark at ``t``, behind the last sample."""
        self.nav.to_stopped(t)

    def go_behind(self, t: float) -> None:
        """A go mark at ``t``, behind the last sample, after the alignment."""
        self.nav.to_moving(t)

    # ---------------------------------------------------------------- updates
    def consistency(self) -> dict | None:
        """The strategy's test of itself over the survey so far (a filter's: its
        normalised innovations squared), None for one that has none."""
        return None

    def known_point(self, r, sigma) -> None:
        """The platform stands on a point of coordinates ``r`` (m, fixed frame), 1-sigma
        ``sigma`` (m): a position update, for a strategy that ``takes_known_points``."""
        raise ValueError(
            f"known points are position updates of strategy "
            f"'{StrategyName.SMOOTHER}' (strategy is '{self.name}')"
        )

    def same_as(self, stop: int) -> tuple[np.ndarray, np.ndarray]:
        """A loop closure: the platform stands where it stood at stop ``stop``: a
        position update, for a strategy that ``takes_known_points``; returns the stop's
        coordinates and 1-sigma per axis taken for it ((3,) m each, fixed frame)."""
        raise ValueError(
            f"loop closures are position updates of strategy "
            f"'{StrategyName.SMOOTHER}' (strategy is '{self.name}')"
        )

    def gnss_fix(self, t, r, sigma, v=None, *, sigma_vel=None, lever_arm, gate) -> str:
        """A GNSS fix of the antenna (``ins.navigator.Navigator.gnss_fix``): this
        strategy takes none. Said once (a note in ``problems``); returns "ignored"."""
        self.nav.problems.append(
            f"GNSS fixes are not used by strategy '{self.name}' (its positions are the "
            f"inertial ones); strategy '{StrategyName.SMOOTHER}' takes them"
        )
        return "ignored"

    # ---------------------------------------------------------------- the end
    def finish(self) -> None:
        """The survey is over: publish what is not yet."""

    def pop_segments(self) -> list:
        """The corrected segments made since the last call, in order."""
        out, self.segments = self.segments, []
        return out

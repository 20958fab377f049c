"""The face every navigation strategy shows the navigator.

The navigator (``ins.navigator.Navigator``) owns what all strategies share: the
samples' screening, the marks and the phase they set, the alignment standstill and
the leveling, the per-sample outputs. A strategy decides what happens to the samples
after the alignment and at each mark: integrate or hold, correct at a stop, filter,
smooth. It reads and writes the navigator's state (``nav.state``, ``nav.bias``,
``nav.valid``, ...) and its output rows, and hands corrected segments out through
``segments``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from ..state import PRIMED, T, V

if TYPE_CHECKING:
    from ..navigator import Navigator


class Strategy:
    """Base class: see the module docstring. The class attributes say what the
    navigator may ask of the strategy."""

    name: ClassVar[str] = ""
    refines_marks: ClassVar[bool] = False  # whole-survey processing refines button marks
    holds_at_rest: ClassVar[bool] = False  # stays are held (not integrated): a stop sample
    # is shown at its corrected position and a stay can be re-levelled
    takes_known_points: ClassVar[bool] = False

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
        s[T] = rest[-1, 0] if rest.shape[0] else -math.inf

    def go(self, rest: np.ndarray, t_go: float) -> None:
        """Leaving a stay (``rest``: the stay's samples, if the strategy kept them)."""

    def stop(self, t_stop: float) -> None:
        """Arriving at a stop at ``t_stop``."""

    def run(self, samples: np.ndarray, i: int, j: int) -> None:
        """Samples ``i:j`` of the batch, after the alignment, in one phase: write their
        output rows (``nav._out`` and the per-sample arrays)."""
        raise NotImplementedError

    def rerun(self, samples: np.ndarray) -> None:
        """Integrate samples already given as resting, now moving (a late go)."""
        raise NotImplementedError

    # ---------------------------------------------------------------- late marks
    def stop_behind(self, t: float) -> None:
        """A stop mark at ``t``, behind the last sample."""
        self.nav._to_stopped(t)

    def go_behind(self, t: float) -> None:
        """A go mark at ``t``, behind the last sample, after the alignment."""
        self.nav._to_moving(t)

    # ---------------------------------------------------------------- the end
    def collect(self) -> None:
        """Put in ``segments`` every segment made so far (a strategy that makes them on
        a thread of its own waits for it)."""

    def finish(self) -> None:
        """The survey is over: publish what is not yet."""

    def known_point(self, r, sigma) -> None:
        raise ValueError(f"known points are position updates of strategy 'smoother' "
                         f"(strategy is {self.name!r})")  # fmt: skip

    def alloc(self, n: int) -> None:
        """The batch buffers grew to ``n`` samples."""

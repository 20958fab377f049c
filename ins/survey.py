"""A survey after the fact: the post-processing face of the navigator.

``SurveyStream`` takes a survey in chunks (a file read block by block) and hands out
each batch's states and the corrected segments as they come, refining the button
marks on the way; ``ins.stitch.Stitcher`` turns them into the surveyed trajectory.
``run_survey`` is the stream over a whole array: it checks the marks against the data
first (clear errors, not surprises half-way) and returns the real-time states, the
corrected segments and the trajectory stitched from them.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from .buffers import MEMORY, RowBuffer, Store
from .config import DEFAULT_RATE_HZ, NavConfig
from .knownpoints import KnownPointRefused, SameAs
from .marks import EPS_T, Mark, MarkError, check_marks
from .navigator import Navigator, make_navigator
from .results import Segment, StateBlock
from .state import SAMPLE_COLS, ST
from .stitch import stitch_sigma

BATCH = 1 << 16  # samples per navigator call of a whole survey


@dataclass
class SurveyResult:
    states: StateBlock  # real-time states, one per sample (owned copies)
    segments: list[Segment]
    corrected: np.ndarray  # (n, 3) positions after the ZUPT of each segment
    navigator: Navigator
    problems: list[str] = field(default_factory=list)
    marks: list = field(default_factory=list)  # the marks used (after refinement)
    # the corrected positions' 1-sigma (n,), m: the smoother's, else the real-time ones
    sigma_h: np.ndarray | None = None
    sigma_v: np.ndarray | None = None

    def end_index(self, marks) -> int:
        """Index of the sample at the final stop (the survey's end point), or the
        last sample when there is no stop mark."""
        stops = [t for kind, t in marks if kind == Mark.STOP]
        if not stops:
            return len(self.states) - 1
        k = int(np.searchsorted(self.states.t, stops[-1] - EPS_T))
        return min(k, len(self.states) - 1)


@dataclass
class Step:
    """One navigator call of a streamed survey: the states of samples ``start ..``
    (views into the navigator's buffers, valid until the next step: copy what you
    keep; None at the close) and the segments corrected meanwhile."""

    start: int
    states: StateBlock | None
    segments: list[Segment]


class SurveyStream:
    """A survey fed in chunks, in order: ``feed(samples, marks, known_points)`` then
    ``close()``, each yielding :class:`Step`. What it holds is bounded by the chunks and
    the refinement's look-ahead, not by the survey.

    ``marks`` [(kind, t)] given up front and, to ``feed``, the marks of each chunk
    (pressed; their times among the chunk's); ``known_points`` [(t, r (3,) m, sigma
    m)], applied before the first sample at or after t. With a strategy that refines
    marks (``config.refine_marks``), each mark is refined (``ins.stationarity
    .refine_mark``) once the samples of its ``refine_span`` are in, and the samples
    wait for it: the navigator sees every mark before the samples it moves, as it
    would a whole survey's. ``rate_hz``: the samples' nominal rate, if known.

    ``aids`` [(t, call)]: calls made with the navigator once the samples up to ``t``
    (s) are in and before the next one (a GNSS fix handed over at its time, with no
    latency; ``daq.post.gnssfile``), sorted by t; those after the last sample are
    never made (``aids_left`` counts them). ``store``: the navigator's (its smoother's
    records, ``ins.buffers.Store``).
    """

    def __init__(
        self,
        config: NavConfig | None = None,
        earth=None,
        rate_hz: float | None = None,
        marks=(),
        known_points=(),
        aids=(),
        store: Store = MEMORY,
    ) -> None:
        self.config = config = config or NavConfig()
        self.navigator = nav = make_navigator(config, earth, rate_hz, store)
        self.refines = bool(nav.strategy.refines_marks and config.refine_marks)
        self.marks: list = []  # the marks given to the navigator (refined)
        self.notes: list[str] = []  # the refinement's, the first NOTES_LISTED
        self._kept = 0  # marks the refinement kept as pressed
        self._pressed: deque = deque()  # marks waiting for their refinement
        self._known: deque = deque()
        self._buf = RowBuffer(SAMPLE_COLS, 1 << 12)  # samples kept for the look-ahead (refining)
        self._buf_start = 0  # survey index of the buffer's first row
        self._next = 0  # survey index of the next sample the navigator gets
        self._t_max = -math.inf  # the latest finite time fed
        self._dt: float | None = None  # the samples' period, from the first ones
        self._span = (0.0, 0.0)
        self._rest_scale = None  # the alignment standstill's noise over the description
        self._closed = False
        self._take_marks(marks)
        self._known.extend(sorted(known_points or (), key=lambda k: k[0]))
        self._aids: deque = deque(sorted(aids, key=lambda a: a[0]))

    def feed(self, samples: np.ndarray, marks=(), known_points=()) -> Iterator[Step]:
        """The next chunk (m, 7) with the marks and known points that fall in it."""
        samples = np.ascontiguousarray(samples, dtype=np.float64)
        if samples.ndim != 2 or samples.shape[1] != SAMPLE_COLS:
            raise ValueError(f"samples: expected shape (n, 7), got {samples.shape}")
        self._known.extend(known_points)
        if not samples.shape[0]:
            self._take_marks(marks)
            return
        finite = samples[np.isfinite(samples[:, ST]), ST]
        if self._dt is None and finite.size:
            from .stationarity import refine_span, sample_period

            self._dt = sample_period(samples[:, ST])
            self._span = refine_span(self.config, self._dt)
        if finite.size:
            self._t_max = max(self._t_max, float(finite.max()))
        self._take_marks(marks)
        if not self.refines:
            yield from self._navigate(samples, self._next)
            return
        self._buf.append(samples)
        yield from self._advance()

    def close(self) -> Iterator[Step]:
        """The survey is over: what waited is navigated, the strategy publishes the rest.
        MarkError for a mark after the last sample."""
        self._closed = True
        if self.refines:
            yield from self._advance()
        nav = self.navigator
        while self._known:
            self._known_point(*self._known.popleft())
        pending = nav.pending_marks()
        if pending:
            kind, t = pending[0]
            raise MarkError(
                f"{kind} mark at t={t:.3f} s is after the last sample ({nav.t_last:.3f} s)"
            )
        nav.finish()
        yield Step(self._next, None, nav.pop_segments())

    @property
    def aids_left(self) -> int:
        """Aids not made (their time after the last sample so far)."""
        return len(self._aids)

    @property
    def problems(self) -> list[str]:
        kept = (
            [
                f"{self._kept} marks kept as pressed: the data shows no rest or start of "
                "motion beside them for the refinement"
            ]
            if self._kept > len(self.notes)
            else []
        )
        return self.notes + kept + self.navigator.problems

    #: the refinement's notes listed one by one, the rest counted
    NOTES_LISTED = 5

    def _note(self, notes: list[str]) -> None:
        for n in notes:
            self._kept += 1
            if len(self.notes) < self.NOTES_LISTED:
                self.notes.append(n)

    # ------------------------------------------------------------------ internals
    def _take_marks(self, marks) -> None:
        if self.refines:
            self._pressed.extend(marks)
            return
        for kind, t in marks:
            self.navigator.mark(kind, t)
            self.marks.append((kind, t))

    def _advance(self) -> Iterator[Step]:
        """Refine the marks whose look-ahead is in, and navigate what no mark to come can
        move."""
        from .stationarity import refine_mark, rest_scale

        before, after = self._span
        buf = self._buf.view()
        t = buf[:, ST]
        while self._pressed and (self._closed or self._pressed[0][1] + after <= self._t_max):
            kind, tm = self._pressed.popleft()
            a, b = np.searchsorted(t, [tm - before, tm + after])
            lo = self.marks[-1][1] if self.marks else -np.inf
            hi = float(self._pressed[0][1]) if self._pressed else np.inf
            dt = self._dt or 1.0 / DEFAULT_RATE_HZ
            if self.marks or kind != Mark.GO:
                new, notes = refine_mark(
                    buf[a:b], kind, tm, self.config, dt, lo, hi, scale=self._rest_scale
                )
            else:  # the first go ends the alignment's standstill: it stays as pressed,
                # and the samples of it here measure the rest for the detector's thresholds
                new, notes = float(tm), []
                rest = buf[a : int(np.searchsorted(t, tm))]
                self._rest_scale = rest_scale(
                    rest[np.isfinite(rest).all(axis=1)], self.config, 1.0 / dt
                )
            self._note(notes)
            self.navigator.mark(kind, new)
            self.marks.append((kind, new))
        # a mark still to come moves at most max_shift earlier than itself: every sample
        # before the look-ahead can go
        if self._closed:
            upto = len(buf)
        else:
            limit = self._t_max - before
            if self._pressed:
                limit = min(limit, self._pressed[0][1] - before)
            upto = int(np.searchsorted(t, limit))
        i = self._next - self._buf_start
        if upto > i:
            yield from self._navigate(buf[i:upto], self._next)
        # keep what a mark to come may read
        keep = int(
            np.searchsorted(
                t, min(self._t_max, self._pressed[0][1] if self._pressed else math.inf) - before
            )
        )
        keep = min(keep, self._next - self._buf_start)
        if keep > 0:
            self._buf.drop_front(keep)
            self._buf_start += keep

    def _known_point(self, t: float, r, sigma) -> None:
        """A known point (or a loop closure, ``r`` a SameAs) to the navigator; one refused
        as a blunder is among its problems (``ins.knownpoints.KnownPointRefused``) and the
        survey goes on without it."""
        try:
            if isinstance(r, SameAs):  # a loop closure: the coordinates of a stop of its own
                self.navigator.same_as(r.stop)
            else:
                self.navigator.known_point(r, sigma)
        except KnownPointRefused:
            pass

    def _navigate(self, samples: np.ndarray, start: int) -> Iterator[Step]:
        """Samples ``start ..`` through the navigator, cut at each known point (before
        the first sample at or after it) and each aid (after the last sample at or
        before its time)."""
        nav, i, n = self.navigator, 0, samples.shape[0]
        t = samples[:, ST]
        while i < n:
            tk = self._known[0][0] if self._known else math.inf
            ta = self._aids[0][0] if self._aids else math.inf
            aid = ta < tk
            if aid:
                j = i + int(np.searchsorted(t[i:], ta, "right"))
            else:
                j = n if tk == math.inf else i + int(np.searchsorted(t[i:], tk))
            if j > i:
                block = nav.process(samples[i:j])
                self._next = start + j
                yield Step(start + i, block, nav.pop_segments())
            if aid and (j < n or ta <= t[n - 1]):
                self._aids.popleft()[1](nav)
            elif not aid and j < n:
                self._known_point(*self._known.popleft())
            i = j
        while (
            n
            and self._aids
            and self._aids[0][0] <= t[n - 1]
            and (not self._known or self._aids[0][0] < self._known[0][0])
        ):
            self._aids.popleft()[1](nav)


def run_survey(
    samples: np.ndarray,
    marks=(),
    config: NavConfig | None = None,
    earth=None,
    batch: int | None = None,
    known_points=(),
    rate_hz: float | None = None,
) -> SurveyResult:
    """Process a whole recording (n, 7) with its marks [(kind, t)], or ``"auto"``
    to find the stops in the data. With strategy "smoother", button marks are
    refined to the data (``config.refine_marks``) and ``known_points``
    [(t, r (3,) m, sigma m)] become position updates from time t (the platform
    must be at rest there). ``rate_hz``: the samples' nominal rate, if known (else
    measured from them). It is :class:`SurveyStream` fed ``batch`` samples at a time."""
    samples = np.ascontiguousarray(samples, dtype=np.float64)
    if samples.ndim != 2 or samples.shape[1] != SAMPLE_COLS or samples.shape[0] == 0:
        raise ValueError(f"samples: expected a non-empty (n, 7) array, got {samples.shape}")
    finite_t = samples[np.isfinite(samples[:, ST]), ST]
    if finite_t.size == 0:
        raise ValueError("samples: no sample has a finite time")
    config = config or NavConfig()
    if isinstance(marks, str):
        if marks != "auto":
            raise ValueError(f"marks: {marks!r}: expected a list of (kind, t) or 'auto'")
        from .stationarity import auto_marks

        marks = auto_marks(samples, config)
    marks = check_marks(marks, float(finite_t.min()), float(finite_t.max()))
    stream = SurveyStream(config, earth, rate_hz, marks, known_points)
    step = batch or BATCH
    n = samples.shape[0]
    states, segments = None, []

    def collect(steps):
        nonlocal states
        for s in steps:
            if s.states is not None:
                if states is None:
                    states = StateBlock.empty(n, s.states)
                states.put(s.start, s.states)
            segments.extend(s.segments)

    for a in range(0, n, step):
        collect(stream.feed(samples[a : a + step]))
    collect(stream.close())
    pos, sigma_h, sigma_v = stitch_sigma(states, segments)
    return SurveyResult(
        states, segments, pos, stream.navigator, stream.problems, stream.marks, sigma_h, sigma_v
    )

"""Navigating external data: a table of samples as a survey (``insd replay FILE``).

The format is README's (``daq.tables``): samples, an optional mark column, known
points by name, truth. Marks from the file or found in the data; the end point is at
the final stop as pressed.

:func:`navigate_file` streams a file: read in chunks (``daq.tables.SampleReader``),
navigated as it is read (``ins.survey.SurveyStream``), stitched (``ins.stitch``) and
handed to sinks as its samples become final: :class:`SummarySink` for the figures of
``insd replay --json``, ``daq.trajectory`` for a track or a file. What is held is the
chunks in flight and the samples not yet final, not the survey: an eight-hour day reads
in the memory of a few minutes. :func:`navigate` and :func:`summary` are the same over a
table held whole.
"""

from __future__ import annotations

import numpy as np

from daq.tables import SampleReader
from ins import metrics
from ins.buffers import RowBuffer
from ins.config import NavConfig
from ins.marks import EPS_T
from ins.stitch import Stitcher
from ins.survey import SurveyStream

#: s of samples a known point's closure may still move behind the newest, beyond the
#: smoother's max_history (its epochs and the settle into the stay)
HORIZON_MARGIN = 30.0


def known_point_updates(points, table: dict) -> list:
    """[(t, r, sigma)] for the CSV's named points ``points`` [(name, t)], from the
    control points ``table`` (name -> KnownPoint)."""
    missing = sorted({name for name, _ in points} - set(table))
    if missing:
        raise ValueError(f"no known point named {', '.join(missing)} in the known points")
    return [(t, table[name].r, table[name].sigma) for name, t in points]


class SummarySink:
    """The figures of ``insd replay --json`` (:func:`summary`'s), from the final samples
    as they come: the end point at the last stop mark (as pressed, or as found with
    auto marks), with a truth eps_h, eps_v and max_h."""

    def __init__(self) -> None:
        self.samples = 0
        self._first_t = self._last_t = np.nan
        self._marks: list = []  # (kind, t) in order, as they become known
        self._at: dict[int, tuple[float, np.ndarray, np.ndarray | None]] = {}  # mark -> sample
        self._next_mark = 0
        self._last = None  # (t, pos, truth) of the latest sample
        self._max_h: list[float] = []
        self._truth = False

    def marks(self, marks) -> None:
        self._marks.extend(marks)

    def rows(self, done, truth) -> None:
        n = len(done)
        if not n:
            return
        t = done.states.t
        if not self.samples:
            self._first_t = float(t[0])
        self.samples += n
        self._last_t = float(t[-1])
        # each mark's sample: the first at or after it
        while self._next_mark < len(self._marks):
            tm = self._marks[self._next_mark][1]
            k = int(np.searchsorted(t, tm - EPS_T))
            if k >= n:
                break
            self._at[self._next_mark] = (float(t[k]), done.pos[k].copy(),
                                         None if truth is None else truth[k].copy())  # fmt: skip
            self._next_mark += 1
        self._last = (float(t[-1]), done.pos[-1].copy(), None if truth is None else truth[-1])
        if truth is not None:
            self._truth = True
            ok = np.isfinite(truth).all(axis=1)
            if ok.any():
                self._max_h.append(metrics.max_h(done.pos[ok], truth[ok]))

    def result(self, stream: SurveyStream, segments: int) -> dict:
        nav = stream.navigator
        stops = [i for i, (kind, _) in enumerate(self._marks) if kind == "stop"]
        gos = [i for i, (kind, _) in enumerate(self._marks) if kind == "go"]
        # a mark after the last sample is at the last sample
        end = self._at.get(stops[-1], self._last) if stops else self._last
        if gos and stops and self._marks[stops[-1]][1] > self._marks[gos[0]][1]:
            duration = self._at.get(stops[-1], self._last)[0] - self._at.get(gos[0], self._last)[0]
        else:
            duration = self._last_t - self._first_t
        out = {
            "samples": self.samples,
            "segments": segments,
            "duration_s": float(duration),
            "end_estimate": [float(v) for v in end[1]],
            "rejected": nav.counts["rejected"],
            "gaps": nav.counts["gaps"],
            "problems": stream.problems,
        }
        if self._truth:
            out["eps_h"] = metrics.eps_h(end[1], end[2])
            out["eps_v"] = metrics.eps_v(end[1], end[2])
            out["max_h"] = float(np.max(self._max_h)) if self._max_h else 0.0
        return out


def navigate_file(path, cfg: NavConfig, auto_marks: bool = False,
                  known_points: dict | None = None, sinks=(),
                  rows: int = 1 << 16) -> tuple[dict, SampleReader]:  # fmt: skip
    """Navigate the table at ``path`` as it is read, handing each final piece to the
    ``sinks`` (``rows(done: ins.stitch.Stitched, truth (n, 3) or None)``, and
    ``segment(seg)`` where they have it); returns the summary (:class:`SummarySink`'s)
    and the reader (its ``notes``). TableError, MarkError or ValueError for what cannot
    be right, as :func:`navigate`."""
    from ins.strategies import strategy_class

    reader = SampleReader(path, rows)
    marks = auto_file_marks(path, cfg, rows) if auto_marks else ()
    stream = SurveyStream(cfg, marks=marks)
    kind = strategy_class(cfg.strategy)
    horizon = cfg.max_history + HORIZON_MARGIN if kind.takes_known_points else None
    stitcher = Stitcher(horizon, corrects=kind.name != "nonstop")
    summary_ = SummarySink()
    sinks = [summary_, *sinks]
    truth_q: RowBuffer | None = None
    truth_start = 0
    seen: set[int] = set()

    def handle(steps):
        nonlocal truth_start
        for step in steps:
            if step.states is not None:
                extra = None
                if truth_q is not None:
                    m = len(step.states)
                    i = step.start - truth_start
                    extra = {"truth": truth_q.view()[i : i + m]}
                stitcher.add(step.states, extra)
                if truth_q is not None:
                    truth_q.drop_front(i + m)
                    truth_start = step.start + m
            for seg in step.segments:
                seen.add(int(seg.index))
                stitcher.segment(seg)
                for s in sinks:
                    if hasattr(s, "segment"):
                        s.segment(seg)
            give(stitcher.take())

    def give(done):
        if done is None:
            return
        truth = done.extra.get("truth")
        for s in sinks:
            s.rows(done, truth)

    summary_.marks(marks)
    for chunk in reader:
        if chunk.points and known_points is None:
            raise ValueError("the CSV names known points: give --known-points FILE.toml")
        known = known_point_updates(chunk.points, known_points) if chunk.points else []
        if known and not kind.takes_known_points:
            raise ValueError(f"known points need --strategy smoother (not {cfg.strategy.value})")
        if chunk.truth is not None:
            if truth_q is None:
                truth_q = RowBuffer(3, 1 << 16)
            truth_q.append(chunk.truth)
        file_marks = () if auto_marks else chunk.marks
        summary_.marks(file_marks)
        for s in sinks[1:]:
            if hasattr(s, "points"):
                s.points(chunk.points)
        handle(stream.feed(chunk.samples, file_marks, known))
    handle(stream.close())
    give(stitcher.take(final=True))
    for s in sinks[1:]:
        if hasattr(s, "close"):
            s.close()
    return summary_.result(stream, len(seen)), reader


def auto_file_marks(path, cfg: NavConfig, rows: int = 1 << 16) -> list:
    """``--marks auto`` of a file: the stops found in its data (``ins.stationarity
    .auto_marks``), read in chunks of its own first pass."""
    from ins.stationarity import auto_marks_stream

    return auto_marks_stream((c.samples for c in SampleReader(path, rows)), cfg)

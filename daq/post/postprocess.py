"""Navigating external data: a table of samples as a survey (``insd replay FILE``).

The format is README's (``daq.record.tables``): samples, an optional mark column, known
points by name, truth. Marks from the file or found in the data; the end point is at
the final stop as pressed.

:func:`navigate_file` streams a file: read in chunks (``daq.record.tables.SampleReader``),
navigated as it is read (``ins.survey.SurveyStream``), stitched (``ins.stitch``) and
handed to sinks as its samples become final: :class:`SummarySink` for the figures of
``insd replay --json``, ``daq.post.trajectory`` for a track or a file. What is held is the
chunks in flight and the samples not yet final, not the survey: an eight-hour day reads
in the memory of a few minutes. :func:`navigate` and :func:`summary` are the same over a
table held whole.
"""

from __future__ import annotations

import numpy as np

from daq.record.tables import SampleReader
from ins import metrics
from ins.buffers import RowBuffer
from ins.config import NavConfig
from ins.knownpoints import SameAs, parse_same
from ins.marks import EPS_T, Mark
from ins.stitch import Stitcher
from ins.survey import SurveyStream

#: s of samples a known point's closure may still move behind the newest, beyond the
#: smoother's max_history (its epochs and the settle into the stay)
HORIZON_MARGIN = 30.0


def known_point_updates(points, table: dict | None) -> list:
    """[(t, r, sigma)] for the CSV's named points ``points`` [(name, t)], from the
    control points ``table`` (name -> KnownPoint); a loop closure ``same:N`` as (t,
    SameAs(N), None). ValueError for a name not in the table (or no table)."""
    out, missing = [], set()
    for name, t in points:
        same = parse_same(name)
        if same is not None:
            out.append((t, same, None))
        elif table is None or name not in table:
            missing.add(name)
        else:
            out.append((t, table[name].r, table[name].sigma))
    if missing and table is None:
        raise ValueError("the CSV names known points: give --known-points FILE.toml")
    if missing:
        raise ValueError(f"no known point named {', '.join(sorted(missing))} in the known points")
    return out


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
            self._at[self._next_mark] = (
                float(t[k]),
                done.pos[k].copy(),
                None if truth is None else truth[k].copy(),
                float(done.sigma_h[k]),
                float(done.sigma_v[k]),
            )
            self._next_mark += 1
        self._last = (
            float(t[-1]),
            done.pos[-1].copy(),
            None if truth is None else truth[-1],
            float(done.sigma_h[-1]),
            float(done.sigma_v[-1]),
        )
        if truth is not None:
            self._truth = True
            ok = np.isfinite(truth).all(axis=1)
            if ok.any():
                self._max_h.append(metrics.max_h(done.pos[ok], truth[ok]))

    def result(self, nav, problems: list[str], segments: int) -> dict:
        """The figures, once every sample is in: ``nav`` the navigator (its counts),
        ``problems`` the survey's, ``segments`` how many were corrected. ``end`` is then
        (t, corrected position, truth) at the end point."""
        stops = [i for i, (kind, _) in enumerate(self._marks) if kind == Mark.STOP]
        gos = [i for i, (kind, _) in enumerate(self._marks) if kind == Mark.GO]
        # a mark after the last sample is at the last sample
        end = self._at.get(stops[-1], self._last) if stops else self._last
        if gos and stops and self._marks[stops[-1]][1] > self._marks[gos[0]][1]:
            duration = self._at.get(stops[-1], self._last)[0] - self._at.get(gos[0], self._last)[0]
        else:
            duration = self._last_t - self._first_t
        self.end = end
        out = {
            "samples": self.samples,
            "segments": segments,
            "duration_s": float(duration),
            "end_estimate": [float(v) for v in end[1]],
            # the end point's 1-sigma, m (None: the strategy gives none)
            "sigma_h": end[3] if np.isfinite(end[3]) else None,
            "sigma_v": end[4] if np.isfinite(end[4]) else None,
            "consistency": nav.strategy.consistency(),
            "rejected": nav.counts["rejected"],
            "gaps": nav.counts["gaps"],
            "problems": problems,
        }
        if self._truth:
            out["eps_h"] = metrics.eps_h(end[1], end[2])
            out["eps_v"] = metrics.eps_v(end[1], end[2])
            out["max_h"] = float(np.max(self._max_h)) if self._max_h else 0.0
            for what, eps, sig in (
                ("horizontal", out["eps_h"], out["sigma_h"]),
                ("vertical", out["eps_v"], out["sigma_v"]),
            ):
                if sig is not None and np.isfinite(sig) and sig > 0 and eps > 3.0 * sig:
                    problems.append(
                        f"end point: its {what} error against the truth, "
                        f"{eps:.3f} m, is {eps / sig:.1f} times its 1-sigma "
                        f"({sig:.3f} m): beyond 3 sigma"
                    )
        return out


def navigate_file(
    path,
    cfg: NavConfig,
    auto_marks: bool = False,
    known_points: dict | None = None,
    sinks=(),
    rows: int = 1 << 16,
    truth: bool = True,
    aids=(),
    loops: bool = False,
    store=None,
) -> tuple[dict, SampleReader]:
    """Navigate the table at ``path`` as it is read (:func:`navigate_chunks` of a
    ``daq.record.tables.SampleReader``); returns the summary and the reader (its ``notes``).
    ``truth``: False when no sink wants a simulated file's truth (not read then, and
    the summary has no errors); ``aids``, ``store``: see ``navigate_chunks``. TableError,
    MarkError or ValueError for what cannot be right."""
    reader = SampleReader(path, rows, truth)
    marks = auto_file_marks(path, cfg, rows) if auto_marks else None
    out, _ = navigate_chunks(
        reader, cfg, marks, known_points, sinks, aids=aids, loops=loops, store=store
    )
    return out, reader


def navigate_chunks(
    chunks,
    cfg: NavConfig,
    marks=None,
    known_points: dict | None = None,
    sinks=(),
    summary: SummarySink | None = None,
    earth=None,
    rate_hz: float | None = None,
    aids=(),
    loops: bool = False,
    store=None,
) -> tuple[dict, SurveyStream]:
    """Navigate a survey given as successive ``daq.record.tables.SampleTable`` chunks, handing
    each final piece to the ``sinks`` (``rows(done: ins.stitch.Stitched, truth (n, 3) or
    None)``, and ``segment(seg)``, ``points(points)``, ``close()`` where they have them):
    a chunk's truth and ``extra`` columns come with its samples in ``done.extra``.

    ``marks``: None, each chunk's own (pressed) marks; or a list [(kind, t)] given up
    front (the chunks' ignored). The end point is at the last stop of the marks the
    ``summary`` is told (default: the ones navigated, as pressed). ``aids`` [(t, call)]:
    calls with the navigator at those times (GNSS fixes: ``daq.post.gnssfile``).
    ``store``: where the smoother's records and the samples held lie (``ins.buffers
    .Store``; default memory; ``daq.post.spill``: files). Returns the summary's figures
    and the stream."""
    from ins.buffers import MEMORY
    from ins.strategies import strategy_class

    store = MEMORY if store is None else store
    stream = SurveyStream(cfg, earth, rate_hz, marks=marks or (), aids=aids, store=store)
    kind = strategy_class(cfg.strategy)
    # a known point's closure moves samples already corrected; with none to be had (no
    # coordinates given: a point in the file is refused below) a sample is final as soon
    # as the next segment is corrected; a loop closure ("same:N" in the point column)
    # and GNSS fixes after an outage close it as a known point does
    closes = (kind.takes_known_points and (known_points is not None or loops)) or (
        bool(aids) and kind.takes_gnss
    )
    horizon = cfg.max_history + HORIZON_MARGIN if closes else None
    stitcher = Stitcher(horizon, corrects=kind.corrects, store=store)
    if summary is None:
        summary = SummarySink()
        summary.marks(marks or ())
    sinks = [summary, *sinks]
    carried = _Carried()
    seen: set[int] = set()

    def handle(steps):
        for step in steps:
            if step.states is not None:
                stitcher.add(step.states, carried.take(step.start, len(step.states)))
            for seg in step.segments:
                seen.add(int(seg.index))
                stitcher.segment(seg)
                for s in sinks:
                    if hasattr(s, "segment"):
                        s.segment(seg)
            give(stitcher.take())

    def give(done):
        if done is not None:
            for s in sinks:
                s.rows(done, done.extra.get("truth"))

    for chunk in chunks:
        known = known_point_updates(chunk.points, known_points) if chunk.points else []
        if not closes and any(isinstance(k[1], SameAs) for k in known):
            # its closure would move samples already handed out
            raise ValueError(
                "the table closes loops (same:N in its point column): adjust "
                "it with insd adjust, or give --known-points"
            )
        if known and not kind.takes_known_points:
            raise ValueError(f"known points need --strategy smoother (not {cfg.strategy.value})")
        carried.put(({"truth": chunk.truth} if chunk.truth is not None else {}) | chunk.extra)
        own = chunk.marks if marks is None else ()
        if marks is None:
            summary.marks(own)
        for s in sinks[1:]:
            if hasattr(s, "points"):
                s.points(chunk.points)
        handle(stream.feed(chunk.samples, own, known))
        store.release()
    handle(stream.close())
    for done in stitcher.drain():
        give(done)
    for s in sinks[1:]:
        if hasattr(s, "close"):
            s.close()
    return summary.result(stream.navigator, stream.problems, len(seen)), stream


class _Carried:
    """Per-sample columns fed with the samples, handed out with their states (which
    come later, a step at a time, in order)."""

    def __init__(self) -> None:
        self._bufs: dict[str, RowBuffer] = {}
        self._shape: dict[str, tuple] = {}
        self._start = 0  # survey index of the buffers' first row
        self._done = 0  # rows handed out, dropped at the next call (their views live)

    def _drop(self) -> None:
        if self._done:
            for b in self._bufs.values():
                b.drop_front(self._done)
            self._start += self._done
            self._done = 0

    def put(self, cols: dict) -> None:
        self._drop()
        for k, v in cols.items():
            v = np.asarray(v, float)
            if k not in self._bufs:
                self._shape[k] = v.shape[1:]
                self._bufs[k] = RowBuffer(int(np.prod(v.shape[1:], dtype=int)), 1 << 16)
            self._bufs[k].append(v.reshape(len(v), -1))

    def take(self, start: int, m: int) -> dict | None:
        """Rows ``start .. start + m`` (views, valid until the next call)."""
        self._drop()
        if not self._bufs:
            return None
        i = start - self._start
        self._done = i + m
        return {k: b.view()[i : i + m].reshape((m, *self._shape[k])) for k, b in self._bufs.items()}


def auto_file_marks(path, cfg: NavConfig, rows: int = 1 << 16) -> list:
    """``--marks auto`` of a file: the stops found in its data (``ins.stationarity
    .auto_marks``), read in chunks of its own first pass."""
    from ins.stationarity import auto_marks_stream

    return auto_marks_stream((c.samples for c in SampleReader(path, rows, truth=False)), cfg)

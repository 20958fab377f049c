"""Health counters of a source and the counter-continuity check every decoder shares.

Everything that goes wrong on a link is *counted*, never raised: a field crew
wants a number on the status line, not a crashed daemon.

The board's sample counter is the timebase, so one frame that passes its check with a
wild counter (a CRC-16 collision under heavy corruption, a weak ASCII XOR) must not
move it: :class:`CounterTrack` takes a counter reset or a jump only once
``CONFIRM_FRAMES`` consecutive frames agree on it (see docs/protocol.md).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import NamedTuple

import numpy as np

from hal.frames import FrameBlock

# A backward counter step up to this (samples) is a duplicate; further back, a reset.
RESET_WINDOW = 64
# A forward step up to this is a gap taken at once; further, a jump to be confirmed.
JUMP_WINDOW = 64
# Frames in a row (the first one included) that must agree before a reset or a jump
# moves the timebase; at 500 Hz it holds them back 4 ms, only when the counter jumped.
CONFIRM_FRAMES = 3
# Candidate runs followed at once (a wild frame next to a genuine restart, or at start).
MAX_CANDIDATES = 2
# Board restarts kept for take_resets() (a daemon takes them every read).
MAX_RESETS_KEPT = 100


class CounterReset(NamedTuple):
    """A confirmed board restart (the counter went back, or forward by half its range).

    ``counter``: widened counter given to the first frame after it; ``last``: widened
    counter of the last frame before it; ``raw``: the board's raw counter on that first
    frame; ``gap``: widened positions left empty between the two (the downtime, samples,
    from host times; 0 when they are unknown); ``host_time``: receipt time of the first
    frame after it (s, CLOCK_MONOTONIC, None if unknown)."""

    counter: int
    last: int
    raw: int
    gap: int
    host_time: float | None


@dataclass
class Health:
    """Monotonic counters since the source was opened (all ints)."""

    frames: int = 0  # frames accepted and handed out
    bytes: int = 0  # bytes (or CAN messages) received
    invalid_bytes: int = 0  # bytes that were not part of an accepted frame
    crc_errors: int = 0  # well-formed frames whose CRC / checksum failed
    counter_gaps: int = 0  # times the sample counter skipped forward
    lost_frames: int = 0  # samples missing in those gaps
    duplicates: int = 0  # frames dropped because their counter repeated or went back a little
    counter_resets: int = 0  # confirmed large backward jumps (board restarted): rebased
    reset_gap_frames: int = 0  # widened samples left empty across those restarts (downtime)
    unconfirmed_frames: int = 0  # frames dropped: their counter jumped, the next ones disagreed
    din_mismatch: int = 0  # CAN samples whose frames disagreed on din (the DBC's din frame wins)
    bus_errors: int = 0  # CAN error frames / bus errors
    missing_partner: int = 0  # CAN frames whose partner (same counter) never came
    unknown_messages: int = 0  # CAN messages with an id not in the DBC
    read_errors: int = 0  # I/O errors from the device
    reconnects: int = 0  # times the device was reopened after vanishing

    def __post_init__(self) -> None:
        self._resets: list[CounterReset] = []  # not a counter: taken by the daemon

    def as_dict(self) -> dict[str, int]:
        return asdict(self)

    def add(self, other: Health) -> None:
        for k, v in asdict(other).items():
            setattr(self, k, getattr(self, k) + v)

    def note_reset(self, reset: CounterReset) -> None:
        self._resets.append(reset)
        del self._resets[:-MAX_RESETS_KEPT]

    def take_resets(self) -> list[CounterReset]:
        """The board restarts confirmed since the last call (oldest first)."""
        out, self._resets = self._resets, []
        return out


class _Run:
    """Frames whose counter jumped, held until CONFIRM_FRAMES of them agree.

    ``rel``: widened offsets of the frames from the first one; ``idx``: indices of the
    held frames in the batch being processed; ``held``: those of earlier batches (their
    ``counter`` holds ``rel``)."""

    __slots__ = (
        "first_raw",
        "first_host",
        "first_t",
        "last_raw",
        "last_host",
        "last_t",
        "rel",
        "idx",
        "held",
    )

    def __init__(self, raw: int, host, t, i: int):
        self.first_raw = self.last_raw = raw
        self.first_host = self.last_host = host
        self.first_t = self.last_t = t
        self.rel = [0]
        self.idx = [i]
        self.held: FrameBlock | None = None

    def __len__(self) -> int:
        return len(self.rel)


class CounterTrack:
    """Widen raw counters, count gaps, drop duplicates and unconfirmed jumps, rebase
    after a confirmed reset.

    Steps of 1..JUMP_WINDOW samples (a gap, counted) are taken at once, vectorised:
    the common path. A step back of less than RESET_WINDOW is a duplicate (dropped).
    Any other step (a reset, a jump, or the first frames of all) opens a candidate run
    that is held back until CONFIRM_FRAMES frames in a row agree; a frame that continues
    the old counter instead drops the candidates (``unconfirmed_frames``). A confirmed
    forward jump is a gap; a confirmed reset (back by RESET_WINDOW or more, or forward by
    half the counter range or more: the same thing modulo 2**bits) continues after the
    old frames by the elapsed host time when ``rate_hz`` and host times are known
    (``reset_gap_frames``), else adjacent, and is reported (:meth:`take_resets`).
    """

    def __init__(self, health: Health, bits: int = 32, rate_hz: float | None = None):
        self.health = health
        self.bits = bits
        self.mod = 1 << bits
        self.half = 1 << (bits - 1)
        self.rate_hz = rate_hz
        self.last: int | None = None  # last widened counter handed out
        self._last_raw = 0  # its raw counter (mod 2**bits)
        self._last_host: float | None = None  # host time of the read that carried it, s
        self._last_t: float | None = None  # its estimated sample time (host clock), s
        self._runs: list[_Run] = []

    @property
    def expected_raw(self) -> int | None:
        """The raw counter the next frame should carry (None before the first frame)."""
        if self._runs:
            return (self._runs[-1].last_raw + 1) % self.mod
        return None if self.last is None else (self._last_raw + 1) % self.mod

    def take_resets(self) -> list[CounterReset]:
        """The board restarts confirmed since the last call (see :class:`CounterReset`)."""
        return self.health.take_resets()

    # ------------------------------------------------------------------ steps
    def _step(self, d: int, dt: float | None) -> int:
        """The widened step for a raw difference ``d`` over ``dt`` s of host time: the
        nearest modulo 2**bits, or, after a silence longer than half a wrap, the wrap
        count closest to the elapsed time (a 12-bit CAN counter wraps every 8.2 s)."""
        d %= self.mod
        if self.rate_hz and dt is not None and dt * self.rate_hz > self.half:
            expect = dt * self.rate_hz
            return d + self.mod * round((expect - d) / self.mod)
        return d - self.mod if d >= self.half else d

    @staticmethod
    def _dt(a: float | None, b: float | None) -> float | None:
        return None if a is None or b is None else a - b

    # ------------------------------------------------------------------ frames
    def accept(
        self,
        raw,
        host_time: float | None,
        counts: np.ndarray,
        din: np.ndarray,
        steady: bool = False,
    ) -> FrameBlock:
        """The frames to hand out, of ``raw`` (k,) counters with their ``counts`` (k, nch)
        int32 and ``din`` (k,) uint16, received at ``host_time`` (s, CLOCK_MONOTONIC):
        a :class:`FrameBlock` with widened counters, in order, possibly with frames held
        from earlier calls first and without those held now. ``steady``: the caller
        found each counter of ``raw`` to be the one before's plus one (modulo 2**bits),
        which spares the check."""
        raw = np.asarray(raw, dtype=np.int64) & (self.mod - 1)
        n = raw.size
        if self.last is not None and not self._runs and n:
            dt = self._dt(host_time, self._last_host)
            long_silence = self.rate_hz and dt is not None and dt * self.rate_hz > self.half
            if not long_silence:
                last = self.last
                # every step 1, the usual read, in the fewest numpy calls and none of
                # numpy's Python-level ones (np.diff, .all: 30 us each on the daemon's
                # cold caches, against 10 for a ufunc)
                if raw[0] == (self._last_raw + 1) & (self.mod - 1) and (
                    steady or np.logical_and.reduce(raw[1:] - raw[:-1] == 1)
                ):
                    wide = np.arange(last + 1, last + 1 + n, dtype=np.int64)
                else:
                    # step - 1 modulo 2**bits: 0 .. JUMP_WINDOW-1 for a good step
                    # (np.diff with prepend= concatenates first: 15 us a read)
                    u = np.empty(n, dtype=np.int64)
                    u[0] = raw[0] - self._last_raw
                    np.subtract(raw[1:], raw[:-1], out=u[1:])
                    u -= 1
                    u &= self.mod - 1
                    if not (u < JUMP_WINDOW).all():  # a jump or a duplicate
                        return self._slow(raw, host_time, counts, din)
                    wide = np.cumsum(u)
                    wide += last + np.arange(1, n + 1)
                    gaps = int(np.count_nonzero(u))
                    if gaps:
                        self.health.counter_gaps += gaps
                        self.health.lost_frames += int(u.sum())
                self._settle(int(wide[-1]), int(raw[-1]), host_time, host_time)
                host = np.empty(n)  # np.full is Python-level (above)
                host.fill(host_time)
                return FrameBlock(wide, host, counts, din)
        return self._slow(raw, host_time, counts, din)

    def _settle(self, wide: int, raw: int, host, t) -> None:
        self.last, self._last_raw, self._last_host, self._last_t = wide, raw, host, t

    def _slow(self, raw, host, counts, din) -> FrameBlock:
        n = raw.size
        h = self.health
        wide = np.zeros(n, dtype=np.int64)
        keep = np.zeros(n, dtype=bool)
        released: list[FrameBlock] = []
        # a chain of good steps from frame i to i+1 (where the previous frame was taken)
        ok_next = ((np.diff(raw) - 1) & (self.mod - 1)) < JUMP_WINDOW
        breaks = np.flatnonzero(~ok_next) + 1  # frames whose step from the previous is odd
        rate = self.rate_hz
        runs = self._runs
        i = 0
        while i < n:
            r = int(raw[i])
            t = host if host is None or not rate else host - (n - 1 - i) / rate
            if self.last is not None:
                s_old = s = self._step(r - self._last_raw, self._dt(host, self._last_host))
                if 1 <= s <= JUMP_WINDOW:
                    self._drop_runs(runs)
                    j = (
                        int(breaks[np.searchsorted(breaks, i, "right")])
                        if breaks.size and breaks[-1] > i
                        else n
                    )
                    steps = np.empty(j - i, dtype=np.int64)
                    steps[0] = s
                    steps[1:] = ((np.diff(raw[i:j]) - 1) & (self.mod - 1)) + 1
                    wide[i:j] = self.last + np.cumsum(steps)
                    keep[i:j] = True
                    big = steps > 1
                    if big.any():
                        h.counter_gaps += int(big.sum())
                        h.lost_frames += int((steps[big] - 1).sum())
                    tj = host if host is None or not rate else host - (n - j) / rate
                    self._settle(int(wide[j - 1]), int(raw[j - 1]), host, tj)
                    i = j
                    continue
            else:
                s_old = None
            # a frame that carries a candidate run on is its evidence, even close behind
            # the old counter (a restart soon after the board's start)
            for run in runs:
                s = self._step(r - run.last_raw, self._dt(host, run.last_host))
                if 1 <= s <= JUMP_WINDOW:
                    run.rel.append(run.rel[-1] + s)
                    run.idx.append(i)
                    run.last_raw, run.last_host, run.last_t = r, host, t
                    if len(run) >= CONFIRM_FRAMES:
                        runs.remove(run)
                        self._drop_runs(runs)
                        released += self._confirm(run, wide, keep)
                    break
                if -RESET_WINDOW < s <= 0:
                    h.duplicates += 1
                    break
            else:
                if s_old is not None and -RESET_WINDOW < s_old <= 0:
                    h.duplicates += 1
                    i += 1
                    continue
                if len(runs) >= MAX_CANDIDATES:
                    h.unconfirmed_frames += len(runs.pop(0))
                runs.append(_Run(r, host, t, i))
            i += 1
        for run in runs:  # still unconfirmed: keep their frames for the next read
            if run.idx:
                piece = FrameBlock(
                    np.array(run.rel[len(run) - len(run.idx) :], dtype=np.int64),
                    np.full(len(run.idx), np.nan if host is None else host),
                    counts[run.idx].copy(),
                    din[run.idx].copy(),
                )
                run.held = piece if run.held is None else FrameBlock.concat([run.held, piece])
                run.idx = []
        blk = FrameBlock(wide, np.full(n, np.nan if host is None else host), counts, din)[keep]
        return FrameBlock.concat(released + [blk]) if released else blk

    def _drop_runs(self, runs: list[_Run]) -> None:
        for run in runs:
            self.health.unconfirmed_frames += len(run)
        runs.clear()

    def _confirm(self, run: _Run, wide: np.ndarray, keep: np.ndarray) -> list[FrameBlock]:
        """Take a confirmed run: place it on the timebase, count what it means."""
        h = self.health
        if self.last is None:  # the very first frames
            base = run.first_raw
        else:
            s = self._step(
                run.first_raw - self._last_raw, self._dt(run.first_host, self._last_host)
            )
            if s > 0:  # a forward jump: the board skipped samples (or the link lost them)
                base = self.last + s
                h.counter_gaps += 1
                h.lost_frames += s - 1
            else:  # a restart: continue after the old frames, by host time if known
                step = 1
                dt = self._dt(run.first_t, self._last_t)
                if self.rate_hz and dt is not None:
                    step = max(1, round(dt * self.rate_hz))
                base = self.last + step
                h.counter_resets += 1
                h.reset_gap_frames += step - 1
                h.note_reset(CounterReset(base, self.last, run.first_raw, step - 1, run.first_host))
        rel = np.asarray(run.rel, dtype=np.int64)
        inner = np.diff(rel)
        big = inner > 1
        if big.any():
            h.counter_gaps += int(big.sum())
            h.lost_frames += int((inner[big] - 1).sum())
        out = []
        if run.held is not None:
            held = run.held
            out.append(FrameBlock(base + held.counter, held.host_time, held.counts, held.din))
        if run.idx:
            wide[run.idx] = base + rel[len(rel) - len(run.idx) :]
            keep[run.idx] = True
        self._settle(base + int(rel[-1]), run.last_raw, run.last_host, run.last_t)
        return out

"""Health counters of a source and the counter-continuity check every decoder shares.

Everything that goes wrong on a link is *counted*, never raised: a field crew
wants a number on the status line, not a crashed daemon.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from hal.frames import CounterWidener

# A backward counter step larger than this (samples) is a board reset, smaller a duplicate.
RESET_WINDOW = 64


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
    counter_resets: int = 0  # large backward jumps (board restarted): counter rebased
    bus_errors: int = 0  # CAN error frames / bus errors
    missing_partner: int = 0  # CAN frames whose partner (same counter) never came
    unknown_messages: int = 0  # CAN messages with an id not in the DBC
    read_errors: int = 0  # I/O errors from the device
    reconnects: int = 0  # times the device was reopened after vanishing

    def as_dict(self) -> dict[str, int]:
        return asdict(self)

    def add(self, other: Health) -> None:
        for k, v in asdict(other).items():
            setattr(self, k, getattr(self, k) + v)


class CounterTrack:
    """Widen raw counters, count gaps, drop duplicates, rebase after a reset."""

    def __init__(self, health: Health, bits: int = 32, rate_hz: float | None = None):
        self.health = health
        self.widener = CounterWidener(bits, rate_hz)
        self.offset = 0  # added to the widened raw counter; moves only on a board reset
        self.last: int | None = None  # last widened counter handed out

    def process(self, raw: np.ndarray, host_time: float | None = None):
        """Return ``(wide, keep)``: int64 widened counters and a bool mask of the frames
        to hand out (``False`` for duplicates)."""
        prev = self.last
        wide = self.widener.widen(raw, host_time) + self.offset
        keep = np.ones(wide.size, dtype=bool)
        if wide.size == 0:
            return wide, keep
        steps = np.diff(wide, prepend=(wide[0] - 1) if prev is None else prev)
        if (steps <= 0).any():
            wide, keep = self._slow(wide, prev)
            steps = np.diff(wide[keep], prepend=(wide[0] - 1) if prev is None else prev)
        gaps = steps > 1
        if gaps.any():
            self.health.counter_gaps += int(gaps.sum())
            self.health.lost_frames += int((steps[gaps] - 1).sum())
        kept = wide[keep]
        if kept.size:
            self.last = int(kept[-1])
        return wide, keep

    def _slow(self, wide: np.ndarray, prev: int | None):
        wide = wide.copy()
        keep = np.ones(wide.size, dtype=bool)
        last = (int(wide[0]) - 1) if prev is None else prev
        for i in range(wide.size):
            s = int(wide[i]) - last
            if s >= 1:
                last = int(wide[i])
            elif s > -RESET_WINDOW:
                keep[i] = False
                self.health.duplicates += 1
            else:
                # Board restarted: keep the timebase monotonic, flag it.
                self.health.counter_resets += 1
                shift = last + 1 - int(wide[i])
                self.offset += shift
                wide[i:] += shift
                last = int(wide[i])
        return wide, keep

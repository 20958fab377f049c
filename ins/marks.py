"""Marks, phases and the checks that keep them in order.

Marks (stop, go) are times on the samples' timebase (s). A mark takes effect on the
first sample at or after its time (the sample where the button input changed): a
stop sample is the last one integrated in its segment, a go sample the first.

Phases of the navigator: ``ALIGN`` (the standstill before the first go: leveling),
``MOVING`` (segment n), ``STOPPED`` (the stay after segment n).
"""

from __future__ import annotations

from enum import IntEnum, StrEnum

EPS_T = 1e-9  # s: a mark at a sample's time belongs to that sample


class Mark(StrEnum):
    """The kind of a button mark (equal to its string: ``Mark.STOP == "stop"``)."""

    STOP = "stop"
    GO = "go"


class Phase(IntEnum):
    """The navigator's phase (stored per sample as uint8)."""

    ALIGN = 0
    MOVING = 1
    STOPPED = 2

    @property
    def label(self) -> str:
        """ "align", "moving" or "stopped" (as the stream's messages name it)."""
        return PHASE_NAMES[self]


PHASE_NAMES = ("align", "moving", "stopped")


class MarkError(ValueError):
    """A stop/go mark that contradicts the survey so far; the navigator ignores it."""


def mark_kind(kind) -> Mark:
    """``kind`` as a Mark, or MarkError naming it."""
    try:
        return Mark(kind)
    except ValueError:
        raise MarkError(f"mark kind {kind!r}: expected 'stop' or 'go'") from None


def check_marks(marks, t_first: float, t_last: float) -> list[tuple[Mark, float]]:
    """Marks sorted by time, or MarkError naming the first that cannot be right."""
    out = sorted(((mark_kind(k), float(t)) for k, t in marks), key=lambda m: m[1])
    for kind, t in out:
        where = f"{kind} mark at t={t:.3f} s is"
        if t < t_first - EPS_T:
            raise MarkError(f"{where} before the first sample ({t_first:.3f} s)")
        if t > t_last + EPS_T:
            raise MarkError(f"{where} after the last sample ({t_last:.3f} s)")
    return out

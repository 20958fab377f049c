"""A small progress bar on stderr (no dependency): redrawn in place on a terminal,
a line every tenth of the way otherwise (logs, CI)."""

from __future__ import annotations

import sys
import time


class Progress:
    def __init__(self, total: int, label: str = "", stream=None, width: int = 30) -> None:
        self.total, self.label, self.width = max(total, 1), label, width
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.done = 0
        self.t0 = time.monotonic()
        self._last_tenth = -1

    def update(self, n: int = 1) -> None:
        self.done = min(self.done + n, self.total)
        tenth = 10 * self.done // self.total
        if self.tty:
            self._draw("\r")
        elif tenth != self._last_tenth:
            self._draw("", "\n")
        self._last_tenth = tenth

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()

    @property
    def elapsed(self) -> float:
        return time.monotonic() - self.t0

    def _draw(self, head: str, tail: str = "") -> None:
        frac = self.done / self.total
        fill = int(round(frac * self.width))
        el = self.elapsed
        eta = el / frac - el if frac > 0 else 0.0
        self.stream.write(
            f"{head}{self.label}[{'#' * fill}{'.' * (self.width - fill)}] "
            f"{self.done}/{self.total} {el:5.0f} s elapsed, ~{eta:4.0f} s left{tail}"
        )
        self.stream.flush()

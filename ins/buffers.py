"""A growable, preallocated row buffer: amortised O(1) appends, no per-sample
allocation once warm; and :class:`Store`, where a survey's long records live."""

from __future__ import annotations

import numpy as np


def enlarged(a: np.ndarray, rows: int, n: int) -> np.ndarray:
    """``a`` with room for ``rows`` rows, its first ``n`` kept. In place where nothing
    else holds it (``ndarray.resize``, a realloc: a large block's pages are moved, not
    copied, so a long buffer is not held twice as it grows); a copy where a view of it
    is held."""
    try:
        a.resize((rows, *a.shape[1:]))  # refused (ValueError) while a view of it lives
        return a
    except ValueError:
        grown = np.empty((rows, *a.shape[1:]), a.dtype)
        grown[:n] = a[:n]
        return grown


def shift_front(a: np.ndarray, k: int, n: int) -> None:
    """Rows ``k .. n`` of ``a`` moved to ``0 .. n - k``, in place. In pieces of ``k``
    rows, none overlapping its source: numpy copies an overlapping assignment through a
    temporary the size of the move (allocated, its pages faulted in, and copied twice),
    which made a smoother's stop cost twice as much as the rows it keeps. A move of
    more than eight pieces goes through numpy's temporary as before."""
    if k <= 0:
        return
    if n - k > 8 * k:
        a[: n - k] = a[k:n]
        return
    for i in range(0, n - k, k):
        j = min(i + k, n - k)
        a[i:j] = a[k + i : k + j]


class Store:
    """Where the records that grow with a traverse live: the smoother's epochs and
    samples, its smoothing's results, the stitcher's rows not yet final. This one is
    memory (numpy's); the office adjustment of a long traverse gives one whose arrays lie
    in files (``daq.post.spill``: ``ins`` only asks it for arrays, and tells it, with
    ``release``, where what was written may leave memory)."""

    def empty(self, shape, dtype=float) -> np.ndarray:
        return np.empty(shape, dtype)

    def enlarged(self, a: np.ndarray, rows: int, n: int) -> np.ndarray:
        """:func:`enlarged` (or shrunk to ``rows``)."""
        return enlarged(a, rows, n)

    def copy(self, a: np.ndarray) -> np.ndarray:
        return a.copy()

    def pieces(self, lengths, tail: tuple = (), dtype=float) -> list[np.ndarray]:
        """Arrays of ``lengths`` rows of shape ``tail`` each (a smoothing's segments):
        here each of its own; a store of files may cut them from one."""
        return [self.empty((k, *tail), dtype) for k in lengths]

    def release(self) -> None:
        """What was written so far need not stay in memory (memory: nothing to do)."""


#: the arrays in memory, everywhere but where a caller gives another store
MEMORY = Store()


class RowBuffer:
    """Rows of ``width`` float64 values; ``view()`` is the filled part (no copy). Its
    rows in ``store`` (default: memory)."""

    def __init__(self, width: int, capacity: int = 4096, store: Store = MEMORY) -> None:
        self.store = store
        self._data = store.empty((capacity, width))
        self.n = 0

    def append(self, rows: np.ndarray) -> None:
        m = rows.shape[0]
        if self.n + m > self._data.shape[0]:
            cap = max(3 * self._data.shape[0] // 2, self.n + m)
            data, self._data = self._data, None  # no reference of ours left: in place
            self._data = self.store.enlarged(data, cap, self.n)
        self._data[self.n : self.n + m] = rows
        self.n += m

    def view(self) -> np.ndarray:
        return self._data[: self.n]

    def truncate(self, n: int) -> None:
        self.n = min(self.n, n)

    def drop_front(self, keep_from: int) -> None:
        """Keep rows from ``keep_from`` on (moved to the front)."""
        rest = self.n - keep_from
        if self._data.shape[0] > 2 * rest + 4096:  # a peak long gone is not kept
            self._data = self.store.copy(self._data[keep_from : self.n])
        else:
            shift_front(self._data, keep_from, self.n)
        self.n = rest

    def clear(self) -> None:
        self.n = 0

"""The surveyed trajectory, stitched as the survey streams: real-time states in, each
sample's corrected position out once no later correction can change it.

A corrected segment (``ins.results.Segment``) replaces the positions of its samples,
and the stay after it is held at its last position until the next segment begins
(``stitch`` over a whole survey). Streamed, a sample is final once the segment after
its own is corrected (the smoother republishes from the previous stay's settle point,
inside the stay), and, where a known point can spread its closure back
(``horizon``, s: the smoother's ``max_history``), once it is that far behind the
newest sample. What is held is the samples not yet final: a segment or two, and the
horizon; not the survey.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .buffers import MEMORY, Store, shift_front
from .marks import EPS_T, Phase
from .results import Segment, StateBlock

_STATE_FIELDS = tuple(StateBlock.__dataclass_fields__)


@dataclass
class Stitched:
    """Final samples ``start ..`` of the survey: their real-time ``states`` (owned), the
    corrected positions ``pos`` (n, 3) m in the fixed frame, the 1-sigma ``sigma_h`` and
    ``sigma_v`` (n,) m (the smoother's where it gave them, else the real-time ones) and
    the caller's ``extra`` columns given with them."""

    start: int
    states: StateBlock
    pos: np.ndarray
    sigma_h: np.ndarray
    sigma_v: np.ndarray
    extra: dict

    def __len__(self) -> int:
        return len(self.states)


class Stitcher:
    """See the module docstring. ``corrects``: False for a strategy that never corrects
    (its samples are final as they come); ``store``: where the rows held lie
    (``ins.buffers.Store``: a whole traverse held for its closure may lie in files)."""

    def __init__(
        self, horizon: float | None = None, corrects: bool = True, store: Store = MEMORY
    ) -> None:
        self.horizon = horizon
        self.corrects = corrects
        self.store = store
        self._cols: dict[str, np.ndarray] = {}
        self._n = 0
        self.start = 0  # survey index of the first row held
        self._done = 0  # the highest segment index corrected
        self._held: tuple[int, np.ndarray] | None = None  # (segment, end) of the latest stay

    def __len__(self) -> int:
        return self._n

    # ------------------------------------------------------------------ in
    def add(self, states: StateBlock, extra: dict | None = None) -> None:
        """Append a batch's states (copied) and per-sample ``extra`` columns."""
        m = len(states)
        if m == 0:
            return
        rows = {f: getattr(states, f) for f in _STATE_FIELDS}
        rows["corr_pos"] = states.pos
        rows["corr_sigma_h"] = states.sigma_h
        rows["corr_sigma_v"] = states.sigma_v
        for k, v in (extra or {}).items():
            rows["x_" + k] = v
        if not self._cols:
            self._cols = {
                k: self.store.empty((max(m, 4096), *np.shape(v)[1:]), np.asarray(v).dtype)
                for k, v in rows.items()
            }
        elif self._n + m > len(self._cols["t"]):
            # by a quarter, in place (realloc moves a large block's pages, no copy): what
            # is held stays close to what the horizon and a batch need
            cap = max(len(self._cols["t"]) * 5 // 4, self._n + m)
            for k in list(self._cols):
                self._cols[k] = self.store.enlarged(self._cols.pop(k), cap, self._n)
        lo = self._n
        for k, v in rows.items():
            self._cols[k][lo : lo + m] = v
        self._n += m
        if self._held is not None:
            # the stay of the latest corrected segment goes on: held at its end
            s, end = self._held
            seg = self._cols["segment"][lo : self._n]
            later = np.flatnonzero(seg > s)
            k = lo + (int(later[0]) if later.size else m)
            self._cols["corr_pos"][lo:k] = end
            if later.size:
                self._held = None

    def segment(self, seg: Segment) -> None:
        """A corrected segment (or one republished): its samples take its positions (and
        1-sigma, where it has them), and its stay, held and to come, its end."""
        if len(seg.t) == 0:
            return
        c, n = self._cols, self._n
        t = c["t"][:n]
        a = int(np.searchsorted(t, seg.t[0] - EPS_T))
        if a == 0 and self.start > 0 and n and seg.t[0] < t[0] - EPS_T:
            raise RuntimeError(
                f"stitch: segment {seg.index} reaches back to t={seg.t[0]:.3f} s, "
                "before the samples already final"
            )
        b = min(a + len(seg.t), n)
        c["corr_pos"][a:b] = seg.pos[: b - a]
        if seg.sigma_h is not None:
            c["corr_sigma_h"][a:b] = seg.sigma_h[: b - a]
        if seg.sigma_v is not None:
            c["corr_sigma_v"][a:b] = seg.sigma_v[: b - a]
        end = np.array(seg.pos[-1], float)
        # the first sample of a later segment (the numbers do not decrease: a search, not
        # a scan of every sample held, which a traverse held whole made quadratic)
        stop = b + int(np.searchsorted(c["segment"][b:n], seg.index, "right"))
        later = stop < n
        c["corr_pos"][b:stop] = end
        if not later and (self._held is None or seg.index >= self._held[0]):
            self._held = (int(seg.index), end)
        self._done = max(self._done, int(seg.index))
        self.store.release()

    # ------------------------------------------------------------------ out
    def take(self, final: bool = False) -> Stitched | None:
        """The samples that became final since the last call (all of them with
        ``final``: the survey is over), or None."""
        n = self._n
        if final or not self.corrects:
            f = n
        else:
            # a segment's samples are final once the next one is corrected
            f = int(np.searchsorted(self._cols["segment"][:n], self._done, "left")) if n else 0
            if self.horizon is not None and f:
                t = self._cols["t"][:n]
                newest = np.nanmax(t[-min(n, 64) :]) if n else -math.inf
                f = min(f, int(np.searchsorted(t, newest - self.horizon)))
        if f == 0:
            return None
        c = self._cols
        out = {k: a[:f].copy() for k, a in c.items()}
        rest = n - f
        for a in c.values():
            shift_front(a, f, n)
        self._n = rest
        start, self.start = self.start, self.start + f
        return _stitched(start, out)

    def drain(self, piece: int = 1 << 18):
        """``take(final=True)`` in pieces of about ``piece`` samples, in order (a
        traverse held whole for its closure is not copied out at once), each cut at a
        sample in motion: a stay is in one piece, and what a sink sums over it (a stop's
        mean) is summed as over the whole."""
        n = self._n
        if n <= piece:
            done = self.take(final=True)
            if done is not None:
                yield done
            return
        c, i = self._cols, 0
        while i < n:
            j = min(i + piece, n)
            while j < n:  # on to the next sample in motion
                moving = np.flatnonzero(c["phase"][j : j + piece] == Phase.MOVING)
                if moving.size:
                    j += int(moving[0])
                    break
                j = min(j + piece, n)
            yield _stitched(self.start + i, {k: a[i:j].copy() for k, a in c.items()})
            self.store.release()
            i = j
        self._n = 0
        self.start += n


def _stitched(start: int, out: dict) -> Stitched:
    """The columns ``out`` (copies) of the samples from ``start`` on as a :class:`Stitched`."""
    st = StateBlock(*(out[k] for k in _STATE_FIELDS))
    extra = {k[2:]: v for k, v in out.items() if k.startswith("x_")}
    return Stitched(start, st, out["corr_pos"], out["corr_sigma_h"], out["corr_sigma_v"], extra)


def stitch(states: StateBlock, segments: list[Segment]) -> np.ndarray:
    """Positions (n, 3) m of a whole survey's ``states`` with each segment replaced by its
    corrected version and each stay held at the corrected stop position."""
    return stitch_sigma(states, segments)[0]


def stitch_sigma(states: StateBlock, segments: list[Segment]):
    """``stitch``'s positions and their 1-sigma, horizontal and vertical (n,) m: the
    smoother's where it gave them, else the real-time ones."""
    s = Stitcher()
    s.add(states)
    for seg in segments:
        s.segment(seg)
    done = s.take(final=True)
    if done is None:
        return np.zeros((0, 3)), np.zeros(0), np.zeros(0)
    return done.pos, done.sigma_h, done.sigma_v

"""A whole survey at once: the post-processing face of the navigator.

``run_survey`` checks the marks against the data (clear errors, not surprises
half-way), feeds the navigator in batches, and returns the real-time states, the
corrected segments and the trajectory stitched from them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .config import NavConfig
from .marks import EPS_T, Mark, check_marks
from .navigator import Navigator, make_navigator
from .results import Segment, StateBlock

BATCH = 1 << 16  # samples per navigator call of a whole survey


@dataclass
class SurveyResult:
    states: StateBlock  # real-time states, one per sample (owned copies)
    segments: list[Segment]
    corrected: np.ndarray  # (n, 3) positions after the ZUPT of each segment
    navigator: Navigator
    problems: list[str] = field(default_factory=list)
    marks: list = field(default_factory=list)  # the marks used (after refinement)

    def end_index(self, marks) -> int:
        """Index of the sample at the final stop (the survey's end point), or the
        last sample when there is no stop mark."""
        stops = [t for kind, t in marks if kind == Mark.STOP]
        if not stops:
            return len(self.states) - 1
        k = int(np.searchsorted(self.states.t, stops[-1] - EPS_T))
        return min(k, len(self.states) - 1)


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
    measured from them)."""
    samples = np.ascontiguousarray(samples, dtype=np.float64)
    if samples.ndim != 2 or samples.shape[1] != 7 or samples.shape[0] == 0:
        raise ValueError(f"samples: expected a non-empty (n, 7) array, got {samples.shape}")
    finite_t = samples[np.isfinite(samples[:, 0]), 0]
    if finite_t.size == 0:
        raise ValueError("samples: no sample has a finite time")
    config = config or NavConfig()
    nav = make_navigator(config, earth, rate_hz)
    problems: list[str] = []
    if isinstance(marks, str):
        if marks != "auto":
            raise ValueError(f"marks: {marks!r}: expected a list of (kind, t) or 'auto'")
        from .stationarity import auto_marks

        marks = auto_marks(samples, config)
    marks = check_marks(marks, float(finite_t.min()), float(finite_t.max()))
    if nav.strategy.refines_marks and config.refine_marks and marks:
        from .stationarity import refine_marks

        marks, notes = refine_marks(samples, marks, config)
        problems += notes
    for kind, t in marks:
        nav.mark(kind, t)
    known = sorted(known_points or (), key=lambda k: k[0])
    cuts = [int(np.searchsorted(samples[:, 0], k[0])) for k in known]
    # the navigator is batch-invariant: batches bound its work buffers, and each
    # batch's states go straight into the survey's (no list of copies to join)
    step = batch or BATCH
    i, n = 0, samples.shape[0]
    states = None
    while i < n:
        j = min(i + step, n)
        if cuts and cuts[0] < j:
            j = max(cuts[0], i)
        if j > i:
            block = nav.process(samples[i:j])
            if states is None:
                states = StateBlock.empty(n, block)
            states.put(i, block)
        while cuts and cuts[0] <= j:
            cuts.pop(0)
            _, r, sigma = known.pop(0)
            nav.known_point(r, sigma)
        i = j
    nav.finish()
    segments = nav.pop_segments()
    problems += nav.problems
    return SurveyResult(states, segments, stitch(states, segments), nav, problems, marks)


def stitch(states: StateBlock, segments: list[Segment]) -> np.ndarray:
    """Positions with each segment replaced by its corrected version and each stay
    held at the corrected stop position."""
    pos = states.pos.copy()
    for seg in segments:
        a = int(np.searchsorted(states.t, seg.t[0] - EPS_T))
        b = min(a + len(seg.t), len(pos))
        pos[a:b] = seg.pos[: b - a]
        later = np.nonzero((states.segment > seg.index) & (np.arange(len(pos)) >= b))[0]
        end = later[0] if later.size else len(pos)
        pos[b:end] = seg.pos[-1]
    return pos

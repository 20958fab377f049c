"""A whole survey at once: the post-processing face of the navigator.

``run_survey`` checks the marks against the data (clear errors, not surprises
half-way), feeds the navigator in batches, and returns the real-time states, the
corrected segments and the trajectory stitched from them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .navigator import EPS_T, MarkError, NavConfig, Navigator, Segment, StateBlock


@dataclass
class SurveyResult:
    states: StateBlock  # real-time states, one per sample (owned copies)
    segments: list[Segment]
    corrected: np.ndarray  # (n, 3) positions after the ZUPT of each segment
    navigator: Navigator
    problems: list[str] = field(default_factory=list)

    def end_index(self, marks) -> int:
        """Index of the sample at the final stop (the survey's end point), or the
        last sample when there is no stop mark."""
        stops = [t for kind, t in marks if kind == "stop"]
        if not stops:
            return len(self.states) - 1
        k = int(np.searchsorted(self.states.t, stops[-1] - EPS_T))
        return min(k, len(self.states) - 1)


def check_marks(marks, t_first: float, t_last: float) -> list[tuple[str, float]]:
    """Marks sorted by time, or MarkError naming the first that cannot be right."""
    out = sorted(((str(k), float(t)) for k, t in marks), key=lambda m: m[1])
    for kind, t in out:
        where = f"{kind} mark at t={t:.3f} s is"
        if t < t_first - EPS_T:
            raise MarkError(f"{where} before the first sample ({t_first:.3f} s)")
        if t > t_last + EPS_T:
            raise MarkError(f"{where} after the last sample ({t_last:.3f} s)")
    return out


def run_survey(
    samples: np.ndarray,
    marks=(),
    config: NavConfig | None = None,
    earth=None,
    batch: int | None = None,
) -> SurveyResult:
    """Process a whole recording (n, 7) with its marks [(kind, t)]."""
    samples = np.ascontiguousarray(samples, dtype=np.float64)
    if samples.ndim != 2 or samples.shape[1] != 7 or samples.shape[0] == 0:
        raise ValueError(f"samples: expected a non-empty (n, 7) array, got {samples.shape}")
    finite_t = samples[np.isfinite(samples[:, 0]), 0]
    if finite_t.size == 0:
        raise ValueError("samples: no sample has a finite time")
    nav = Navigator(config, earth)
    for kind, t in check_marks(marks, float(finite_t.min()), float(finite_t.max())):
        nav.mark(kind, t)
    blocks = []
    step = batch or samples.shape[0]
    for i in range(0, samples.shape[0], step):
        blocks.append(nav.process(samples[i : i + step]).copy())
    states = blocks[0] if len(blocks) == 1 else _concat(blocks)
    segments = nav.pop_segments()
    return SurveyResult(states, segments, stitch(states, segments), nav, list(nav.problems))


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


def _concat(blocks: list[StateBlock]) -> StateBlock:
    return StateBlock(
        *(np.concatenate([getattr(b, f) for b in blocks]) for f in StateBlock.__dataclass_fields__)
    )

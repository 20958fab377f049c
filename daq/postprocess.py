"""Navigating external data: a CSV of samples as a survey (``insd replay FILE.csv``).

The CSV format is README's (``daq.tables``): samples, an optional mark column, known
points by name, truth. Marks from the file or found in the data; the end point is at
the final stop as pressed.
"""

from __future__ import annotations

import numpy as np

from daq.tables import SampleTable
from ins import metrics
from ins.config import NavConfig
from ins.survey import SurveyResult, run_survey


def known_point_updates(points, table: dict) -> list:
    """[(t, r, sigma)] for the CSV's named points ``points`` [(name, t)], from the
    control points ``table`` (name -> KnownPoint)."""
    missing = sorted({name for name, _ in points} - set(table))
    if missing:
        raise ValueError(f"no known point named {', '.join(missing)} in the known points")
    return [(t, table[name].r, table[name].sigma) for name, t in points]


def navigate(table: SampleTable, cfg: NavConfig, auto_marks: bool = False,
             known_points: dict | None = None) -> SurveyResult:  # fmt: skip
    """The survey of a sample table; ValueError/MarkError for what cannot be right."""
    if table.points and known_points is None:
        raise ValueError("the CSV names known points: give --known-points FILE.toml")
    known = known_point_updates(table.points, known_points) if table.points else []
    if known and not _takes_known_points(cfg):
        raise ValueError(f"known points need --strategy smoother (not {cfg.strategy.value})")
    return run_survey(table.samples, "auto" if auto_marks else table.marks, cfg,
                      known_points=known)  # fmt: skip


def _takes_known_points(cfg: NavConfig) -> bool:
    from ins.strategies import strategy_class

    return strategy_class(cfg.strategy).takes_known_points


def summary(table: SampleTable, result: SurveyResult, auto_marks: bool = False) -> dict:
    """The survey's figures (``insd replay --json``): the end point at the final stop
    as pressed (the smoother's refined marks may sit a few samples away), and with a
    truth eps_h, eps_v, max_h."""
    st = result.states
    k = result.end_index(result.marks if auto_marks else table.marks)
    out = {
        "samples": len(st),
        "segments": len({s.index for s in result.segments}),
        "duration_s": float(st.t[-1] - st.t[0]),
        "end_estimate": [float(v) for v in result.corrected[k]],
        "rejected": result.navigator.counts["rejected"],
        "gaps": result.navigator.counts["gaps"],
        "problems": result.problems,
    }
    truth = table.truth
    if truth is not None:
        out["eps_h"] = metrics.eps_h(result.corrected[k], truth[k])
        out["eps_v"] = metrics.eps_v(result.corrected[k], truth[k])
        ok = np.isfinite(truth).all(axis=1)
        out["max_h"] = metrics.max_h(result.corrected[ok], truth[ok])
    return out

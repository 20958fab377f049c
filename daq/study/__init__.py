"""The paper's study in simulation (``insd experiment paper``).

``configs`` lists the set-ups of each study, ``runner`` runs them over a process
pool, ``budget`` is the bias error budget of fig. 9, ``summary`` writes
``results.csv`` and ``summary.md``, ``figures`` the PNGs.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from . import configs as configs_mod
from .configs import INTERVALS, MARK_ERRORS, stop_strategies

NOTES = (
    "Conclusion (5), 'especially together with stop-and-go': read as 'bias correction with "
    "stop-and-go gives the best survey'. Read as 'the correction gains more with stop-and-go' "
    "it is mixed: the off/on ratio is compared per gyro above.",
    "The nonstop error is dominated by the gyro bias left after the 10 s alignment "
    "(the white noise of the gyros averaged over 10 s, then the bias instability), tilting "
    "the platform so that gravity leaks into the horizontal (g ω t³/6); see docs/study.md.",
    "The paper's 1 s bias window re-estimates the gyro biases from 1 s of noisy output at "
    "every stop; a longer window does better (docs/study.md).",
    "Mark timing errors up to ±50 ms change eps_h by less than the seed-to-seed spread; the "
    "simulated trailer starts and stops on smooth (raised-cosine) ramps and each ZUPT "
    "removes any constant acceleration error of its segment, which makes the marks forgiving.",
)
TRACKED_STUDIES = ("speed", "bias")  # plus the 10 m stop-and-go rows of "interval"


def run_paper(
    out,
    seeds: int = 10,
    jobs: int = 2,
    intervals=INTERVALS,
    mark_errors=MARK_ERRORS,
    figures: bool = True,
    budget: bool = True,
    progress: bool = True,
    command: str = "insd experiment paper",
    dask: str | None = None,
) -> dict:
    """Run every study, write results.csv, summary.md and the figures into ``out``.
    Returns {"results", "stats", "studies", "wall", "figures"}."""
    from .runner import run_all
    from .summary import Stats, write_results_csv, write_summary

    t0 = time.monotonic()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    studies = configs_mod.paper_studies(tuple(intervals), tuple(mark_errors))
    studies_of = configs_mod.unique(studies)
    sg = stop_strategies()
    tracked = {
        c
        for c, names in studies_of.items()
        if any(n in TRACKED_STUDIES for n in names)
        or (c.strategy in sg and c.interval == 10.0 and c.mark_error == 0.0)
    }
    results = run_all(list(studies_of), range(1, seeds + 1), jobs, tracked, progress, dask)
    stats = Stats(results)
    tracks = {r["config"]: r["track"] for r in results if "track" in r}
    bud = None
    if budget:
        from .budget import budget as make_budget

        bud = make_budget()
    write_results_csv(out / "results.csv", results, studies_of)
    made: list[str] = []
    notes: list[str] = list(NOTES)
    if figures:
        from .figures import FiguresUnavailable, write_figures

        try:
            made = write_figures(out, stats, tracks, bud, studies)
        except FiguresUnavailable as e:
            print(f"insd experiment: {e}", file=sys.stderr)
            notes.append(f"No figures: {e}.")
    wall = time.monotonic() - t0
    meta = {
        "command": command,
        "runs": len(results),
        "configs": len(studies_of),
        "seeds": seeds,
        "jobs": f"Dask at {dask}" if dask else jobs,
        "wall": wall,
        "figures": made,
    }
    write_summary(out / "summary.md", stats, studies, bud, meta, notes)
    return {"results": results, "stats": stats, "studies": studies, "wall": wall, "figures": made}

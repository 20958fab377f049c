"""How fast this machine runs the navigation: samples per second of the navigator and
the filter and smoother, on the paper route surveyed lap after lap (``insd bench``).
Figures, not pass/fail."""

from __future__ import annotations

import time

import numpy as np

from hal.frames import DEFAULT_RATE_HZ
from ins.config import NavConfig
from ins.navigator import Navigator, make_navigator

RATE = DEFAULT_RATE_HZ  # the benchmarks' surveys are the default board's


def laps_data(laps: int):
    """The paper route surveyed stop-and-go ``laps`` times back to back (samples, marks)."""
    from hal.sim import simulate

    sim = simulate(seed=1)
    period = sim.samples[-1, 0] + 1.0 / RATE
    blocks, marks = [], []
    for lap in range(laps):
        b = sim.samples.copy()
        b[:, 0] += lap * period
        blocks.append(b)
        marks += [(k, t + lap * period) for k, t in sim.marks]
    # each lap starts at rest where the last ended: a later lap's first go follows a stop
    return np.vstack(blocks), marks, sim.earth


def bench_nav(laps: int) -> dict:
    samples, marks, earth = laps_data(laps)
    warm = Navigator(NavConfig(strategy="nonstop", align_seconds=0.01), earth)
    warm.process(samples[:100])  # compile the kernels outside the timing
    out = {"survey_samples": int(len(samples)), "survey_minutes": len(samples) / RATE / 60}
    for batch in (100_000, 50, 1):
        nav = Navigator(NavConfig(strategy="stop-and-go"), earth)
        for m in marks:
            nav.mark(*m)
        n = len(samples) if batch > 1 else min(len(samples), 200_000)
        quarter = []
        t0 = time.perf_counter()
        mark_t = t0
        for i in range(0, n, batch):
            nav.process(samples[i : i + batch])
            if i >= (len(quarter) + 1) * n // 4 - batch and len(quarter) < 3:
                now = time.perf_counter()
                quarter.append(n / 4 / (now - mark_t))
                mark_t = now
        total = time.perf_counter() - t0
        quarter.append(n / 4 / (time.perf_counter() - mark_t))
        out[f"batch_{batch}"] = {
            "samples_per_s": n / total,
            "x_realtime": n / total / RATE,
            "first_quarter": quarter[0],
            "last_quarter": quarter[-1],
        }
    return out


def bench_smoother(laps: int) -> dict:
    """Filter plus smoother (strategy "smoother") over the same laps, whole batches."""
    samples, marks, earth = laps_data(laps)
    warm = Navigator(NavConfig(strategy="nonstop", align_seconds=0.01), earth)
    warm.process(samples[:100])
    warm = make_navigator(NavConfig(strategy="smoother"), earth)
    for m in marks[:4]:
        warm.mark(*m)
    warm.process(samples[: int(marks[3][1] * RATE) + 600])  # compile outside the timing
    warm.finish()
    nav = make_navigator(NavConfig(strategy="smoother"), earth)
    for m in marks:
        nav.mark(*m)
    t0 = time.perf_counter()
    for i in range(0, len(samples), 100_000):
        nav.process(samples[i : i + 100_000])
    nav.finish()
    total = time.perf_counter() - t0
    return {"samples_per_s": len(samples) / total, "segments": len(nav.pop_segments())}


def smoother_batches(laps: int, batch: int = 20) -> dict:
    """Filter plus smoother in batches of ``batch`` samples (a 40 ms read at 500 Hz:
    what the daemon feeds), process CPU time."""
    samples, marks, earth = laps_data(laps)
    nav = make_navigator(NavConfig(strategy="smoother"), earth)
    for m in marks:
        nav.mark(*m)
    nav.process(samples[:batch])
    t0 = time.process_time()
    for i in range(batch, len(samples), batch):
        nav.process(samples[i : i + batch])
    total = time.process_time() - t0
    rate = (len(samples) - batch) / total
    return {"samples_per_s": rate, "cpu_percent_at_500hz": 100.0 * RATE / rate}


#: issue 14's targets for the files benchmark: replay's time over pandas' read of the
#: same CSV, and replay's peak memory
FILE_TARGETS = {"x_pandas": {"stop-and-go": 2.0, "smoother": 5.0}, "replay_peak_rss_mb": 300}


def bench_files(laps: int, workdir) -> dict:
    """The readers and the replay of a survey's CSV: seconds per million samples for
    each reader (insd's CSV and Parquet, pandas' when it is installed) and, for each
    strategy, ``insd replay``'s wall time and peak memory in a process of its own (as a
    user runs it), against the time pandas takes only to read the same CSV."""
    import subprocess
    import sys
    from pathlib import Path

    from daq.tables import SAMPLE_COLUMNS, read_samples, write_table

    samples, marks, _ = laps_data(laps)
    n = len(samples)
    mark = np.full(n, "", dtype=object)
    for kind, t in marks:
        mark[min(int(np.searchsorted(samples[:, 0], t - 1e-9)), n - 1)] = kind
    cols = {c: samples[:, i] for i, c in enumerate(SAMPLE_COLUMNS)} | {"mark": mark}
    work = Path(workdir)
    csv_path, pq_path = work / "survey.csv", work / "survey.parquet"
    write_table(csv_path, cols)
    write_table(pq_path, cols)
    per_m = 1e6 / n

    def best(fn, k=2):
        times = []
        for _ in range(k):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        return min(times)

    read = {"insd csv": best(lambda: read_samples(csv_path)) * per_m,
            "insd parquet": best(lambda: read_samples(pq_path)) * per_m}  # fmt: skip
    try:
        import pandas as pd
    except ImportError:
        pandas_s = None
    else:
        pandas_s = best(lambda: pd.read_csv(csv_path))
        read["pandas csv"] = pandas_s * per_m
    replay = {}
    # a process of its own reports its own peak (a child's ru_maxrss is every child's)
    code = ("import resource, sys; from daq.cli import main; rc = main(sys.argv[1:]); "
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, file=sys.stderr); "
            "sys.exit(rc)")  # fmt: skip
    for strategy in ("stop-and-go", "smoother"):
        t0 = time.perf_counter()
        p = subprocess.run([sys.executable, "-c", code, "replay", str(csv_path), "--json",
                            "--strategy", strategy], check=True, capture_output=True,
                           text=True)  # fmt: skip
        wall = time.perf_counter() - t0
        replay[strategy] = {
            "seconds": wall, "seconds_per_million": wall * per_m,
            "peak_rss_mb": int(p.stderr.split()[-1]) / 1024,  # kB on Linux
            "x_pandas": wall / pandas_s if pandas_s else None,
        }  # fmt: skip
    return {"samples": n, "csv_mb": csv_path.stat().st_size / 1e6,
            "read_seconds_per_million": read, "replay": replay,
            "targets": FILE_TARGETS}  # fmt: skip

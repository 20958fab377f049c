"""How fast this machine runs the navigation: samples per second of the navigator and
the filter and smoother, on the paper route surveyed lap after lap (``insd bench``).
Figures, not pass/fail."""

from __future__ import annotations

import time

import numpy as np

from daq.config import FAKE_ORIGIN
from hal.frames import DEFAULT_RATE_HZ
from ins.config import NavConfig, Strategy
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
    warm = Navigator(NavConfig(strategy=Strategy.NONSTOP, align_seconds=0.01), earth)
    warm.process(samples[:100])  # compile the kernels outside the timing
    out = {"survey_samples": int(len(samples)), "survey_minutes": len(samples) / RATE / 60}
    for batch in (100_000, 50, 1):
        nav = Navigator(NavConfig(strategy=Strategy.STOP_AND_GO), earth)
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
    warm = Navigator(NavConfig(strategy=Strategy.NONSTOP, align_seconds=0.01), earth)
    warm.process(samples[:100])
    warm = make_navigator(NavConfig(strategy=Strategy.SMOOTHER), earth)
    for m in marks[:4]:
        warm.mark(*m)
    warm.process(samples[: int(marks[3][1] * RATE) + 600])  # compile outside the timing
    warm.finish()
    nav = make_navigator(NavConfig(strategy=Strategy.SMOOTHER), earth)
    for m in marks:
        nav.mark(*m)
    t0 = time.perf_counter()
    for i in range(0, len(samples), 100_000):
        nav.process(samples[i : i + 100_000])
    nav.finish()
    total = time.perf_counter() - t0
    return {"samples_per_s": len(samples) / total, "segments": len(nav.pop_segments())}


def daemon_batch(rate: float = RATE) -> int:
    """Frames in one of the daemon's reads at the default ``[daemon] read_period_ms``."""
    from daq.config import DaemonSection

    return round(rate * DaemonSection().read_period_ms / 1000)


def smoother_batches(laps: int, batch: int | None = None) -> dict:
    """Filter plus smoother in batches of ``batch`` samples (None: a read of the default
    ``[daemon] read_period_ms`` at 500 Hz, what the daemon feeds), process CPU time."""
    if batch is None:
        batch = daemon_batch()
    samples, marks, earth = laps_data(laps)
    nav = make_navigator(NavConfig(strategy=Strategy.SMOOTHER), earth)
    for m in marks:
        nav.mark(*m)
    nav.process(samples[:batch])
    t0 = time.process_time()
    for i in range(batch, len(samples), batch):
        nav.process(samples[i : i + batch])
    total = time.process_time() - t0
    rate = (len(samples) - batch) / total
    return {"samples_per_s": rate, "cpu_percent_at_500hz": 100.0 * RATE / rate, "batch": batch}


#: issue 14's targets for the files benchmark: replay's time over pandas' read of the
#: same CSV, and replay's peak memory
FILE_TARGETS = {
    "x_pandas": {Strategy.STOP_AND_GO: 2.0, Strategy.SMOOTHER: 5.0},
    "replay_peak_rss_mb": 300,
}


def bench_files(laps: int, workdir, csv: str | None = None) -> dict:
    """The readers and the replay of a survey's CSV: seconds per million samples for
    each reader (insd's CSV and Parquet, pandas' when it is installed) and, for each
    strategy, ``insd replay``'s wall time and peak memory in a process of its own (as a
    user runs it), against the time pandas takes only to read the same CSV: the best
    of two runs each against the best of the two pandas reads made just before them.

    The CSV is ``laps`` of the paper route with the columns of a field recording (t,
    the six channels, mark), or the file ``csv`` (a user's own; Parquet then not timed).
    """
    from pathlib import Path

    from daq.record.tables import SAMPLE_COLUMNS, read_samples, write_table

    work = Path(workdir)
    if csv is None:
        samples, marks, _ = laps_data(laps)
        n = len(samples)
        mark = np.full(n, "", dtype=object)
        for kind, t in marks:
            mark[min(int(np.searchsorted(samples[:, 0], t - 1e-9)), n - 1)] = kind
        cols = {c: samples[:, i] for i, c in enumerate(SAMPLE_COLUMNS)} | {"mark": mark}
        csv_path, pq_path = work / "survey.csv", work / "survey.parquet"
        write_table(csv_path, cols)
        write_table(pq_path, cols)
    else:
        csv_path, pq_path = Path(csv), None
        n = len(read_samples(csv_path).samples)
    per_m = 1e6 / n

    def best(fn, k=2):
        times = []
        for _ in range(k):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        return min(times)

    read = {"insd csv": best(lambda: read_samples(csv_path)) * per_m}
    if pq_path is not None:
        read["insd parquet"] = best(lambda: read_samples(pq_path)) * per_m
    try:
        import pandas as pd
    except ImportError:
        pandas_read = None
    else:

        def pandas_read():
            return best(lambda: pd.read_csv(csv_path), 1)

    replay, pandas_all = {}, []
    for strategy in (Strategy.STOP_AND_GO, Strategy.SMOOTHER):
        # the best of two, each beside a read of pandas' of its own: the machine's speed
        # drifts over a minute, and what is compared is then measured in the same one
        runs, beside = [], []
        for _ in range(2):
            if pandas_read is not None:
                beside.append(pandas_read())
            runs.append(_peak_run(["replay", str(csv_path), "--json", "--strategy", strategy]))
        wall, peak = min(r[0] for r in runs), max(r[1] for r in runs)
        pandas_all += beside
        replay[strategy] = {
            "seconds": wall,
            "seconds_per_million": wall * per_m,
            "peak_rss_mb": peak,
            "pandas_seconds": min(beside) if beside else None,
            "x_pandas": wall / min(beside) if beside else None,
        }
    if pandas_all:
        read["pandas csv"] = min(pandas_all) * per_m
    return {
        "samples": n,
        "csv": csv_path.name if csv else None,
        "csv_mb": csv_path.stat().st_size / 1e6,
        "read_seconds_per_million": read,
        "replay": replay,
        "targets": FILE_TARGETS,
    }


def _peak_run(argv: list[str]) -> tuple[float, float]:
    """``insd ARGV`` in a process of its own: (wall s, peak RSS MB)."""
    import subprocess
    import sys

    # the process reports its own peak, VmHWM: ru_maxrss is not it (a child's is every
    # child's, and a process's own keeps the peak of the parent it was forked from)
    code = (
        "import sys; from daq.cli import main; rc = main(sys.argv[1:]); "
        "print([l.split()[1] for l in open('/proc/self/status') "
        "if l.startswith('VmHWM')][0], file=sys.stderr); sys.exit(rc)"
    )
    t0 = time.perf_counter()
    p = subprocess.run(
        [sys.executable, "-c", code, *argv], check=True, capture_output=True, text=True
    )
    return time.perf_counter() - t0, int(p.stderr.split()[-1]) / 1024  # kB on Linux


def bench_day(route: str, workdir) -> dict:
    """A long survey end to end, each command in a process of its own: ``insd simulate
    --route ROUTE --out day.parquet`` (made, navigated and written in chunks), then
    ``insd replay`` of it per strategy and ``insd export`` to GeoJSON, GPX and KML (at
    its 10 Hz): wall time and peak memory of each, against the bound that does not grow
    with the survey (``FILE_TARGETS``)."""
    import json
    from pathlib import Path

    path = Path(workdir) / "day.parquet"
    out = {"route": route, "targets": FILE_TARGETS, "runs": {}}
    wall, peak = _peak_run(
        [
            "simulate",
            "--route",
            route,
            "--strategy",
            Strategy.STOP_AND_GO,
            "--out",
            str(path),
            "--json",
        ]
    )
    out["runs"]["simulate --out (stop-and-go)"] = {"seconds": wall, "peak_rss_mb": peak}
    from daq.record.tables import SampleReader

    out["samples"] = sum(len(c.samples) for c in SampleReader(path))
    out["hours"] = out["samples"] / RATE / 3600
    out["file_mb"] = path.stat().st_size / 1e6
    for strategy in (Strategy.STOP_AND_GO, Strategy.SMOOTHER):
        wall, peak = _peak_run(["replay", str(path), "--strategy", strategy, "--json"])
        out["runs"][f"replay ({strategy})"] = {"seconds": wall, "peak_rss_mb": peak}
    for fmt, name in (("geojson", "GeoJSON"), ("gpx", "GPX"), ("kml", "KML")):
        place = [f"--{k}={v}" for k, v in FAKE_ORIGIN.items()]
        wall, peak = _peak_run(
            ["export", str(path), *place, "--out", str(Path(workdir) / f"day.{fmt}")]
        )
        out["runs"][f"export {name} (smoother)"] = {"seconds": wall, "peak_rss_mb": peak}
    json.dumps(out)  # plain figures only
    return out

"""How long and how much memory ``insd adjust`` takes on a long traverse closed only at its
ends (``insd bench adjust``): a route simulated (``--route``, cut to its first ``--hours``
at a stay), its last stay named as a known point at its true coordinates, then ``insd
adjust`` of it in a process of its own: samples, wall time and its ratio to the survey's
duration, peak memory (VmHWM) and the peaks of its anonymous and file-backed parts
sampled meanwhile. Figures, not pass/fail."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np

#: issue 30's targets: an eight-hour day in 1 GB and a tenth of its duration
ADJUST_TARGETS = {"peak_rss_mb": 1024, "x_duration": 0.1}

#: s into the last stay kept where the known point is stood on (as ``--known-ends``)
POINT_AT = 1.0


def survey_table(route: str, hours: float | None, workdir) -> tuple[Path, Path, dict]:
    """``insd simulate --route ROUTE`` (stop-and-go: only the samples are wanted) cut at
    the first stay that ends after ``hours`` (None: the whole route), the point column
    naming its stay ``END``; (the table, its known points' TOML, figures)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    work = Path(workdir)
    sim = work / "survey.parquet"
    subprocess.run(
        [sys.executable, "-m", "daq.cli", "simulate", "--route", route, "--strategy"]
        + ["stop-and-go", "--out", str(sim)],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    f = pq.ParquetFile(sim)
    marks, t0 = [], None
    for b in f.iter_batches(columns=["t", "mark"], batch_size=1 << 20):
        t, mark = b.column(0).to_numpy(), b.column(1).to_numpy(zero_copy_only=False)
        t0 = float(t[0]) if t0 is None else t0
        marks += [(str(mark[k]), float(t[k])) for k in np.flatnonzero(mark != "")]
    stops = [(t, next((u for k, u in marks if k == "go" and u > t), None)) for k, t in marks]
    stops = [(t, g) for (k, _), (t, g) in zip(marks, stops, strict=True) if k == "stop"]
    if hours is not None:  # the first stay whose go is after the cut, the survey ended at it
        t_cut = t0 + hours * 3600.0
        stops = stops[: next((i + 1 for i, (_, g) in enumerate(stops) if g and g > t_cut), None)]
    stop, last = stops[-1]
    last = last if hours is not None else None
    t_end = stop + POINT_AT
    table, points = work / "table.parquet", work / "points.toml"
    w, n = None, 0
    for b in f.iter_batches(batch_size=1 << 20):
        t = b.column("t").to_numpy()
        if last is not None:
            keep = int(np.searchsorted(t, last))
            if keep == 0:
                break
            b, t = b.slice(0, keep), t[:keep]
        point = np.full(len(t), "", dtype=object)
        if t[0] <= t_end <= t[-1]:
            k = int(np.searchsorted(t, t_end))
            point[k] = "END"
            x, y, z = (b.column(c)[k].as_py() for c in ("x_true", "y_true", "z_true"))
            points.write_text(
                f"[points.END]\nnorth = {x!r}\nwest = {y!r}\nup = {z!r}\nsigma = 0.005\n"
            )
        b = b.append_column("point", pa.array(point, pa.string()))
        if w is None:
            w = pq.ParquetWriter(table, b.schema)
        w.write_batch(b)
        n += len(t)
    w.close()
    sim.unlink()
    return table, points, {"samples": n, "survey_s": t_end - t0 + POINT_AT}


def peak_run(argv: list[str]) -> dict:
    """``insd ARGV`` in a process of its own: wall s, its VmHWM (MB) and the peaks of its
    RssAnon and RssFile sampled every 20 ms (MB: the anonymous memory apart from the
    file-backed pages, which the kernel may take back)."""
    code = (
        "import sys, threading, time\n"
        "peak = {'RssAnon': 0, 'RssFile': 0}\n"
        "def st():\n"
        "    return {l.split(':')[0]: int(l.split()[1]) for l in open('/proc/self/status')\n"
        "            if l.startswith(('VmHWM', 'RssAnon', 'RssFile'))}\n"
        "def watch():\n"
        "    while True:\n"
        "        s = st()\n"
        "        for k in peak: peak[k] = max(peak[k], s[k])\n"
        "        time.sleep(0.02)\n"
        "threading.Thread(target=watch, daemon=True).start()\n"
        "from daq.cli import main\n"
        "rc = main(sys.argv[1:])\n"
        "s = st()\n"
        "print(s['VmHWM'], max(peak['RssAnon'], s['RssAnon']), max(peak['RssFile'], "
        "s['RssFile']), file=sys.stderr)\n"
        "sys.exit(rc)\n"
    )
    t0 = time.perf_counter()
    p = subprocess.run(
        [sys.executable, "-c", code, *argv], check=True, capture_output=True, text=True
    )
    wall = time.perf_counter() - t0
    hwm, anon, file = (int(v) / 1024 for v in p.stderr.split()[-3:])  # kB on Linux
    return {"seconds": wall, "peak_rss_mb": hwm, "peak_anon_mb": anon, "peak_file_mb": file}


def bench_adjust(route: str, hours: float | None, workdir, in_memory: bool = False) -> dict:
    """The figures of ``insd adjust`` on ``route`` (its first ``hours``) closed at its end;
    ``in_memory``: with ``--in-memory`` too (the records in memory, for comparison)."""
    table, points, out = survey_table(route, hours, workdir)
    out |= {"route": route, "hours": out["survey_s"] / 3600.0, "targets": ADJUST_TARGETS}
    # the gate off: a day's drift may be beyond it, and what is measured is the closure
    argv = ["adjust", str(table), "--known-points", str(points), "--known-point-gate", "0"]
    argv += ["--out", str(Path(workdir) / "adjusted.parquet"), "--json"]
    out["runs"] = {}
    for name, extra in (("files", []), ("memory", ["--in-memory"]))[: 2 if in_memory else 1]:
        r = peak_run(argv + extra)
        r["x_duration"] = r["seconds"] / out["survey_s"]
        out["runs"][name] = r
    return out

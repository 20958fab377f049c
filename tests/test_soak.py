"""daq.bench.soak (``insd bench soak``): the drift arithmetic, /proc readings, and one short soak
of the real daemon through the CLI."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading

import numpy as np
import pytest

from daq.bench.soak import ProcSample, drift, read_proc, summarize


def test_drift_of_a_steady_leak_is_its_rate_per_hour():
    t = np.arange(0.0, 1800.0 + 1, 60.0)  # half an hour, a reading a minute
    y = 100.0 + 4.0 * t / 3600.0  # 4 MB an hour
    d = drift(t, y, window=3)
    assert d.per_hour == pytest.approx(4.0) and d.slope_per_hour == pytest.approx(4.0)
    assert d.start == pytest.approx(y[:3].mean()) and d.end == pytest.approx(y[-3:].mean())
    flat = drift(t, np.full_like(t, 7.0), window=3)
    assert flat.change == 0 and flat.slope_per_hour == pytest.approx(0.0, abs=1e-9)


def test_one_noisy_reading_moves_the_fit_less_than_the_windows():
    t = np.arange(0.0, 3600.0 + 1, 60.0)
    y = np.full_like(t, 50.0)
    y[-1] = 60.0  # one spike at the very end
    d = drift(t, y, window=1)
    assert d.per_hour == pytest.approx(10.0) and abs(d.slope_per_hour) < 1.0


def test_cpu_is_percent_of_a_core_over_each_interval():
    # 0.05 s of CPU a second, then 0.10 s a second
    cpu = np.concatenate([np.arange(11) * 0.05, 0.5 + np.arange(1, 11) * 0.10])
    s = [ProcSample(float(i), float(c), 80.0, 20, 6) for i, c in enumerate(cpu)]
    d = summarize(s, window=5)["cpu_percent"]
    assert d.start == pytest.approx(5.0) and d.end == pytest.approx(10.0)
    assert summarize(s, window=5)["fds"].change == 0


def test_read_proc_sees_a_thread_and_a_file_come():
    before = read_proc(os.getpid())
    stop = threading.Event()
    th = threading.Thread(target=stop.wait)
    th.start()
    try:
        with open(os.devnull) as _:
            now = read_proc(os.getpid())
    finally:
        stop.set()
        th.join()
    assert now.threads == before.threads + 1 and now.fds == before.fds + 1
    assert 1.0 < now.rss_mb < 10_000 and now.cpu_s >= before.cpu_s > 0


@pytest.mark.timeout(120)
def test_a_short_soak_of_the_daemon_reports_json():
    """The real thing, briefly: ``insd bench soak --hours 0.003 --json`` (~11 s)."""
    out = subprocess.run(
        [sys.executable, "-m", "daq.cli", "bench", "soak", "--hours", "0.003", "--json"],
        capture_output=True,
        text=True,
        timeout=110,
    )
    assert out.returncode == 0, out.stderr
    r = json.loads(out.stdout)
    assert r["exit_code"] == 0 and r["samples"] >= 10 and 9.0 < r["seconds"] < 12.0
    assert r["pos_messages"] > 9 * 40 and r["pos_missed"] == 0 and r["frames_lost"] == 0
    assert 20 < r["rss_mb"]["start"] < 2000 and 0 < r["cpu_percent"]["end"] < 100
    assert r["fds"]["change"] == 0 and r["threads"]["change"] == 0
    assert len(r["readings"]) == r["samples"] and r["readings"][0][0] == 0


def test_a_soak_of_no_time_is_refused():
    out = subprocess.run(
        [sys.executable, "-m", "daq.cli", "bench", "soak", "--hours", "0"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 1 and "hours must be more than 0" in out.stderr


def test_the_table_shows_start_end_and_drift_per_hour():
    from daq.bench.soak import table

    s = [ProcSample(60.0 * i, 0.6 * i, 100.0 + 0.1 * i, 26, 7) for i in range(61)]
    d = summarize(s, window=5)
    r = {
        "seconds": 3600.0,
        "samples": 61,
        "interval_s": 60.0,
        "window_samples": 5,
        **{k: v.as_dict() for k, v in d.items()},
        "pos_messages": 180000,
        "pos_missed": 0,
        "surveys": 12,
        "frames_lost": 0,
        "exit_code": 0,
    }
    lines = table(r).splitlines()
    rss = next(ln for ln in lines if ln.strip().startswith("RSS MB")).split()
    assert rss[2:] == ["100.2", "105.8", "+5.60", "+6.00", "+6.00"]
    cpu = next(ln for ln in lines if ln.strip().startswith("CPU %")).split()
    assert cpu[2:4] == ["1.00", "1.00"] and cpu[-1] == "+0.00"
    assert "180,000" in lines[-1] and "12 surveys" in lines[-1]

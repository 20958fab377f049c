"""``insd bench soak --hours H``: the daemon for hours on the fake board, its drift measured.

A benchmark, not a test: ``insd run`` as a subprocess on the fake board (``kind =
"fake"``, lap after lap, each lap a new survey and a new recording, real time, the
board's writer thread inside the daemon), with one subscriber reading the whole stream,
for ``hours`` (fractions accepted: 0.01 is 36 s). Every ``interval`` s it reads the
daemon's /proc: resident memory (VmRSS), CPU time, open file descriptors, threads.

The report compares the start of the run (the first window after the warm-up) with its
end (the last window): RSS in MB and CPU in % of one core, each as start, end, their
difference and that difference per hour; the per-hour figures are also the slope of a
least-squares line through every sample, which one noisy window does not move much. A
leak shows as a steady RSS slope, a growing cost (a history kept, a list appended to)
as a CPU slope; file descriptors and threads should not change at all.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import zmq

ROOT = Path(__file__).resolve().parents[2]


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _tail(log: Path, n: int = 2000) -> str:
    try:
        return log.read_bytes()[-n:].decode(errors="replace")
    except OSError:
        return ""


@dataclass
class ProcSample:
    """One reading of a process: ``t`` monotonic s, ``cpu_s`` user+system CPU s,
    ``rss_mb`` resident memory (VmRSS) MB, open ``fds``, ``threads``."""

    t: float
    cpu_s: float
    rss_mb: float
    fds: int
    threads: int


def read_proc(pid: int) -> ProcSample:
    """``pid``'s figures from /proc (Linux)."""
    stat = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    cpu = (int(stat[11]) + int(stat[12])) / os.sysconf("SC_CLK_TCK")
    rss = float("nan")
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            rss = int(line.split()[1]) / 1024.0
    return ProcSample(time.monotonic(), cpu, rss, len(os.listdir(f"/proc/{pid}/fd")), int(stat[17]))


@dataclass
class Drift:
    """Start and end of one figure over the soak and how fast it moved."""

    start: float
    end: float
    per_hour: float  # (end - start) / hours between the windows' middles
    slope_per_hour: float  # least-squares slope through every sample

    @property
    def change(self) -> float:
        return self.end - self.start

    def as_dict(self) -> dict:
        return {
            "start": round(self.start, 3),
            "end": round(self.end, 3),
            "change": round(self.change, 3),
            "per_hour": round(self.per_hour, 3),
            "slope_per_hour": round(self.slope_per_hour, 3),
        }


def drift(t: np.ndarray, y: np.ndarray, window: int) -> Drift:
    """``y`` sampled at times ``t`` (s): the mean of the first and of the last ``window``
    samples, their difference per hour, and the fitted slope per hour."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    if len(t) < 2:
        raise ValueError("a drift needs at least two samples")
    w = max(1, min(window, len(t) // 2))
    a, b = y[:w].mean(), y[-w:].mean()
    dt = (t[-w:].mean() - t[:w].mean()) / 3600.0
    slope = np.polyfit((t - t[0]) / 3600.0, y, 1)[0]
    return Drift(float(a), float(b), float((b - a) / dt), float(slope))


def summarize(samples: list[ProcSample], window: int) -> dict[str, Drift]:
    """RSS, CPU (% of a core over each sampling interval), fds and threads drift."""
    t = np.array([s.t for s in samples])
    cpu = np.array([s.cpu_s for s in samples])
    mid = (t[1:] + t[:-1]) / 2
    cpu_pct = 100.0 * np.diff(cpu) / np.diff(t)
    return {
        "rss_mb": drift(t, [s.rss_mb for s in samples], window),
        "cpu_percent": drift(mid, cpu_pct, window),
        "fds": drift(t, [s.fds for s in samples], window),
        "threads": drift(t, [s.threads for s in samples], window),
    }


@dataclass
class Stream:
    """What the reading subscriber saw."""

    pos: int = 0
    missed: int = 0  # pos seq gaps
    surveys: set = field(default_factory=set)
    status: dict = field(default_factory=dict)

    def take(self, topic: bytes, data: bytes, last_seq: dict) -> None:
        if topic not in (b"pos", b"status"):
            return
        m = json.loads(data)
        if topic == b"status":
            self.status = m
            return
        self.pos += 1
        self.surveys.add(m.get("survey"))
        prev = last_seq.get(m.get("survey"))
        if prev is not None and m["seq"] > prev + 1:
            self.missed += m["seq"] - prev - 1
        last_seq[m.get("survey")] = m["seq"]


def run(hours: float, interval: float | None = None, warmup: float = 10.0, progress=None) -> dict:
    """Soak the daemon for ``hours``; returns the report (see the module docstring)."""
    seconds = hours * 3600.0
    if not seconds > 0:
        raise ValueError("hours must be more than 0")
    interval = interval or min(60.0, max(1.0, seconds / 60.0))
    stream, control = f"tcp://127.0.0.1:{_port()}", f"tcp://127.0.0.1:{_port()}"
    with tempfile.TemporaryDirectory(prefix="insd-soak-") as tmp:
        cfg = Path(tmp) / "soak.toml"
        cfg.write_text(
            f'[source]\nkind = "fake"\n'
            f'[stream]\nendpoints = ["{stream}"]\nipc = false\n'
            f'[control]\nendpoint = "{control}"\n[recording]\ndirectory = "{tmp}/rec"\n'
            f'[nmea]\nendpoint = "tcp://127.0.0.1:{_port()}"\n'
        )
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        env.pop("NOTIFY_SOCKET", None)
        log = Path(tmp) / "insd.log"  # a file, not a pipe nobody reads for hours
        with open(log, "wb") as err:
            proc = subprocess.Popen(
                [sys.executable, "-m", "daq.cli", "run", "--config", str(cfg), "--no-status-line"],
                cwd=ROOT,
                env=env,
                stdout=subprocess.DEVNULL,
                stderr=err,
            )
        ctx = zmq.Context()
        sub = ctx.socket(zmq.SUB)
        sub.setsockopt(zmq.SUBSCRIBE, b"")
        sub.connect(stream)
        seen, last_seq = Stream(), {}
        try:
            deadline = time.monotonic() + 120
            while not sub.poll(100):
                if proc.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError(f"the daemon did not start streaming: {_tail(log)}")
            t_start = time.monotonic() + warmup
            t_end = t_start + seconds
            samples: list[ProcSample] = []
            next_at = t_start
            while True:
                now = time.monotonic()
                if now >= next_at:
                    if proc.poll() is not None:
                        raise RuntimeError(
                            f"the daemon exited ({proc.returncode}) during the soak: {_tail(log)}"
                        )
                    samples.append(read_proc(proc.pid))
                    if progress:
                        progress(samples[-1].t - samples[0].t, seconds, samples[-1])
                    if now >= t_end:
                        break
                    next_at = min(next_at + interval, t_end)
                if not sub.poll(max(1, int(min(0.5, next_at - now) * 1000))):
                    continue
                while True:
                    try:
                        topic, data = sub.recv_multipart(zmq.NOBLOCK)
                    except zmq.Again:
                        break
                    if samples:  # after the warm-up
                        seen.take(topic, data, last_seq)
        finally:
            proc.send_signal(signal.SIGTERM)
            try:
                rc = proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                rc = proc.wait()
            sub.close(0)
            ctx.term()
    window = max(1, len(samples) // 10)
    d = summarize(samples, window)
    st = seen.status
    return {
        "hours": hours,
        "seconds": round(samples[-1].t - samples[0].t, 1),
        "samples": len(samples),
        "interval_s": round(interval, 2),
        "window_samples": window,
        **{k: v.as_dict() for k, v in d.items()},
        "pos_messages": seen.pos,
        "pos_missed": seen.missed,
        "surveys": len(seen.surveys),
        "frames_lost": int(st.get("ring_overflows", 0)) + int(st.get("lost_frames", 0)),
        "exit_code": rc,
        # every reading: s since the first, RSS MB, CPU s, fds, threads
        "readings": [
            [round(x.t - samples[0].t, 2), round(x.rss_mb, 2), round(x.cpu_s, 2), x.fds, x.threads]
            for x in samples
        ],
    }


def table(r: dict) -> str:
    """The report as a small table."""
    rows = [
        ("RSS MB", "rss_mb", "{:.1f}", "{:+.2f}"),
        ("CPU %", "cpu_percent", "{:.2f}", "{:+.2f}"),
        ("fds", "fds", "{:.0f}", "{:+.1f}"),
        ("threads", "threads", "{:.0f}", "{:+.1f}"),
    ]
    out = [
        f"soak: {r['seconds']:.0f} s ({r['seconds'] / 3600:.3f} h) of insd run on the fake "
        f"board, {r['samples']} readings every {r['interval_s']:g} s; start and end are the "
        f"means of the first and last {r['window_samples']}",
        "".join(f"{h:>10}" for h in ("", "start", "end", "change", "per hour", "fit /h")),
    ]
    for name, key, f, g in rows:
        x = r[key]
        out.append(
            f"{name:>10}{f.format(x['start']):>10}{f.format(x['end']):>10}"
            f"{g.format(x['change']):>10}{g.format(x['per_hour']):>10}"
            f"{g.format(x['slope_per_hour']):>10}"
        )
    out.append(
        f"pos messages {r['pos_messages']:,} ({r['pos_missed']} missed), "
        f"{r['surveys']} surveys, frames lost {r['frames_lost']}, "
        f"exit code {r['exit_code']}"
    )
    return "\n".join(out)


def main(hours: float, as_json: bool = False, interval: float | None = None) -> int:
    """``insd bench soak``: run, print the table (or JSON); 1 if the daemon failed."""

    def progress(done, total, s):
        if not as_json and sys.stderr.isatty():
            print(
                f"\r{done:7.0f}/{total:.0f} s  RSS {s.rss_mb:6.1f} MB",
                end="",
                file=sys.stderr,
                flush=True,
            )

    try:
        r = run(hours, interval, progress=progress)
    except (RuntimeError, ValueError) as e:
        print(f"insd bench soak: {e}", file=sys.stderr)
        return 1
    if not as_json and sys.stderr.isatty():
        print(file=sys.stderr)
    print(json.dumps(r) if as_json else table(r))
    return 0 if r["exit_code"] == 0 else 1

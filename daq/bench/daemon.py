"""``insd bench daemon``: the daemon at 500 Hz real time on the fake board, measured.

Starts the fake board in its own process (``python -m daq.daemon.fakeboard``: the simulated
trailer's wire bytes on a pty, real time, stop-and-go) and ``insd run`` as a subprocess
reading it as a serial board (so the figures are the daemon's, not the simulator's),
attaches one subscriber that reads everything and one that
connects and never reads, and after a warm-up measures for ``seconds`` (at most the
fake board's one survey, about 270 s; the figures say how long they cover):

- ``cpu_percent``: the daemon's user+system CPU time / wall time, % of one core
  (all its threads; the fake board is a process of its own, as a real board is outside
  the computer);
- ``peak_rss_mb``: the daemon's VmHWM;
- ``latency_ms_p50/p99``: sample receipt on the host (``host_time`` of a ``pos``
  message, CLOCK_MONOTONIC, stamped when the read returned) to its arrival at the
  reading subscriber; ``latency_from_board_ms_p50/p99`` the same from the sample's
  earliest possible arrival (the lower envelope of arrival - counter/rate), which adds
  the board's write period and the daemon's read period;
- ``drops``: frames lost by the daemon (ring overflows + counter gaps) plus
  ``pos`` messages the reading subscriber missed (``seq`` gaps), with the other
  subscriber stalled all along. Targets: CPU <= 5 %, RSS <= 80 MB, p99 <= 5 ms, 0 drops.

``nice`` is the daemon's nice as read from its /proc (``--nice N`` runs it so, as the
unit's ``Nice=`` would; the busy processes, the fake board and the subscribers stay at
0). ``--rt N`` starts the daemon at SCHED_FIFO priority N, as the unit's
``CPUSchedulingPolicy=fifo``, ``CPUSchedulingPriority=N`` does (set before exec: every
thread inherits it; the page's server drops it, ``daq.daemon.realtime``), and runs the reading
subscriber (its thread and its ZeroMQ I/O thread) at the same policy, as a downstream
program that needs the latency would be: the latency is a path through both processes,
and beside busy processes a normal subscriber's own wait for a core is in it
(``--subscriber-rt N`` sets the subscriber's priority apart, 0 normal: that wait
measured). The
figures say what ran how: ``scheduling`` (the daemon's threads, read from the kernel),
``web_scheduling``, ``subscriber_scheduling``. The fake board, the stalled subscriber,
the page's client and the busy processes stay normal.

``web`` says what of the live page runs beside it: ``off`` (``[web] enabled = false``),
``on`` (its server, ``python -m daq.web.server`` at nice 10, subscribed to the stream, no
page open) or ``page`` (the server and one page's live updates read all along, an SSE
client as a browser's EventSource is). With the server on, ``web_cpu_percent`` and
``web_peak_rss_mb`` are its process's, and with a page ``page_updates_hz`` the
positions a second it got.

``gnss`` attaches the same survey's GNSS receiver (``hal.sim.gnss``: RTK fixes of the
trailer's antenna at ``gnss_rate`` Hz, their UTC the host's at the fake board's first
frame plus the board time, the fake board's process serving them as NMEA on a second
pty): ``off``; ``nmea``, the daemon's ``[gnss] source = "nmea"`` reading that pty; or
``gpsd``, a real ``gpsd -N`` reading it and the daemon its JSON socket (``gpsd`` must be
installed; its own CPU and memory reported apart, as the page's server's are). The
figures' ``gnss`` then has the daemon's counts at the end (``fixes`` received,
``used``, ``gated``, ``dropped``, ``not_used``, ``late``, ``pending``; ``fixes_in_window``
those received while measured), the ``gnss`` events seen (``events``: first fix, lost,
regained, gated) and the source's ``state``: fixes from the receiver of the survey
itself are used, not gated.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import zmq

from daq.config import FAKE_ORIGIN
from daq.daemon import realtime

ROOT = Path(__file__).resolve().parents[2]
TARGETS = {"cpu_percent": 5.0, "peak_rss_mb": 80.0, "latency_ms_p99": 5.0, "drops": 0}


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _nice(pid: int) -> int:
    return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[16])


def _peak_rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def check(
    web: str = "on",
    nice: int = 0,
    rt: int = 0,
    subscriber_rt: int | None = None,
    gnss: str = "off",
    gnss_rate: float = 1.0,
) -> int:
    """:func:`run`'s options checked before anything starts (ValueError naming the one
    that cannot be; a priority this process may not take, a gpsd not installed, too);
    returns the subscriber's priority (0: normal)."""
    if web not in WEB_MODES:
        raise ValueError(f"web {web!r}: one of {', '.join(WEB_MODES)}")
    if gnss not in GNSS_MODES:
        raise ValueError(f"gnss {gnss!r}: one of {', '.join(GNSS_MODES)}")
    if gnss != "off" and not 1.0 <= gnss_rate <= 10.0:
        raise ValueError(f"gnss rate {gnss_rate:g}: a receiver gives 1 to 10 fixes a second")
    if gnss == "gpsd" and shutil.which("gpsd") is None:
        raise ValueError("gnss gpsd: gpsd is not installed (Debian: apt-get install gpsd)")
    if nice < 0 and os.geteuid() != 0:
        raise ValueError(
            f"nice {nice}: below 0 needs root (the unit's Nice= sets it for the service)"
        )
    sub_rt = rt if subscriber_rt is None else subscriber_rt
    for name, prio in (("rt", rt), ("subscriber rt", sub_rt)):
        if not 0 <= prio <= 99:
            raise ValueError(f"{name} {prio}: a SCHED_FIFO priority 1 .. 99 (0: normal scheduling)")
    if top := max(rt, sub_rt):
        try:  # permitted here? (the subscriber's thread; put back below)
            realtime.this_thread("fifo", top)
        except PermissionError as e:
            raise ValueError(
                f"rt {top}: not permitted ({e.strerror}): needs root, "
                "CAP_SYS_NICE or an RLIMIT_RTPRIO of at least that"
            ) from e
        realtime.normal()
    return sub_rt


def run(
    seconds: float = 60.0,
    pos_rate_hz: float = 50.0,
    warmup: float = 3.0,
    read_period_ms: float | None = None,
    strategy: str | None = None,
    web: str = "on",
    busy: int = 0,
    nice: int = 0,
    rt: int = 0,
    subscriber_rt: int | None = None,
    gnss: str = "off",
    gnss_rate: float = 1.0,
) -> dict:
    """Measure the daemon for ``seconds`` (after ``warmup``); returns the figures.
    ``web``: ``off``, ``on`` or ``page`` (module doc); ``busy``: processes spinning a
    core each all the while, at nice 0 (a loaded board); ``nice``: the daemon's own
    (the unit's ``Nice=``; below 0 needs root); ``rt``: 1..99, the daemon and the
    reading subscriber at SCHED_FIFO of that priority (module doc; 0: normal);
    ``subscriber_rt``: the reading subscriber's own (None: ``rt``'s; 0: normal);
    ``gnss``: ``off``, ``nmea`` or ``gpsd``, the survey's receiver at ``gnss_rate`` Hz
    (module doc)."""
    sub_rt = check(web, nice, rt, subscriber_rt, gnss, gnss_rate)
    stream, control = f"tcp://127.0.0.1:{_port()}", f"tcp://127.0.0.1:{_port()}"
    web_port = _port()
    with tempfile.TemporaryDirectory(prefix="insd-bench-") as tmp:
        link = f"{tmp}/ttyFAKE"
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        env.pop("NOTIFY_SOCKET", None)
        rx_link, gpsd_port = f"{tmp}/ttyGNSS", _port()
        rx = [] if gnss == "off" else ["--gnss-link", rx_link, "--gnss-rate", f"{gnss_rate:g}"]
        board = subprocess.Popen(
            [sys.executable, "-m", "daq.daemon.fakeboard", "--link", link, *rx], cwd=ROOT, env=env
        )
        cfg = Path(tmp) / "bench.toml"
        cfg.write_text(
            f'calibration = "{ROOT / "hal" / "data" / "calibration.toml"}"\n'
            f'[source]\nkind = "serial"\nport = "{link}"\n'
            f'[stream]\nendpoints = ["{stream}"]\nipc = false\npos_rate_hz = {pos_rate_hz}\n'
            f'[control]\nendpoint = "{control}"\n[recording]\ndirectory = "{tmp}/rec"\n'
            f'[nmea]\nendpoint = "tcp://127.0.0.1:{_port()}"\n'
            # on the map, as the fake board's daemon is: geodetic pos and NMEA included
            + "[navigation.origin]\n"
            + "".join(f"{k} = {v}\n" for k, v in FAKE_ORIGIN.items())
            + ("" if read_period_ms is None else f"[daemon]\nread_period_ms = {read_period_ms}\n")
            + ("" if strategy is None else f'[navigation]\nstrategy = "{strategy}"\n')
            + ("[web]\nenabled = false\n" if web == "off" else f"[web]\nport = {web_port}\n")
            + _gnss_section(gnss, rx_link, gpsd_port)
        )
        t_wait = time.monotonic() + 60
        while not os.path.exists(link) and time.monotonic() < t_wait:
            time.sleep(0.05)
        try:
            gpsd = _start_gpsd(rx_link, gpsd_port) if gnss == "gpsd" else None
        except RuntimeError:
            board.kill()
            board.wait()
            raise
        proc = subprocess.Popen(
            [sys.executable, "-m", "daq.cli", "run", "--config", str(cfg), "--no-status-line"],
            cwd=ROOT,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            preexec_fn=_preexec(nice, rt),  # before any thread, as the unit does
        )
        page = _Page(f"http://127.0.0.1:{web_port}/api/live") if web == "page" else None
        spin = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(busy)]
        if sub_rt:  # this thread, and the ZeroMQ I/O thread the first socket starts
            realtime.this_thread("fifo", sub_rt)
        sub_sched = realtime.describe()
        ctx = zmq.Context()
        sub = ctx.socket(zmq.SUB)
        sub.setsockopt(zmq.SUBSCRIBE, b"")
        sub.connect(stream)
        stalled = ctx.socket(zmq.SUB)  # connects, subscribes to everything, never reads
        stalled.setsockopt(zmq.RCVHWM, 10)
        stalled.setsockopt(zmq.SUBSCRIBE, b"")
        stalled.connect(stream)
        try:
            return _measure(proc, sub, seconds, warmup, web, page, gnss, gpsd) | {
                "busy": busy,
                "rt": rt,
                "subscriber_rt": sub_rt,
                "subscriber_scheduling": sub_sched,
            }
        finally:
            if sub_rt:
                realtime.normal()
            for p in spin:
                p.kill()
                p.wait()
            if page is not None:
                page.stop()
            for p in (proc, board, *([gpsd] if gpsd is not None else [])):
                p.send_signal(signal.SIGTERM)
                try:
                    p.wait(5)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
            sub.close(0)
            stalled.close(0)
            ctx.term()


WEB_MODES = ("off", "on", "page")
GNSS_MODES = ("off", "nmea", "gpsd")


def _gnss_section(gnss: str, rx_link: str, gpsd_port: int) -> str:
    """The daemon's ``[gnss]`` for ``gnss`` (the receiver's pty at ``rx_link``, or gpsd
    on ``gpsd_port`` reading it); the antenna where the fake board's receiver has it."""
    from daq.daemon.fakeboard import LEVER_ARM

    if gnss == "off":
        return ""
    arm = f"lever_arm = [{', '.join(f'{x:g}' for x in LEVER_ARM)}]\n"
    if gnss == "nmea":  # a pty has no line rate; 10 Hz of NMEA needs more than 9600 baud
        return f'[gnss]\nsource = "nmea"\nport = "{rx_link}"\nbaud = 115200\n{arm}'
    return f'[gnss]\nsource = "gpsd"\ngpsd = "127.0.0.1:{gpsd_port}"\n{arm}'


def _start_gpsd(device: str, port: int) -> subprocess.Popen:
    """``gpsd -N -n -b -S port device`` (foreground, polling without a client,
    read-only: the receiver's pty as a USB receiver's tty), its port accepting."""
    p = subprocess.Popen(
        ["gpsd", "-N", "-n", "-b", "-S", str(port), device],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and p.poll() is None:
        try:
            socket.create_connection(("127.0.0.1", port), 0.2).close()
            return p
        except OSError:
            time.sleep(0.1)
    p.kill()
    p.wait()
    raise RuntimeError(f"gpsd did not start on port {port} (reading {device})")


def _preexec(nice: int, rt: int):
    """What the unit's Nice= and CPUSchedulingPolicy=fifo / CPUSchedulingPriority= do
    before exec (None: neither)."""
    if not (nice or rt):
        return None

    def setup():
        if nice:
            os.nice(nice)
        if rt:
            realtime.this_thread("fifo", rt)

    return setup


def scheduling(pid: int) -> str:
    """The policy of every thread of ``pid`` (``"fifo 10"``), or, where they differ,
    each distinct one with its thread count."""
    kinds = list(realtime.policy_of_threads(pid).values())
    distinct = sorted(set(kinds))
    if len(distinct) == 1:
        return distinct[0]
    return ", ".join(f"{k} ({kinds.count(k)} threads)" for k in distinct)


def web_server_pid(daemon_pid: int) -> int | None:
    """The daemon's child serving the page, if any."""
    try:
        kids = Path(f"/proc/{daemon_pid}/task/{daemon_pid}/children").read_text().split()
    except OSError:
        return None
    for k in kids:
        try:
            if b"daq.web.server" in Path(f"/proc/{k}/cmdline").read_bytes():
                return int(k)
        except OSError:
            pass
    return None


class _Page:
    """One open page's live updates: an SSE client reading /api/live in a thread,
    counting the ``pos`` events (what a browser's EventSource costs the server)."""

    def __init__(self, url: str):
        self.url = url
        self.pos = 0
        self.connected = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        import httpx

        while not self._stop.is_set():
            try:
                with httpx.stream("GET", self.url, timeout=5.0) as r:
                    r.raise_for_status()
                    self.connected.set()
                    for line in r.iter_lines():
                        if line == "event: pos":
                            self.pos += 1
                        if self._stop.is_set():
                            return
            except Exception:  # noqa: BLE001 - not up yet, or gone: try again
                time.sleep(0.2)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(6.0)


def _measure(
    proc,
    sub,
    seconds: float,
    warmup: float,
    web: str = "off",
    page: _Page | None = None,
    gnss: str = "off",
    gpsd: subprocess.Popen | None = None,
) -> dict:
    deadline = time.monotonic() + 120
    while not sub.poll(100):  # imports, fake board start
        if proc.poll() is not None or time.monotonic() > deadline:
            raise RuntimeError("the daemon did not start streaming")
    wpid = None
    while web != "off" and wpid is None and time.monotonic() < deadline:
        wpid = web_server_pid(proc.pid)
        time.sleep(0.1)
    if page is not None and not page.connected.wait(max(1.0, deadline - time.monotonic())):
        raise RuntimeError("the page's live updates did not start")
    events = []  # the gnss events' details, from the start (the first fix comes early)

    def event(data: bytes) -> None:
        ev = json.loads(data)
        if ev.get("kind") == "gnss":
            events.append(ev.get("detail", ""))

    t_warm = time.monotonic() + warmup
    while time.monotonic() < t_warm:
        if sub.poll(50):
            topic, data = sub.recv_multipart()
            if topic == b"event":
                event(data)
    cpu0, t0 = _cpu_seconds(proc.pid), time.monotonic()
    wcpu0 = _cpu_seconds(wpid) if wpid else 0.0
    gcpu0 = _cpu_seconds(gpsd.pid) if gpsd is not None else 0.0
    pos0 = page.pos if page is not None else 0
    lat, seqs, status, board = [], [], None, []
    status0 = None  # the first status measured
    end = t0 + seconds
    last_pos = t0
    while (now := time.monotonic()) < end:
        if now - last_pos > 2.0:
            # the fake board's one survey is over (about 270 s): stop measuring an
            # idle daemon, and say so in "seconds"
            break
        if not sub.poll(max(1, min(500, int((end - now) * 1000)))):
            continue
        topic, data = sub.recv_multipart()
        rx = time.monotonic()
        if topic == b"pos":
            last_pos = rx
            m = json.loads(data)
            lat.append(rx - m["host_time"])
            board.append(rx - m["t"])
            seqs.append(m["seq"])
        elif topic == b"status":
            st = json.loads(data)
            if status is None or st.get("sample_rate", 0.0) > 0.0:  # not the idle tail's
                status = st
                status0 = status0 or st
        elif topic == b"event":
            event(data)
    cpu = _cpu_seconds(proc.pid) - cpu0
    wall = time.monotonic() - t0
    rss = _peak_rss_mb(proc.pid)
    nice = _nice(proc.pid)
    sched = scheduling(proc.pid)
    wsched = scheduling(wpid) if wpid else None
    wcpu = _cpu_seconds(wpid) - wcpu0 if wpid else None
    wrss = _peak_rss_mb(wpid) if wpid else None
    pos_page = (page.pos - pos0) if page is not None else None
    gcpu = _cpu_seconds(gpsd.pid) - gcpu0 if gpsd is not None else None
    grss = _peak_rss_mb(gpsd.pid) if gpsd is not None else None
    lat_ms = np.asarray(lat) * 1e3
    seq = np.asarray(seqs)
    b = np.asarray(board)
    b_ms = (b - b.min()) * 1e3 if b.size else b
    missed = int((np.diff(seq) - 1).clip(0).sum()) if seq.size > 1 else 0
    s = status or {}
    lost = int(s.get("ring_overflows", 0)) + int(s.get("lost_frames", 0))
    return {
        "seconds": round(wall, 1),
        "nice": nice,
        "scheduling": sched,
        "cpu_percent": round(100 * cpu / wall, 2),
        "peak_rss_mb": round(rss, 1),
        "latency_ms_p50": round(float(np.percentile(lat_ms, 50)), 3) if lat else None,
        "latency_ms_p99": round(float(np.percentile(lat_ms, 99)), 3) if lat else None,
        "latency_ms_max": round(float(lat_ms.max()), 3) if lat else None,
        "latency_from_board_ms_p50": round(float(np.percentile(b_ms, 50)), 3) if lat else None,
        "latency_from_board_ms_p99": round(float(np.percentile(b_ms, 99)), 3) if lat else None,
        "pos_messages": len(lat),
        "sample_rate_hz": s.get("sample_rate"),
        "drops": lost + missed,
        "frames_lost": lost,
        "pos_missed_by_subscriber": missed,
        "pub_drops": s.get("pub_drops"),
        "stalled_subscriber": True,
        "web": web,
        "web_scheduling": wsched,
        "web_cpu_percent": round(100 * wcpu / wall, 2) if wcpu is not None else None,
        "web_peak_rss_mb": round(wrss, 1) if wrss is not None else None,
        "page_updates_hz": round(pos_page / wall, 1) if pos_page is not None else None,
        "gnss": None if gnss == "off" else _gnss_figures(gnss, s, status0 or {}, events),
        "gpsd_cpu_percent": round(100 * gcpu / wall, 2) if gcpu is not None else None,
        "gpsd_peak_rss_mb": round(grss, 1) if grss is not None else None,
        "targets": TARGETS,
    }


def _gnss_figures(gnss: str, status: dict, status0: dict, events: list[str]) -> dict:
    """The daemon's GNSS counts at the end (its last status), the fixes received while
    measured, and the ``gnss`` events seen (their first words counted)."""
    g, g0 = status.get("gnss") or {}, status0.get("gnss") or {}
    dropped = sum(int(g.get(k, 0)) for k in ("dropped_late", "dropped_ahead", "dropped_early"))
    kinds: dict[str, int] = {}
    for e in events:
        k = next(
            (w for w in ("first fix", "GNSS lost", "GNSS regained", "gated", "dropped") if w in e),
            e.split(":")[0],
        )
        kinds[k] = kinds.get(k, 0) + 1
    return {
        "source": gnss,
        "state": g.get("state"),
        "quality": g.get("quality"),
        "fixes": g.get("fixes"),
        "fixes_in_window": int(g.get("fixes", 0)) - int(g0.get("fixes", 0)),
        "used": g.get("used"),
        "gated": g.get("gated"),
        "dropped": dropped,
        "not_used": g.get("not_used"),
        "late": g.get("late"),
        "pending": g.get("pending"),
        "lost": g.get("lost"),
        "events": kinds,
    }


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="insd bench daemon")
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--pos-rate", type=float, default=50.0)
    ap.add_argument("--read-period-ms", type=float, default=None, help="[daemon] read_period_ms")
    ap.add_argument("--strategy", default=None, help="[navigation] strategy")
    ap.add_argument(
        "--web",
        choices=WEB_MODES,
        default="on",
        help="the live page beside it: off, its server (on), or the server "
        "and one page reading its live updates (page)",
    )
    ap.add_argument("--busy", type=int, default=0, help="processes spinning a core each")
    ap.add_argument(
        "--gnss",
        choices=GNSS_MODES,
        default="off",
        help="the survey's GNSS receiver: off, its NMEA read by the daemon (nmea), "
        "or through a gpsd (gpsd)",
    )
    ap.add_argument("--gnss-rate", type=float, default=1.0, help="fixes a second (1 .. 10)")
    ap.add_argument("--nice", type=int, default=0, help="the daemon's nice (the unit's Nice=)")
    ap.add_argument(
        "--rt",
        type=int,
        default=0,
        help="SCHED_FIFO priority of the daemon and "
        "the reading subscriber (the unit's CPUSchedulingPriority=; 0: normal)",
    )
    ap.add_argument(
        "--subscriber-rt",
        type=int,
        default=None,
        help="the reading subscriber's SCHED_FIFO priority (default: --rt's; 0: normal)",
    )
    a = ap.parse_args(argv)
    res = run(
        a.seconds,
        a.pos_rate,
        read_period_ms=a.read_period_ms,
        strategy=a.strategy,
        web=a.web,
        busy=a.busy,
        nice=a.nice,
        rt=a.rt,
        subscriber_rt=a.subscriber_rt,
        gnss=a.gnss,
        gnss_rate=a.gnss_rate,
    )
    print(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""GNSS from the real gpsd: ``gpsfake`` (gpsd-clients) replays the simulator's NMEA log
into a gpsd of its own on a loopback port, and insd's client (``hal.gnss.gpsd``), then
the daemon on the fake board, read it. Also gpsd reading insd's own NMEA pty: its
reports are never fixes. Skipped with the reason where gpsd or gpsfake is missing
(``.ci/run`` installs gpsd and gpsd-clients).

gpsfake: ``-1`` the log once, ``-P PORT`` its gpsd's port (loopback), ``-c S`` S seconds
between sentences (four a 1 Hz epoch: ``-c 0.25`` is real time), ``-q`` quiet. It makes
its own pty and starts gpsd on it (``-N``, gpsd's defaults: loopback only); the feed
starts once a client watches.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hal.gnss.gpsd import GpsdClient
from hal.sim import Scenario, simulate_scenario_chunks
from hal.sim.gnss import simulate_fixes, write_nmea_log

pytestmark = pytest.mark.skipif(
    not (shutil.which("gpsd") and shutil.which("gpsfake")),
    reason="gpsd and gpsfake not installed (Debian: apt-get install gpsd gpsd-clients)",
)

ORIGIN = (35.7, 139.7, 40.0)
ROOT = Path(__file__).resolve().parents[1]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def gpsfake(tmp_path):
    procs = []

    def start(log: Path, cycle: float, port: int | None = None) -> int:
        port = port or free_port()
        out = open(tmp_path / f"gpsfake-{port}.log", "wb")  # noqa: SIM115
        p = subprocess.Popen(
            ["gpsfake", "-1", "-q", "-c", str(cycle), "-P", str(port), str(log)],
            stdout=out,
            stderr=subprocess.STDOUT,
            cwd=tmp_path,
        )
        procs.append((p, out))
        return port

    yield start
    for p, out in procs:
        p.terminate()
        try:
            p.wait(timeout=5)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
        out.close()


def _receiver(quality="rtk", outages=(), utc0=1.7e9, duration=None, scenario=None):
    sc = simulate_scenario_chunks(scenario or Scenario(route="walk", interval=None))
    return sc, simulate_fixes(
        sc.route,
        sc.profile,
        sc.earth,
        ORIGIN,
        0.0,
        quality,
        1.0,
        1,
        utc0,
        duration=duration,
        outages=outages,
    )


def _collect(port: int, want: int, timeout: float, ignore=None) -> tuple[list, GpsdClient]:
    client = GpsdClient("127.0.0.1", port, ignore=ignore, backoff=(0.1, 0.2)).start()
    got, end = [], time.monotonic() + timeout
    try:
        while time.monotonic() < end and len(got) < want:
            got += client.take()
            time.sleep(0.05)
    finally:
        client.stop()
    return got + client.take(), client


@pytest.mark.parametrize("quality,status", [("rtk-fixed", 3), ("gps", 1)])
def test_gpsfake_feeds_the_simulators_log_and_the_client_gets_its_fixes(
    tmp_path, gpsfake, quality, status
):
    # gpsfake feeds from its start, gpsd reads once a client watches: the first 10 s
    # (the standstill at s = 0) are epochs without a fix, what is lost of them is no matter
    _, sim = _receiver(quality, outages=[(0.0, 1e-3), (5.0, 6.0)], duration=30.0)
    log = tmp_path / "rx.nmea"
    write_nmea_log(log, sim)
    got, client = _collect(gpsfake(log, 0.05), int(sim.ok.sum()), 60.0)
    truth = {round(f.utc, 2): f for f in sim.fixes()}
    assert len(got) >= sim.ok.sum() - 2, (
        client.stats,
        client.last_error,
        (tmp_path / "rx.nmea").read_text()[:400],
    )
    for f in got:
        ref = truth[round(f.utc, 2)]  # every fix is an epoch with a fix: none from an outage
        assert f.mode == 3 and f.status == status
        assert f.lat == pytest.approx(ref.lat, abs=1e-8)
        assert f.lon == pytest.approx(ref.lon, abs=1e-8)
        assert f.h == pytest.approx(ref.h, abs=1e-3)  # altHAE: GGA's altitude + separation 0
        assert f.sigma_from == "gst"
        # GST's lat, lon 1-sigma, to the mm gpsd prints
        assert f.sigma_h == pytest.approx(sim.sigma_h, rel=0.03, abs=2e-3)
        assert f.sigma_v == pytest.approx(sim.sigma_v, rel=0.03, abs=2e-3)
        assert math.hypot(f.vn - ref.vn, f.ve - ref.ve) < 0.01
        assert f.device.startswith("/dev/pts/")
        assert math.isfinite(f.arrival)
    outage = sim.utc[~sim.ok]
    assert outage.size >= 3 and not {round(u, 2) for u in outage} & {round(f.utc, 2) for f in got}
    under = int((~sim.ok & (sim.s >= 5.0)).sum())  # the outage on the way (the lead's are lost)
    assert under >= 3 and client.stats["no_fix"] >= under  # mode 1 reports in the outage


def test_the_reports_of_insds_own_device_are_never_fixes(tmp_path, gpsfake):
    _, sim = _receiver(duration=20.0)
    log = tmp_path / "rx.nmea"
    write_nmea_log(log, sim)
    got, client = _collect(gpsfake(log, 0.05), 1000, 6.0, ignore=lambda d: True)
    assert got == [] and client.stats["own"] > 5 and client.reports.own_seen


# ---------------------------------------------------------------------------- the daemon
DAEMON = """
[source]
kind = "fake"
pace = "realtime"
route = "walk"
interval = 10.0
stay = 3.0
align = 8.0
[daemon]
reopen_backoff = [0.1, 0.3]
[gnss]
source = "gpsd"
gpsd = "127.0.0.1:{port}"
latency_budget = 2.5
lost_after = 2.0
"""


def _records(rec_dir: Path) -> list[dict]:
    from daq.record.recorder import GNSS, Recording

    (d,) = [p.parent for p in rec_dir.glob("*/stream.rec")]
    return [r.data for r in Recording(d).records if r.type == GNSS], d


def test_the_daemon_reads_gpsd_places_the_fixes_in_time_and_replays_them(tmp_path, gpsfake):
    from daq.post.playback import replay_messages
    from tests.test_daq_e2e import Daemon

    port = free_port()  # gpsfake's gpsd comes once the log is made: the daemon retries
    d = Daemon(tmp_path, DAEMON.format(port=port))
    try:
        pos = d.pump(until=lambda t, m: t == "pos" and m["t"] > 1.0)
        utc0 = pos["utc"] - pos["t"]  # the survey's UTC of board time 0 (its clock fit)
        scenario = Scenario(route="walk", interval=10.0, stay=3.0, align=8.0)
        sc = simulate_scenario_chunks(scenario)
        now_t = time.time() - utc0
        # the receiver's epochs from 2 s ahead on (gpsfake starts its gpsd meanwhile),
        # the sky closed from 6 to 14 m along the route
        full = simulate_fixes(
            sc.route, sc.profile, sc.earth, ORIGIN, 0.0, "rtk", 1.0, 1, utc0, outages=[(6.0, 8.0)]
        )
        keep = full.t >= now_t + 2.0
        sim = type(full)(
            **{
                k: (v[keep] if isinstance(v, np.ndarray) and len(v) == len(keep) else v)
                for k, v in vars(full).items()
            }
        )
        log = tmp_path / "rx.nmea"
        write_nmea_log(log, sim)
        gpsfake(log, 0.25, port)  # four sentences an epoch: real time
        end = utc0 + sim.t[-1] - 0.5  # within the lap (the next is another survey)
        st = None
        while time.time() < end:
            st = d.pump(until=lambda t, m: t == "status", timeout=10)
        d.terminate()
    finally:
        d.close()
    events = [m for m in d.messages("event") if m["kind"] == "gnss"]
    details = [e["detail"] for e in events]
    assert any(x.startswith("first fix: rtk-fixed 3-D") for x in details), details
    lost = [e for e in events if e["detail"].startswith("GNSS lost")]
    back = [e for e in events if e["detail"].startswith("GNSS regained")]
    assert len(lost) == 1 and len(back) == 1, details
    # lost 2 s of samples after the last fix before the outage; regained at the first
    # after it
    t_out = sim.t[~sim.ok]
    # (the last fix's board time is its UTC through the clock fit: within 2 ms of it)
    assert t_out[0] + 1.0 - 0.002 <= lost[0]["t"] <= t_out[0] + 2.6
    assert t_out[-1] < back[0]["t"] < t_out[-1] + 1.5
    g = st["gnss"]
    assert g["state"] == "connected" and g["mode"] == 3 and g["status"] == 3
    assert g["sigma_h"] == pytest.approx(sim.sigma_h, rel=0.03)
    dropped = g["dropped_late"] + g["dropped_ahead"] + g["dropped_early"]
    # every fix but the first ones gpsfake sent before its gpsd read them; those ahead of
    # the samples (gpsfake's pace) wait for them; the rest the filter's (used or gated)
    assert g["fixes"] >= sim.ok.sum() - 4 and dropped <= 2
    handed = g["used"] + g["gated"] + g["late"] + g["not_used"]
    assert handed + g["pending"] == g["fixes"] - dropped and g["used"] >= 1

    fixes, rec = _records(tmp_path / "rec")
    assert len(fixes) == g["fixes"]
    offset = json.loads((rec / "meta.json").read_text())["utc_offset"]  # UTC - monotonic
    by_utc = {round(u, 2): k for k, u in enumerate(sim.utc)}
    pos = d.messages("pos")
    pt, pu = np.array([m["t"] for m in pos]), np.array([m["utc"] for m in pos])
    errs = []
    for f in fixes:
        k = by_utc[round(f["utc"], 2)]
        assert sim.ok[k]  # no fix from an outage
        # on the sample timebase by the clock fit: the board time whose UTC is the fix's
        # (the last ones may be ahead of the last sample published)
        if f["utc"] <= pu[-1]:
            errs.append((f["t"], f["t"] - float(np.interp(f["utc"], pu, pt))))
        assert f["status"] == 3 and f["mode"] == 3
        assert f["sigma_h"] == pytest.approx(sim.sigma_h, rel=0.03)
        assert f["lat"] == pytest.approx(sim.lat[k], abs=1e-8)
        assert abs(f["arrival"] + offset - f["utc"]) < 2.5  # on time (gpsfake's pace)
    # within a few ms while the clock fit settles (its first seconds), well under 1 ms
    # after (the fit at the fix's arrival against the fit at its samples' publishing)
    assert len(errs) > 20
    assert all(abs(e) < (0.012 if t < 12.0 else 0.002) for t, e in errs), errs
    # replay: the same bytes out, the fixes at their stream positions
    streamed = {json.loads(x)["seq"]: x for t, x in d.got if t in ("pos",)}

    def no_seq(x):  # the daemon's own events (the link's) are not the survey's: seq differs
        return {k: v for k, v in json.loads(x).items() if k != "seq"}

    streamed_ev = [
        no_seq(x)
        for t, x in d.got
        if t == "event" and json.loads(x)["kind"] == "gnss" and json.loads(x)["t"] is not None
    ]
    replayed_ev = []
    matched = 0
    for t, x in replay_messages(rec, ("pos", "event")):
        if t == "pos":
            seq = json.loads(x)["seq"]
            if seq in streamed:
                assert streamed.pop(seq) == x
                matched += 1
        elif json.loads(x)["kind"] == "gnss":
            replayed_ev.append(no_seq(x))
    assert matched > 100 and not streamed
    assert len(streamed_ev) >= 3 and replayed_ev == streamed_ev


def test_gpsd_reading_insds_own_nmea_pty_gives_no_fix_and_an_event(tmp_path):
    """insd serves NMEA on a pty and gpsd reads that pty: gpsd names the device by the
    path it was given (the symlink); its reports are insd's own, dropped, said once."""
    from tests.test_daq_e2e import Daemon

    port = free_port()
    link = tmp_path / "insd-gps0"
    toml = (
        DAEMON.format(port=port) + f"[nmea]\nenabled = true\nendpoint = "
        f'"tcp://127.0.0.1:{free_port()}"\npty = "{link}"\n'
    )
    d = Daemon(tmp_path, toml)
    gpsd = None
    try:
        d.pump(until=lambda t, m: t == "pos" and m["t"] > 0.5)
        assert link.is_symlink()
        gpsd = subprocess.Popen(
            ["gpsd", "-N", "-n", "-b", "-S", str(port), str(link)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        ev = d.pump(
            until=lambda t, m: t == "event" and m["kind"] == "gnss" and "own NMEA" in m["detail"],
            timeout=30,
        )
        assert str(link) in ev["detail"] and not ev["accepted"]
        st = d.pump(
            until=lambda t, m: t == "status" and m["gnss"]["receiver"]["own"] > 5, timeout=30
        )
        d.terminate()
    finally:
        if gpsd is not None:
            gpsd.terminate()
            gpsd.wait(5)
        d.close()
    g = st["gnss"]
    assert g["fixes"] == 0 and g["receiver"]["fixes"] == 0 and g["state"] == "connected"


def test_insd_run_check_refuses_a_loop_and_says_what_it_reads(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cfg = tmp_path / "insd.toml"
    cfg.write_text(
        f'[nmea]\npty = "{tmp_path}/gps0"\n[gnss]\nsource = "nmea"\nport = "{tmp_path}/gps0"\n'
    )
    cmd = [sys.executable, "-m", "daq.cli", "run", "--config", str(cfg), "--check"]
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "gnss.port" in r.stderr and "nmea.pty" in r.stderr
    cfg.write_text(
        f'[recording]\ndirectory = "{tmp_path}/rec"\n[gnss]\nsource = "gpsd"\n'
        'device = "/dev/ttyACM0"\nlever_arm = [0.3, 0.0, 1.2]\n'
    )
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "gnss: gpsd at 127.0.0.1:2947, device /dev/ttyACM0; lever arm 0.3 0 1.2 m" in r.stdout


def test_gpsd_reads_the_simulated_receiver_on_a_pty_in_real_time(tmp_path):
    """The receiver as gpsd meets a USB one: ``gpsd -N -n /dev/pts/N`` on the simulator's
    pty (``hal.sim.gnss.NmeaPty``), each epoch written 80 ms after its UTC."""
    from hal.sim.gnss import NmeaPty

    sc = simulate_scenario_chunks(Scenario(route="walk", interval=None))
    utc0 = time.time() - 9.0  # the standstill's end: the fixes from t = 10 s on
    sim = simulate_fixes(
        sc.route, sc.profile, sc.earth, ORIGIN, 0.0, "rtk", 2.0, 1, utc0, duration=20.0
    )
    srv = NmeaPty(sim, latency=0.08).start()
    port = free_port()
    gpsd = subprocess.Popen(
        ["gpsd", "-N", "-n", "-b", "-S", str(port), srv.path],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        got, client = _collect(port, 8, 20.0)
    finally:
        gpsd.terminate()
        gpsd.wait(5)
        srv.stop()
    assert len(got) >= 8, client.stats
    offset = time.time() - time.monotonic()
    truth = {round(u, 2): k for k, u in enumerate(sim.utc)}
    for f in got:
        k = truth[round(f.utc, 2)]
        assert f.device == srv.path and f.status == 3
        assert f.lat == pytest.approx(sim.lat[k], abs=1e-8)
        assert 0.08 < f.arrival + offset - f.utc < 1.0  # the receiver's latency and gpsd's

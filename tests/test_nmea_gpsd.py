"""The real reader: gpsd takes insd's NMEA server as its device (the TCP endpoint, and
the pseudo-terminal's symlink as a serial app would) and gpspipe prints what gpsd
makes of it. A synthetic trailer moves north-east from a Tokyo origin; its fixes go
out through the same geodesy, rate gate and sentences the daemon uses.

What gpsd 3.22 (Debian 12) was found to do, and this test holds it to:
- a fix needs RMC: GGA alone (or with ZDA) stays mode 1 whatever its quality; RMC with
  status A gives mode 2, GGA's altitude on top mode 3;
- quality 6 / FAA mode E are reported as ``status`` 5 (dead reckoning) with mode 3;
- GST comes out as its own ``GST`` report (lat/lon/alt 1-sigma, m); TPV's eph/epv come
  only from DOPs, which an inertial fix has none of, so insd sends none;
- altitude with geoid separation 0 gives ``altHAE`` = the ellipsoidal height.
Skipped where gpsd or gpspipe is not installed (``.ci/run`` installs them).
"""

from __future__ import annotations

import json
import math
import shutil
import socket
import subprocess
import time
from datetime import datetime

import numpy as np
import pytest

from daq.daemon.nmeaserver import NmeaServer
from daq.outputs.geodesy import Origin, local_to_enu, local_to_geodetic
from daq.outputs.nmea import Fix, RateGate, sentences, speed_course

pytestmark = pytest.mark.skipif(
    not (shutil.which("gpsd") and shutil.which("gpspipe")),
    reason="gpsd and gpspipe not installed (Debian: apt-get install gpsd gpsd-clients)",
)

ORIGIN = Origin(latitude=35.7, longitude=139.7, height=40.0, declination=-7.5)
SIGMA_H, SIGMA_V = 0.30, 0.10


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def trailer(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fixed-frame position (m) and velocity (m/s) of a trailer rolling at 1.4 m/s on
    magnetic bearing 50 deg, climbing 2 %."""
    b = math.radians(50.0)
    v = np.array([1.4 * math.cos(b), -1.4 * math.sin(b), 0.028])  # Y is west
    return t[:, None] * v, np.tile(v, (t.size, 1))


@pytest.fixture
def gpsd_on(tmp_path):
    procs = []

    def start(device: str) -> int:
        port = free_port()
        log = open(tmp_path / "gpsd.log", "wb")
        # -N foreground, -n read the device before any client asks, -b never write to it
        p = subprocess.Popen(
            ["gpsd", "-N", "-n", "-b", "-S", str(port), device],
            stdout=log,
            stderr=subprocess.STDOUT,
        )
        procs.append((p, log))
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:  # until gpsd listens for clients
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
                return port
            except OSError:
                time.sleep(0.05)
        pytest.fail(f"gpsd never listened on {port}")

    yield start
    for p, log in procs:
        p.terminate()
        try:
            p.wait(timeout=5)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
        log.close()


@pytest.mark.parametrize("via", ["tcp", "pty"])
def test_gpsd_reads_insd_as_a_dead_reckoning_3d_fix(gpsd_on, tmp_path, via):
    fed: dict[int, tuple[float, float, float]] = {}  # centiseconds of UTC -> lat, lon, h
    link = str(tmp_path / "insd-gps0")
    with NmeaServer("tcp://127.0.0.1:0", pty_link=link if via == "pty" else None) as srv:
        gport = gpsd_on(f"tcp://127.0.0.1:{srv.port}" if via == "tcp" else link)
        pipe = subprocess.Popen(
            ["gpspipe", "-w", "-n", "40", f"127.0.0.1:{gport}"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        gate = RateGate(5.0)
        t0 = time.time()
        deadline = t0 + 25.0
        while pipe.poll() is None and time.time() < deadline:
            # the daemon's loop in small: 50 Hz samples, the gate picks 5 Hz on UTC
            now = time.time()
            utc = now - np.arange(9, -1, -1) * 0.02
            picks = gate.pick(utc)
            if picks.size:
                xyz, vel = trailer(utc[picks] - t0)
                lat, lon, h = local_to_geodetic(xyz, ORIGIN)
                speed, course = speed_course(local_to_enu(vel, ORIGIN.declination))
                for j, i in enumerate(picks):
                    fix = Fix(
                        utc[i], lat[j], lon[j], h[j], speed[j], course[j], SIGMA_H, SIGMA_V, True
                    )
                    fed[round(utc[i] * 100)] = (lat[j], lon[j], h[j])
                    srv.send(sentences(fix, "GN", declination=ORIGIN.declination))
            else:
                srv.poll()
            time.sleep(0.05)
        if pipe.poll() is None:
            pipe.kill()
        out, err = pipe.communicate(timeout=5)
    reports = [json.loads(line) for line in out.splitlines() if line.startswith("{")]
    gpsd_log = (tmp_path / "gpsd.log").read_text(errors="replace")
    tpv = [r for r in reports if r.get("class") == "TPV" and "lat" in r]
    gsts = [r for r in reports if r.get("class") == "GST"]
    assert len(tpv) >= 5, f"gpspipe: {out[-2000:]} {err} gpsd: {gpsd_log[-2000:]}"

    matched = 0
    for r in tpv:
        assert r["mode"] in (2, 3)
        assert r.get("status") == 5  # dead reckoning
        t = datetime.fromisoformat(r["time"].replace("Z", "+00:00")).timestamp()
        key = round(t * 100)
        if key not in fed:
            continue
        lat, lon, h = fed[key]
        # six decimals of minutes on the wire, nine of degrees in gpsd's JSON
        assert r["lat"] == pytest.approx(lat, abs=2e-8)
        assert r["lon"] == pytest.approx(lon, abs=2e-8)
        if r["mode"] == 3:
            assert r["altHAE"] == pytest.approx(h, abs=1e-3)
        assert r["speed"] == pytest.approx(1.4, abs=2e-3)
        assert r["track"] == pytest.approx((50.0 - 7.5) % 360, abs=0.01)  # true course
        matched += 1
    assert matched >= 5
    assert sum(r["mode"] == 3 for r in tpv) >= len(tpv) - 1  # 3-D once GGA and RMC met
    # the track moved: gpsd followed it, not one repeated point
    assert max(r["lat"] for r in tpv) - min(r["lat"] for r in tpv) > 1e-5

    assert gsts, "gpsd reported no GST"
    for g in gsts:
        assert g["lat"] == pytest.approx(SIGMA_H / math.sqrt(2), abs=1e-3)
        assert g["lon"] == pytest.approx(SIGMA_H / math.sqrt(2), abs=1e-3)
        assert g["alt"] == pytest.approx(SIGMA_V, abs=1e-3)
    # a gpsd that derives TPV errors from GST reports epx/epy/epv; 3.22 does not
    for r in tpv:
        for k, sigma in (
            ("epx", SIGMA_H / math.sqrt(2)),
            ("epy", SIGMA_H / math.sqrt(2)),
            ("epv", SIGMA_V),
        ):
            if k in r:
                assert sigma * 0.9 <= r[k] <= sigma * 2.5, (k, r[k])  # 1-sigma .. 95 %


def test_gpsd_drops_to_no_fix_when_insd_is_not_valid(gpsd_on):
    with NmeaServer("tcp://127.0.0.1:0") as srv:
        gport = gpsd_on(f"tcp://127.0.0.1:{srv.port}")
        pipe = subprocess.Popen(
            ["gpspipe", "-w", "-n", "25", f"127.0.0.1:{gport}"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        deadline = time.time() + 20.0
        while pipe.poll() is None and time.time() < deadline:
            t = round(time.time() * 5) / 5
            srv.send(sentences(Fix(t, 35.7, 139.7, 40.0, 0.0, 0.0, 0.3, 0.1, valid=False)))
            time.sleep(0.2)
        if pipe.poll() is None:
            pipe.kill()
        out, _ = pipe.communicate(timeout=5)
    tpv = [json.loads(x) for x in out.splitlines() if '"class":"TPV"' in x]
    assert tpv, out[-2000:]
    assert all(r["mode"] <= 1 and "lat" not in r for r in tpv)


def test_gpsd_follows_the_daemon_on_the_fake_board(daemon_factory, gpsd_on):
    """The daemon's own NMEA, default settings: gpsd's TPV reports lie on the streamed
    positions' latitude and longitude at their time, GST carries the filter's sigmas."""
    from tests.test_daq_e2e import Daemon

    d: Daemon = daemon_factory('[source]\nkind = "fake"\npace = "realtime"\nalign = 2.0\n')
    d.pump(until=lambda topic, m: topic == "pos" and m["phase"] == "moving", timeout=60)
    gport = gpsd_on(d.nmea)
    pipe = subprocess.Popen(
        ["gpspipe", "-w", "-n", "60", f"127.0.0.1:{gport}"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 40
    while pipe.poll() is None and time.monotonic() < deadline:
        d.pump(0.2)
    if pipe.poll() is None:
        pipe.kill()
    out, err = pipe.communicate(timeout=5)
    d.pump(0.5)
    pos = [m for m in d.messages("pos")]
    reports = [json.loads(line) for line in out.splitlines() if line.startswith("{")]
    tpv = [r for r in reports if r.get("class") == "TPV" and "lat" in r]
    gsts = [r for r in reports if r.get("class") == "GST"]
    assert len(tpv) >= 10, f"{out[-2000:]} {err}\n{d.output()[-2000:]}"
    utc = np.array([m["utc"] for m in pos])
    lat, lon = np.array([m["lat"] for m in pos]), np.array([m["lon"] for m in pos])
    h = np.array([m["h"] for m in pos])
    matched = 0
    for r in tpv:
        assert r["mode"] in (2, 3) and r.get("status") == 5, r  # dead reckoning
        t = datetime.fromisoformat(r["time"].replace("Z", "+00:00")).timestamp()
        if not utc[0] < t < utc[-1]:
            continue
        # the streamed positions (50 Hz) at the fix's time: within what 2 ms of rolling
        # and NMEA's six decimals of minutes (2 mm) allow
        assert r["lat"] == pytest.approx(np.interp(t, utc, lat), abs=1e-7)
        assert r["lon"] == pytest.approx(np.interp(t, utc, lon), abs=1e-7)
        if r["mode"] == 3:
            assert r["altHAE"] == pytest.approx(np.interp(t, utc, h), abs=0.01)
        matched += 1
    assert matched >= 10
    assert max(r["lat"] for r in tpv) - min(r["lat"] for r in tpv) > 1e-6  # it moved
    assert gsts, "gpsd reported no GST"
    sh = np.array([m["sigma_h"] for m in pos], float)
    sv = np.array([m["sigma_v"] for m in pos], float)
    for g in gsts:
        t = datetime.fromisoformat(g["time"].replace("Z", "+00:00")).timestamp()
        if utc[0] < t < utc[-1]:
            k = int(np.searchsorted(utc, t))
            assert g["lat"] == pytest.approx(sh[k] / math.sqrt(2), rel=0.05, abs=2e-3)
            assert g["alt"] == pytest.approx(sv[k], rel=0.05, abs=2e-3)
    d.terminate()

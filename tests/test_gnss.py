"""GNSS in process: the [gnss] config and its loop refusal, the gpsd report assembler and
the NMEA reader on hand-made reports, the bridge (placing a fix in time, the latency
budget, the origin, the hand-over to a navigator that takes fixes, lost and regained),
the recording and its exact replay, the files of fixes, the simulated receiver."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from daq.config import ConfigError, parse_config
from daq.daemon.pipeline import Pipeline
from hal.fake import FakeBoard
from hal.gnss.config import OwnDevices
from hal.gnss.fix import GnssFix
from hal.gnss.gpsd import GpsdReports
from hal.gnss.nmea import NmeaEpochs
from hal.sim import Scenario, simulate_scenario_chunks
from hal.sim.gnss import GRADES, simulate_fixes, write_fixes_csv, write_nmea_log
from ins.config import NavConfig

ROOT = Path(__file__).resolve().parents[1]
ORIGIN = (35.7, 139.7, 40.0)


# ------------------------------------------------------------------ the config
def test_gnss_config_names_a_bad_field():
    with pytest.raises(ConfigError, match=r"gnss\.colour: unknown key"):
        parse_config({"gnss": {"source": "gpsd", "colour": "red"}})
    with pytest.raises(ConfigError, match=r"gnss\.port: source 'nmea' reads a serial port"):
        parse_config({"gnss": {"source": "nmea"}})
    with pytest.raises(ConfigError, match=r"gnss\.gpsd: .*not HOST:PORT"):
        parse_config({"gnss": {"source": "gpsd", "gpsd": "localhost"}})
    cfg = parse_config({"gnss": {"source": "gpsd", "lever_arm": [0.3, 0.0, 1.2]}})
    assert cfg.gnss.lever_arm == (0.3, 0.0, 1.2) and cfg.gnss.address == ("127.0.0.1", 2947)


@pytest.mark.parametrize(
    "gnss,nmea,fields",
    [
        ({"source": "nmea", "port": "PTY"}, {"pty": "PTY"}, ("gnss.port", "nmea.pty")),
        ({"source": "nmea", "port": "REAL"}, {"pty": "PTY"}, ("gnss.port", "nmea.pty")),
        ({"source": "gpsd", "device": "PTY"}, {"pty": "PTY"}, ("gnss.device", "nmea.pty")),
        (
            {"source": "gpsd", "device": "tcp://localhost:10110"},
            {},
            ("gnss.device", "nmea.endpoint"),
        ),
        ({"source": "gpsd", "gpsd": "127.0.0.1:10110"}, {}, ("gnss.gpsd", "nmea.endpoint")),
    ],
)
def test_a_config_that_would_read_insds_own_nmea_back_is_refused(tmp_path, gnss, nmea, fields):
    pty = str(tmp_path / "insd-gps0")
    real = tmp_path / "pts-7"
    real.touch()
    os.symlink(real, pty)  # the pty's stable link, and what it points to
    sub = {"PTY": pty, "REAL": str(real)}
    gnss = {k: sub.get(v, v) for k, v in gnss.items()}
    nmea = {k: sub.get(v, v) for k, v in nmea.items()}
    with pytest.raises(ConfigError) as e:
        parse_config({"gnss": gnss, "nmea": nmea})
    msg = str(e.value)
    assert msg.startswith(fields[0]) and fields[1] in msg and "its own positions" in msg
    # without NMEA out there is no loop
    parse_config({"gnss": gnss, "nmea": {**nmea, "enabled": False}})


def test_insds_own_devices_by_any_name_gpsd_may_give_them(tmp_path):
    real = tmp_path / "pts-3"
    real.touch()
    link = tmp_path / "insd-gps0"
    os.symlink(real, link)
    own = OwnDevices(str(link), ("127.0.0.1", 10110))
    assert own(str(link)) and own(str(real))
    assert own("tcp://localhost:10110") and own("tcp://127.0.0.1:10110")
    assert not own("tcp://127.0.0.1:10111") and not own("/dev/ttyACM0")
    assert not own("tcp://192.168.1.5:10110")


# ------------------------------------------------------------------ gpsd's reports
def _tpv(time="2024-06-01T01:00:01.000Z", device="/dev/ttyACM0", **kw):
    return {
        "class": "TPV",
        "device": device,
        "mode": 3,
        "status": 3,
        "time": time,
        "lat": 35.7,
        "lon": 139.7,
        "altHAE": 40.0,
        "eph": 15.2,
        "speed": 1.0,
        "track": 90.0,
        "climb": 0.1,
        **kw,
    }


def _gst(time="2024-06-01T01:00:01.000Z", device="/dev/ttyACM0"):
    return {"class": "GST", "device": device, "time": time, "lat": 0.012, "lon": 0.016, "alt": 0.03}


def test_a_tpv_waits_for_its_gst_and_takes_its_sigmas():
    r = GpsdReports()
    assert r.feed(_tpv(), 1.0) == []  # a device's first epochs wait for a GST
    (f,) = r.feed(_gst(), 1.1)
    assert f.sigma_from == "gst" and f.sigma_h == pytest.approx(0.02) and f.sigma_v == 0.03
    assert f.utc == 1717203601.0 and f.arrival == 1.1 and f.status == 3 and f.h == 40.0
    assert f.vn == pytest.approx(0.0, abs=1e-12) and f.ve == pytest.approx(1.0) and f.vd == -0.1
    # the next: held for its GST, given at the next TPV or after the wait without one
    assert r.feed(_tpv("2024-06-01T01:00:02.000Z"), 2.0) == []
    assert r.poll(2.1) == []
    (g,) = r.poll(2.6)
    assert g.sigma_from == "eph" and g.sigma_h == 15.2
    assert r.feed(_tpv("2024-06-01T01:00:02.000Z"), 2.7) == []  # the same epoch again


def test_no_fix_dead_reckoning_other_and_own_devices_give_no_fix():
    own = "/run/insd/gps0"
    r = GpsdReports(device="/dev/ttyACM0", ignore=lambda d: d == own, gst_wait=0.0)
    assert r.feed(_tpv(mode=1), 1.0) == [] and r.stats["no_fix"] == 1
    assert r.feed(_tpv(status=5), 1.0) == [] and r.stats["dead_reckoning"] == 1
    assert r.feed(_tpv(device=own), 1.0) == [] and r.stats["own"] == 1 and own in r.own_seen
    assert r.feed(_tpv(device="/dev/ttyUSB1"), 1.0) == [] and r.stats["other_device"] == 1
    assert r.feed({**_tpv(), "time": None}, 1.0) == []  # gpsd's first TPV of a device
    r.feed(
        {
            "class": "SKY",
            "device": "/dev/ttyACM0",
            "satellites": [{"used": True}, {"used": True}, {"used": False}],
        },
        1.0,
    )
    r.feed(_tpv(), 1.0)
    (f,) = r.poll(1.0)
    assert f.satellites == 2 and f.mode == 3


def test_a_2d_fix_has_no_height_and_an_old_gpsd_alt_plus_separation():
    r = GpsdReports(gst_wait=0.0)
    r.feed(_tpv(mode=2), 0.0)
    (f,) = r.poll(0.0)
    assert f.mode == 2 and math.isnan(f.h) and math.isnan(f.sigma_v)
    r = GpsdReports(gst_wait=0.0)
    tpv = _tpv(alt=30.0, geoidSep=10.0)
    del tpv["altHAE"]
    r.feed(tpv, 0.0)
    assert r.poll(0.0)[0].h == 40.0


# ------------------------------------------------------------------ NMEA
def _nmea(body: str) -> str:
    from hal.sim.gnss import checksum

    return f"${body}*{checksum(body)}"


EPOCH = [
    "GNGGA,010001.00,3542.0000000,N,13942.0000000,E,{q},12,0.8,40.0000,M,0.0,M,,",
    "GNRMC,010001.00,A,3542.0000000,N,13942.0000000,E,1.944,90.00,010624,,,A",
    "GNGST,010001.00,,0.02,0.02,0.0,0.0120,0.0160,0.0300",
    "GNVTG,90.00,T,,M,1.944,N,3.600,K,A",
]


def test_nmea_epochs_checksums_qualities_and_sigmas():
    ep = NmeaEpochs("/dev/ttyUSB0", host_utc=None)
    lines = [_nmea(x.format(q=4)) for x in EPOCH]
    out = [f for line in lines for f in ep.feed(line, 5.0)]
    out += ep.feed(_nmea(EPOCH[0].format(q=4).replace("010001", "010002")), 6.0)
    (f,) = out  # the first epoch is whole once the next begins
    assert f.utc == 1717203601.0 and f.status == 3 and f.satellites == 12 and f.h == 40.0
    assert f.sigma_h == pytest.approx(0.02) and f.sigma_v == 0.03 and f.sigma_from == "gst"
    assert f.vn == pytest.approx(0.0, abs=1e-9) and f.ve == pytest.approx(1.0, rel=1e-3)
    assert math.isnan(f.vd) and f.arrival == 6.0
    # learned: the next epoch is whole at its VTG, without waiting
    nxt = [
        f
        for line in [_nmea(x.format(q=4).replace("010001", "010002")) for x in EPOCH[1:]]
        for f in ep.feed(line, 6.1)
    ]
    assert len(nxt) == 1 and nxt[0].utc == 1717203602.0
    bad = lines[0][:-2] + ("00" if not lines[0].endswith("00") else "11")
    assert ep.feed(bad, 7.0) == [] and ep.stats["checksum"] == 1
    for q, what in ((6, "dead_reckoning"), (0, "no_fix")):
        ep = NmeaEpochs(host_utc=None)
        for line in [_nmea(x.format(q=q)) for x in EPOCH]:
            ep.feed(line, 0.0)
        assert ep.flush() == [] and ep.stats[what] == 1
    ep = NmeaEpochs(host_utc=None)  # no GST: HDOP times the quality's range error
    for line in [_nmea(x.format(q=1)) for x in (EPOCH[0], EPOCH[1])]:
        ep.feed(line, 0.0)
    (f,) = ep.flush()
    assert f.sigma_from == "hdop" and f.sigma_h == pytest.approx(0.8 * 3.0)


# ------------------------------------------------------------------ the bridge
class TakesFixes:
    """A navigator's stand-in for the filter to come: records each call."""

    def __init__(self, nav, verdict="used"):
        self._nav, self.calls, self.verdict = nav, [], verdict

    def __getattr__(self, name):
        return getattr(self._nav, name)

    def gnss_fix(self, t, r, sigma, v=None, *, sigma_vel=None, lever_arm, gate):
        self.calls.append(
            (
                t,
                self._nav.t_last,
                np.array(r),
                np.array(sigma),
                None if v is None else np.array(v),
                np.array(lever_arm),
                gate,
            )
        )
        return self.verdict


def _pipeline(origin=None, verdict=None, gnss=None, recorder=None, **nav_kw):
    from hal.gnss.config import GnssConfig

    board = FakeBoard.from_sim(scenario=Scenario(interval=10.0, seed=3))
    blk = board.block()[:15000]
    blk.host_time[:] = 1000.0 + np.arange(len(blk)) / 500.0  # received at once
    nav = NavConfig(**nav_kw) if origin is None else NavConfig(origin=origin, **nav_kw)
    got = []
    p = Pipeline(
        nav,
        board.cal,
        "t",
        lambda topic, m: got.append((topic, m)),
        {"pos": 0, "seg": 0, "event": 0, "status": 0},
        utc_offset=1.7e9,
        gnss=gnss
        or GnssConfig(source="gpsd", latency_budget=1.0, lost_after=2.0, lever_arm=(0.5, 0.0, 1.0)),
        recorder=recorder,
    )
    if verdict is not None:
        p.nav = TakesFixes(p.nav, verdict)
        p.gnss.nav, p.gnss._takes = p.nav, True
    return p, blk, got


def test_a_fix_is_placed_by_its_utc_on_the_samples_timebase_and_handed_over():
    p, blk, got = _pipeline({"latitude": 35.7, "longitude": 139.7, "height": 40.0}, verdict="used")
    p.feed(blk[:2000])
    # a fix of the epoch of sample 1500, arriving 0.2 s later by the host's clock
    utc = 1.7e9 + 1000.0 + 1500 / 500.0
    fix = GnssFix(
        utc=utc,
        lat=35.7001,
        lon=139.7,
        h=41.0,
        sigma_h=0.02,
        sigma_v=0.03,
        vn=1.0,
        ve=0.0,
        vd=0.0,
        arrival=1000.0 + 3.2,
    )
    p.gnss_fix(fix)
    ((t, t_last, r, sigma, v, arm, gate),) = p.nav.calls
    assert t == pytest.approx(1500 / 500.0, abs=1e-9) and t <= t_last
    from daq.outputs.geodesy import Origin, geodetic_to_local

    want = geodetic_to_local(
        35.7001, 139.7, 41.0, Origin(latitude=35.7, longitude=139.7, height=40.0)
    )[0]
    np.testing.assert_allclose(r, want, atol=1e-9)
    assert r[0] == pytest.approx(11.09, abs=0.01)  # 0.0001 deg north, X magnetic north
    np.testing.assert_allclose(sigma, [0.02 / math.sqrt(2)] * 2 + [0.03])
    np.testing.assert_allclose(v, [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(arm, [0.5, 0.0, 1.0])
    assert gate == pytest.approx(16.27)
    assert p.gnss_status()["used"] == 1
    # one ahead of the samples waits for them
    ahead = fix.with_(utc=1.7e9 + 1000.0 + 2500 / 500.0, arrival=1000.0 + 5.1)
    p.gnss_fix(ahead)
    assert len(p.nav.calls) == 1 and p.gnss_status()["pending"] == 1
    p.feed(blk[2000:2600])
    assert len(p.nav.calls) == 2 and p.nav.calls[1][0] == pytest.approx(5.0, abs=1e-9)


def test_late_fixes_are_dropped_lost_and_regained_are_events_and_the_first_fix_the_origin():
    p, blk, got = _pipeline(verdict="gated")
    p.feed(blk[:1000])
    base = 1.7e9 + 1000.0

    def fix(k, late=0.1):
        return GnssFix(
            utc=base + k / 500.0,
            lat=35.71,
            lon=139.71,
            h=50.0,
            sigma_h=0.02,
            sigma_v=0.04,
            arrival=1000.0 + k / 500.0 + late,
        )

    p.gnss_fix(fix(500))
    assert p.origin.latitude == 35.71 and p.origin.longitude == 139.71  # the first fix
    p.gnss_fix(fix(900, late=1.5))  # older than the budget when it came
    p.gnss_fix(fix(950, late=1.6))
    p.gnss_fix(fix(960, late=-3.0))  # ahead of the host's clock
    st = p.gnss_status()
    assert (st["fixes"], st["gated"], st["dropped_late"], st["dropped_ahead"]) == (4, 1, 2, 1)
    p.feed(blk[1000:3000])  # 5 s without a fix until the next: lost after 2 s
    p.gnss_fix(fix(2990))
    p.feed(blk[3000:3100])
    events = [m for t, m in got if t == "event" and m.kind == "gnss"]
    text = [e.detail for e in events]
    assert text[0].startswith("origin from the first fix: 35.71")
    assert text[1].startswith("first fix: gps 3-D")
    assert text[2].startswith("fix at t=1.000 s gated")
    drops = [x for x in text if x.startswith("fix dropped")]
    assert len(drops) == 2 and "gnss.latency_budget" in drops[0] and "chrony" in drops[1]
    lost = next(e for e in events if e.detail.startswith("GNSS lost"))
    assert lost.t == pytest.approx(1.0 + 2.0, abs=0.05) and not lost.accepted
    assert any(x.startswith("GNSS regained after 5.0 s") for x in text)
    pos = [m for t, m in got if t == "pos"]
    assert pos[0].lat is None and pos[-1].lat is not None  # on the map from the first fix


def test_a_strategy_that_takes_no_fixes_counts_them_not_used_and_says_so_once():
    p, blk, _ = _pipeline(
        {"latitude": 35.7, "longitude": 139.7, "height": 40.0}, strategy="stop-and-go"
    )
    p.feed(blk[:1000])
    for k in range(2):
        p.gnss_fix(
            GnssFix(
                utc=1.7e9 + 1000.5 + 0.5 * k, lat=35.7, lon=139.7, h=40.0, arrival=1000.6 + 0.5 * k
            )
        )
    st = p.gnss_status()
    assert st["fixes"] == 2 and st["not_used"] == 2 and st["used"] == 0 and not st["takes"]
    said = [x for x in p.nav.problems if "GNSS fixes are not used" in x]
    assert len(said) == 1 and "'stop-and-go'" in said[0]


def test_fixes_are_recorded_and_replayed_to_the_same_messages(tmp_path):
    from daq.post.playback import replay_messages
    from daq.record.recorder import GNSS, Recorder, Recording
    from hal.button import DinButton

    board = FakeBoard.from_sim(scenario=Scenario(interval=10.0, seed=3))
    cfg = parse_config(
        {
            "gnss": {"source": "gpsd", "lost_after": 1.0},
            "source": {"kind": "fake", "interval": 10.0, "seed": 3},
        }
    )
    rec = Recorder(
        tmp_path / "s",
        {"survey": "s", "rate_hz": 500.0, "utc_offset": 1.7e9, "seq_start": {}},
        {"daemon": cfg.snapshot(), "calibration": board.cal.config.model_dump(mode="json")},
    )
    got = []
    p = Pipeline(
        cfg.navigation.nav_config(),
        board.cal,
        "s",
        lambda topic, m: got.append((topic, m.to_json())),
        {"pos": 0, "seg": 0, "event": 0, "status": 0},
        utc_offset=1.7e9,
        recorder=rec,
        gnss=cfg.gnss,
        button=DinButton(cfg.button),
    )
    blk = board.block()[:12000]
    blk.host_time[:] = 1000.0 + np.arange(len(blk)) / 500.0 + 0.003
    for a in range(0, 12000, 500):
        p.feed(blk[a : a + 500])
        if a in (1000, 1500, 5000):  # fixes between reads, one of them late
            utc = 1.7e9 + 1000.0 + a / 500.0 - 0.2
            p.gnss_fix(
                GnssFix(
                    utc=utc,
                    lat=35.7,
                    lon=139.7001,
                    h=40.0,
                    sigma_h=0.03,
                    arrival=1000.0 + a / 500.0 + (2.0 if a == 1500 else 0.1),
                )
            )
    rec.close()
    fixes = [r.data for r in Recording(rec.dir).records if r.type == GNSS]
    assert [f["position"] for f in fixes] == [1500, 2000, 5500]
    assert math.isfinite(fixes[0]["t"]) and fixes[0]["vn"] is None  # NaN as null
    replayed = [(t, x) for t, x in replay_messages(rec.dir, ("pos", "seg", "event"))]
    assert replayed == got  # every message, the GNSS events too, byte for byte
    assert sum(1 for t, x in got if t == "event" and b'"gnss"' in x) >= 4


# ------------------------------------------------------------------ files of fixes
def _sim(quality="rtk", outages=(), rate=1.0):
    sc = simulate_scenario_chunks(Scenario(interval=None))
    return sc, simulate_fixes(
        sc.route, sc.profile, sc.earth, ORIGIN, -7.5, quality, rate, 3, outages=outages
    )


@pytest.mark.parametrize("quality", ["rtk-fixed", "gps"])
def test_the_simulated_receiver_errs_as_its_grade_says(quality):
    from daq.outputs.geodesy import Origin, geodetic_to_local

    sc, sim = _sim(quality, rate=5.0)
    o = Origin(latitude=35.7, longitude=139.7, height=40.0, declination=-7.5)
    r = geodetic_to_local(sim.lat, sim.lon, sim.h, o)
    err = r - sim.antenna
    sh = math.sqrt(np.mean(err[:, 0] ** 2 + err[:, 1] ** 2))
    # one survey's draw of a slow bias: within a factor of two of the grade's 1-sigma
    assert 0.5 * GRADES[quality].sigma_h < sh < 2.0 * GRADES[quality].sigma_h
    assert sim.sigma_h == GRADES[quality].sigma_h
    # the bias is slow: neighbouring fixes err alike (white noise alone would not)
    d = np.diff(err[:, 0])
    assert np.std(d) < 0.9 * np.std(err[:, 0]) * math.sqrt(2)


def test_outages_are_placed_by_distance_along_the_route_and_in_its_toml(tmp_path):
    route = tmp_path / "r.toml"
    route.write_text(
        "name = 'r'\n[[waypoint]]\nx = 0.0\ny = 0.0\nz = 0.0\n"
        "[[waypoint]]\nx = 100.0\ny = 0.0\nz = 0.0\n"
        "[[gnss.outage]]\nstart_m = 20.0\nlength_m = 15.0\n"
    )
    sc = simulate_scenario_chunks(Scenario(route=str(route), interval=None))
    assert sc.route.gnss_outages == ((20.0, 15.0),)
    sim = simulate_fixes(
        sc.route, sc.profile, sc.earth, ORIGIN, 0.0, "rtk", 2.0, 1, outages=[(60.0, 10.0)]
    )
    off = sim.s[~sim.ok]
    assert off.min() >= 20.0 and off.max() < 70.0
    assert not ((off >= 35.0) & (off < 60.0)).any()
    assert ((sim.s >= 20.5) & (sim.s < 34.5) & sim.ok).sum() == 0
    bad = tmp_path / "bad.toml"
    bad.write_text(route.read_text().replace("length_m", "lenght_m"))
    from hal.sim.route import RouteError, load_route

    with pytest.raises(RouteError, match=r"gnss\.outage\[0\]\.lenght_m: unknown field"):
        load_route(str(bad))


def test_the_three_files_of_fixes_read_into_the_same_records(tmp_path):
    from daq.post.gnssfile import GnssFileError, read_fixes

    _, sim = _sim(outages=[(30.0, 20.0)])
    write_fixes_csv(tmp_path / "f.csv", sim)
    write_nmea_log(tmp_path / "f.nmea", sim)
    utc0 = float(sim.utc[0] - sim.t[0])
    a, _ = read_fixes(tmp_path / "f.csv")
    b, _ = read_fixes(tmp_path / "f.nmea", utc0)
    with pytest.raises(GnssFileError, match="--gnss-utc0"):
        read_fixes(tmp_path / "f.nmea")
    gpxpy = pytest.importorskip("gpxpy")
    g = gpxpy.gpx.GPX()
    trk = gpxpy.gpx.GPXTrack()
    seg = gpxpy.gpx.GPXTrackSegment()
    from datetime import UTC, datetime

    for f in a:
        seg.points.append(
            gpxpy.gpx.GPXTrackPoint(
                f.lat, f.lon, elevation=f.h, time=datetime.fromtimestamp(f.utc, UTC)
            )
        )
    trk.segments.append(seg)
    g.tracks.append(trk)
    (tmp_path / "f.gpx").write_text(g.to_xml())
    c, _ = read_fixes(tmp_path / "f.gpx", utc0)
    assert len(a) == len(b) == len(c) == int(sim.ok.sum())
    for x, y, z in zip(a, b, c, strict=True):
        assert x.t == pytest.approx(y.t, abs=1e-6) == pytest.approx(z.t, abs=1e-6)
        assert x.lat == pytest.approx(y.lat, abs=5e-9) and x.lat == pytest.approx(z.lat, abs=1e-7)
        assert x.h == pytest.approx(y.h, abs=1e-4) and x.sigma_h == pytest.approx(
            y.sigma_h, rel=0.01
        )


def test_replay_with_fixes_and_the_live_trajectory(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cli = [sys.executable, "-m", "daq.cli"]
    run = subprocess.run(
        [
            *cli,
            "simulate",
            "--route",
            "walk",
            "--gnss",
            "rtk",
            "--gnss-outage",
            "10:10",
            "--json",
            "--out",
            str(tmp_path / "s.csv"),
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    figures = json.loads(run.stdout)
    assert figures["gnss"]["outage_epochs"] > 3 and (tmp_path / "s.gnss.nmea").exists()
    r = subprocess.run(
        [
            *cli,
            "replay",
            str(tmp_path / "s.csv"),
            "--gnss",
            str(tmp_path / "s.gnss.csv"),
            "--json",
            "--out",
            str(tmp_path / "o.csv"),
            "--live-out",
            str(tmp_path / "live.csv"),
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["gnss"]["fixes"] == figures["gnss"]["fixes"] > 10
    assert any(p.startswith("origin: the first fix") for p in out["problems"])
    final = (tmp_path / "o.csv").read_text().splitlines()
    live = (tmp_path / "live.csv").read_text().splitlines()
    assert final[0] == live[0] and len(final) == len(live)
    assert final[1:] != live[1:]  # corrected at the stops, live as it came
    assert ",35.7" in live[1]  # on the map: the first fix's origin


def test_the_simulated_receiver_on_a_pty_read_by_the_nmea_serial_reader(tmp_path):
    """``[gnss] source = "nmea"``'s reader (pyserial, pynmea2) on the simulator's receiver
    served in real time on a pseudo-terminal, as a USB receiver is."""
    import time

    from hal.gnss.nmea import NmeaSerialReader
    from hal.sim.gnss import NmeaPty

    sc = simulate_scenario_chunks(Scenario(route="walk", interval=None))
    utc0 = time.time() - 9.5  # the survey began 9.5 s ago: the epochs from t = 10 s on
    sim = simulate_fixes(
        sc.route, sc.profile, sc.earth, ORIGIN, 0.0, "dgps", 5.0, 1, utc0, duration=13.0
    )
    link = str(tmp_path / "gps0")
    srv = NmeaPty(sim, link, latency=0.05).start()
    rd = NmeaSerialReader(link, 115200, backoff=(0.05, 0.1)).start()
    got, end = [], time.monotonic() + 10.0
    try:
        while time.monotonic() < end and len(got) < 10:
            got += rd.take()
            time.sleep(0.05)
    finally:
        rd.stop()
        srv.stop()
    assert len(got) >= 10 and rd.stats["checksum"] == 0, (rd.stats, rd.last_error)
    truth = {round(u, 2): k for k, u in enumerate(sim.utc)}
    for f in got:
        k = truth[round(f.utc, 2)]
        assert f.status == 2 and f.mode == 3 and f.satellites == 14
        assert f.lat == pytest.approx(sim.lat[k], abs=1e-8) and f.device == link
        assert f.sigma_h == pytest.approx(sim.sigma_h, rel=1e-3)
        # out 50 ms after its epoch, complete at its last sentence
        assert 0.0 < f.arrival - (time.monotonic() - time.time()) - f.utc < 0.5

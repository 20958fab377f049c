"""daq.outputs.nmea: every sentence read back by pynmea2 (its checksum check on), the rate gate,
the TCP server with real sockets (many clients, a stalled one dropped, a busy port
refused) and the pseudo-terminal a serial app reads."""

from __future__ import annotations

import math
import os
import select
import socket
import time
from datetime import UTC, date, datetime
from datetime import time as dtime

import numpy as np
import pynmea2
import pytest
from pydantic import ValidationError

from daq.daemon.nmeaserver import NmeaError, NmeaServer
from daq.outputs.nmea import (
    KNOTS_PER_MPS,
    Fix,
    NmeaConfig,
    RateGate,
    gga,
    gst,
    parse_endpoint,
    rmc,
    sentences,
    speed_course,
    vtg,
    zda,
)

# 2024-07-01 03:04:05.25 UTC
UTC0 = datetime(2024, 7, 1, 3, 4, 5, 250000, tzinfo=UTC).timestamp()
FIX = Fix(
    utc=UTC0,
    lat=35.712345678,
    lon=139.765432109,
    h=41.234,
    speed=1.4,
    course=63.5,
    sigma_h=0.25,
    sigma_v=0.08,
    valid=True,
)
# six decimals of minutes: a rounding of at most 0.5e-6 / 60 deg
ANGLE_TOL = 0.5e-6 / 60 + 1e-12


def parse(line: str):
    return pynmea2.parse(line, check=True)


def test_a_corrupted_sentence_fails_pynmea2s_checksum():
    line = gga(FIX)
    parse(line)
    bad = line.replace("6,00", "1,00")
    with pytest.raises(pynmea2.ChecksumError):
        parse(bad)


def test_gga_round_trips_quality_6_and_the_ellipsoidal_height():
    m = parse(gga(FIX))
    assert m.talker == "GN" and m.sentence_type == "GGA"
    assert m.timestamp == dtime(3, 4, 5, 250000, tzinfo=m.timestamp.tzinfo)
    assert m.latitude == pytest.approx(FIX.lat, abs=ANGLE_TOL)
    assert m.longitude == pytest.approx(FIX.lon, abs=ANGLE_TOL)
    assert m.gps_qual == 6  # estimated (dead reckoning)
    assert m.num_sats == "00"
    assert m.altitude == pytest.approx(41.234, abs=5e-4) and m.altitude_units == "M"
    assert float(m.geo_sep) == 0.0  # so altitude + separation = ellipsoidal height


def test_invalid_fix_is_quality_0_without_a_position():
    bad = Fix(**{**FIX.__dict__, "valid": False})
    m = parse(gga(bad))
    assert m.gps_qual == 0 and m.lat == "" and m.lon == "" and m.altitude is None
    r = parse(rmc(bad))
    assert r.status == "V" and r.mode_indicator == "N" and r.lat == ""
    v = parse(vtg(bad))
    assert v.faa_mode == "N" and v.true_track is None
    s = parse(gst(bad))
    assert s.std_dev_latitude is None and s.std_dev_altitude is None


def test_rmc_status_mode_speed_course_date_and_variation():
    m = parse(rmc(FIX, declination=-7.5))
    assert m.status == "A" and m.mode_indicator == "E"
    assert m.latitude == pytest.approx(FIX.lat, abs=ANGLE_TOL)
    assert m.longitude == pytest.approx(FIX.lon, abs=ANGLE_TOL)
    assert m.spd_over_grnd == pytest.approx(1.4 * 3600 / 1852, abs=5e-4)  # knots
    assert m.true_course == pytest.approx(63.5, abs=5e-3)
    assert m.datestamp == date(2024, 7, 1)
    assert m.mag_variation == "7.5" and m.mag_var_dir == "W"  # declination west
    m = parse(rmc(FIX))
    assert m.mag_variation == "" and m.mag_var_dir == ""


def test_vtg_true_and_magnetic_course_and_both_speeds():
    m = parse(vtg(FIX, declination=-7.5))
    assert m.true_track == pytest.approx(63.5)
    # magnetic north 7.5 deg west of true: a course reads 7.5 deg more on the compass
    assert float(m.mag_track) == pytest.approx(71.0)
    assert float(m.spd_over_grnd_kts) == pytest.approx(1.4 * KNOTS_PER_MPS, abs=5e-4)
    assert m.spd_over_grnd_kmph == pytest.approx(1.4 * 3.6, abs=5e-4)
    assert m.faa_mode == "E"


def test_gst_splits_sigma_h_onto_the_axes_and_keeps_its_length():
    m = parse(gst(FIX))
    assert m.std_dev_latitude == pytest.approx(0.25 / math.sqrt(2), abs=5e-4)
    assert m.std_dev_longitude == pytest.approx(0.25 / math.sqrt(2), abs=5e-4)
    assert math.hypot(m.std_dev_latitude, m.std_dev_longitude) == pytest.approx(0.25, abs=1e-3)
    assert m.std_dev_altitude == pytest.approx(0.08)
    assert m.std_dev_major == m.std_dev_minor == m.std_dev_latitude
    assert m.rms is None


def test_zda_date_and_time():
    m = parse(zda(FIX))
    assert (m.day, m.month, m.year) == (1, 7, 2024)
    assert m.timestamp.hour == 3 and m.timestamp.minute == 4 and m.timestamp.second == 5
    assert (m.local_zone, m.local_zone_minutes) == (0, 0)
    assert zda(Fix(**{**FIX.__dict__, "utc": math.nan})) is None


def test_talker_and_sentence_order_are_configurable():
    lines = sentences(FIX, "IN", ["RMC", "GGA", "GST"])
    msgs = [parse(s) for s in lines]
    assert [(m.talker, m.sentence_type) for m in msgs] == [
        ("IN", "RMC"),
        ("IN", "GGA"),
        ("IN", "GST"),
    ]
    with pytest.raises(ValueError, match="GSV"):
        sentences(FIX, "GN", ["GSV"])


@pytest.mark.parametrize(
    "lat, lon", [(-33.8688, -70.6), (0.0, -0.0000001), (89.9999999, 179.9999999), (-90, -180)]
)
def test_hemispheres_and_extremes_round_trip(lat, lon):
    fix = Fix(UTC0, lat, lon, -1234.567, 99.9, 359.999, 12.3, 45.6, True)
    for line in sentences(fix, "GN", declination=-123.4):
        assert len(line) <= 82, line  # NMEA 0183's limit, $ to checksum
        m = parse(line)
        if hasattr(m, "latitude") and m.lat:
            assert m.latitude == pytest.approx(lat, abs=ANGLE_TOL)
            assert m.longitude == pytest.approx(lon, abs=ANGLE_TOL)


def test_minutes_and_seconds_carry_when_rounded():
    m = parse(gga(Fix(UTC0, 35.99999999999, 139.0 - 1e-12, 0.0)))
    assert m.lat == "3600.000000" and m.lon == "13900.000000"
    t = datetime(2024, 12, 31, 23, 59, 59, 999000, tzinfo=UTC).timestamp()
    z = parse(zda(Fix(t, 0.0, 0.0, 0.0)))
    assert (z.year, z.month, z.day) == (2025, 1, 1) and z.timestamp.hour == 0


def test_speed_course_of_enu_velocities():
    speed, course = speed_course([[1.0, 1.0, 0.3], [-2.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    np.testing.assert_allclose(speed, [math.sqrt(2), 2.0, 1.0])
    np.testing.assert_allclose(course, [45.0, 270.0, 180.0])


# -- rate ------------------------------------------------------------------------------


def test_rate_gate_picks_the_first_sample_of_each_tick():
    t = np.arange(0, 1000) / 500.0 + 100.0  # 2 s at 500 Hz
    picks = RateGate(5.0).pick(t)
    np.testing.assert_allclose(t[picks], 100.0 + np.arange(10) * 0.2, rtol=0, atol=1e-9)


def test_rate_gate_is_the_same_for_any_batch_split():
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.001, 0.004, 5000))
    whole = RateGate(7.0).pick(t)
    gate, got, i = RateGate(7.0), [], 0
    while i < t.size:
        n = int(rng.integers(1, 200))
        got.extend(i + gate.pick(t[i : i + n]))
        i += n
    np.testing.assert_array_equal(got, whole)
    assert whole.size == pytest.approx(t[-1] * 7.0, abs=2)


def test_rate_gate_never_repeats_a_tick_for_overlapping_batches():
    gate, emitted, seen = RateGate(5.0), [], set()
    for end in np.arange(0.0, 3.0, 0.013):  # each batch the last 0.18 s: they overlap
        t = end - np.arange(9, -1, -1) * 0.02
        emitted.extend(np.floor(t[gate.pick(t)] * 5.0 + 1e-6))
        seen.update(np.floor(t * 5.0 + 1e-6))
    assert len(emitted) == len(set(emitted))  # no tick twice
    assert set(emitted) == seen  # and none missed


def test_rate_gate_emits_once_after_a_gap_and_never_a_nan():
    gate = RateGate(5.0)
    assert list(gate.pick([0.0, 0.1, 0.3, np.nan, 1.1, 1.15])) == [0, 2, 4]
    with pytest.raises(ValueError, match="rate_hz"):
        RateGate(0.0)


# -- config ----------------------------------------------------------------------------


def test_config_defaults_and_errors_name_the_field():
    c = NmeaConfig()
    assert (c.endpoint, c.rate_hz, c.talker) == ("tcp://127.0.0.1:10110", 5.0, "GN")
    assert c.sentences == ["GGA", "RMC", "VTG", "GST", "ZDA"]
    for kw, field in [
        ({"rate_hz": 0.5}, "rate_hz"),
        ({"rate_hz": 11}, "rate_hz"),
        ({"talker": "GP"}, "talker"),
        ({"endpoint": "udp://x:1"}, "endpoint"),
        ({"sentences": ["GGA", "GGA"]}, "sentences"),
        ({"sentences": ["GSV"]}, "sentences"),
        ({"pty": "/nonexistent-dir/gps"}, "pty"),
        ({"port": 1}, "port"),
    ]:
        with pytest.raises(ValidationError) as e:
            NmeaConfig(**kw)
        assert e.value.errors()[0]["loc"][0] == field


def test_endpoints():
    assert parse_endpoint("tcp://127.0.0.1:10110") == ("127.0.0.1", 10110)
    assert parse_endpoint("tcp://[::1]:0") == ("::1", 0)
    for bad in ["127.0.0.1:10110", "tcp://127.0.0.1", "tcp://h:70000", "ipc://insd-nmea"]:
        with pytest.raises(ValueError, match="nmea.endpoint"):
            parse_endpoint(bad)


# -- the server ------------------------------------------------------------------------


def _read_lines(sock: socket.socket, n: int, timeout: float = 5.0) -> list[str]:
    buf, deadline = b"", time.monotonic() + timeout
    while buf.count(b"\r\n") < n and time.monotonic() < deadline:
        r, _, _ = select.select([sock], [], [], 0.05)
        if r:
            chunk = sock.recv(65536)
            if not chunk:
                break
            buf += chunk
    return buf.decode("ascii").split("\r\n")[:n]


def _connect(srv: NmeaServer) -> socket.socket:
    before = srv.stats["accepted"]
    s = socket.create_connection(srv.address, timeout=2)
    deadline = time.monotonic() + 2
    while srv.stats["accepted"] == before and time.monotonic() < deadline:
        srv.poll()
        time.sleep(0.001)
    return s


def test_every_client_gets_every_sentence():
    with NmeaServer("tcp://127.0.0.1:0") as srv:
        a, b = _connect(srv), _connect(srv)
        assert srv.stats["clients"] == 2
        for k in range(3):
            srv.send(sentences(Fix(UTC0 + k, 35.7 + k * 1e-5, 139.7, 40.0, valid=True)))
        for s in (a, b):
            msgs = [parse(line) for line in _read_lines(s, 15)]
            lats = [m.latitude for m in msgs if m.sentence_type == "GGA"]
            np.testing.assert_allclose(lats, 35.7 + np.arange(3) * 1e-5, rtol=0, atol=ANGLE_TOL)
            s.close()


def test_a_stalled_client_is_dropped_and_never_slows_the_caller():
    with NmeaServer("tcp://127.0.0.1:0", max_buffer=8192) as srv:
        stalled = socket.socket()
        stalled.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        stalled.connect(srv.address)  # and never reads
        good = _connect(srv)
        batch = sentences(FIX)
        worst, got = 0.0, b""
        for _ in range(2000):  # 2000 x 5 sentences: ~700 kB, far past both buffers
            t0 = time.perf_counter()
            srv.send(batch)
            worst = max(worst, time.perf_counter() - t0)
            r, _, _ = select.select([good], [], [], 0)
            if r:
                got += good.recv(1 << 20)
        deadline = time.monotonic() + 5
        while got.count(b"\r\n") < 2000 * len(batch) and time.monotonic() < deadline:
            srv.poll()
            r, _, _ = select.select([good], [], [], 0.05)
            if r:
                got += good.recv(1 << 20)
        assert srv.stats["dropped"] == 1 and srv.stats["clients"] == 1
        assert got.count(b"\r\n") == 2000 * len(batch)  # the reading client lost nothing
        assert worst < 0.5  # a blocking write would have hung here for good
        stalled.close()
        good.close()


def test_clients_that_hang_up_are_removed():
    with NmeaServer("tcp://127.0.0.1:0") as srv:
        a = _connect(srv)
        a.close()
        for _ in range(3):
            srv.send(sentences(FIX))
        assert srv.stats["clients"] == 0 and srv.stats["closed"] == 1


def test_clients_past_the_limit_are_refused():
    with NmeaServer("tcp://127.0.0.1:0", max_clients=1) as srv:
        a = _connect(srv)
        b = socket.create_connection(srv.address, timeout=2)
        srv.send(sentences(FIX))
        assert srv.stats["clients"] == 1 and srv.stats["refused"] == 1
        b.settimeout(2)
        assert b.recv(100) == b""  # closed on it
        assert _read_lines(a, 1)[0].startswith("$GNGGA")
        a.close()
        b.close()


def test_a_port_in_use_is_a_clear_error_before_anything_starts():
    other = socket.socket()
    other.bind(("127.0.0.1", 0))
    other.listen(1)
    port = other.getsockname()[1]
    try:
        srv = NmeaServer(f"tcp://127.0.0.1:{port}")
        with pytest.raises(NmeaError, match=rf"nmea.endpoint: tcp://127.0.0.1:{port}: .*in use"):
            srv.bind()
        with pytest.raises(NmeaError, match="not bound"):
            srv.send(["$x"])
    finally:
        other.close()


def test_an_address_not_of_this_machine_is_a_clear_error():
    with pytest.raises(NmeaError, match="not an address of this machine"):
        NmeaServer("tcp://192.0.2.1:10110").bind()  # TEST-NET-1: bind only, nothing sent


def test_the_pty_serves_a_serial_reader_and_stays_fresh(tmp_path):
    import serial

    link = str(tmp_path / "insd-nmea")
    with NmeaServer("tcp://127.0.0.1:0", pty_link=link) as srv:
        assert os.path.islink(link) and srv.pty_path == link
        # nobody reads for a while: the pty must not fill up with stale sentences
        for k in range(2000):
            srv.send(sentences(Fix(UTC0 + k * 0.2, 35.7, 139.7, 40.0)))
        assert srv.stats["pty_flushed"] > 0
        port = serial.Serial(link, 4800, timeout=0.2)
        try:
            srv.send(sentences(Fix(UTC0 + 2000 * 0.2, 35.7, 139.7, 40.0)))
            data = b""
            deadline = time.monotonic() + 3
            while data.count(b"\r\n") < 5 and time.monotonic() < deadline:
                data += port.read(4096)
        finally:
            port.close()
        lines = [ln for ln in data.decode("ascii").split("\r\n") if ln]
        first = parse(lines[0])  # starts on a whole sentence
        # and is from the last buffer's worth, not the first batches
        t_first = datetime.combine(date(2024, 7, 1), first.timestamp).timestamp()
        assert t_first > UTC0 + 1500 * 0.2
        assert all(parse(ln) for ln in lines)
    assert not os.path.lexists(link)  # the link goes with the server


def test_fixes_nobody_listens_to_are_counted_not_formatted():
    """With no client (and no pty) the feed formats nothing, counts the fixes it let
    pass, and a client that connects later gets the fixes from then on."""
    from daq.daemon.nmeaserver import NmeaFeed
    from daq.outputs.geodesy import Origin

    origin = Origin(latitude=35.7, longitude=139.7, height=40.0)
    utc = UTC0 - 0.25 + np.arange(200) / 50.0  # 4 s at 50 Hz: ticks every 10 samples
    xyz, vel = np.zeros((200, 3)), np.zeros((200, 3))
    ones = np.ones(200)

    def feed(f, b):
        return f.feed(utc[b], xyz[b], vel[b], 0.2 * ones[b], 0.1 * ones[b], ones[b] > 0)

    with NmeaServer("tcp://127.0.0.1:0") as srv:
        f = NmeaFeed(NmeaConfig(rate_hz=5), origin, srv)
        assert sum(feed(f, slice(i, i + 10)) for i in range(0, 100, 10)) == 0
        assert srv.stats["unheard"] == 10 and srv.stats["batches"] == 0
        client = _connect(srv)
        assert sum(feed(f, slice(i, i + 10)) for i in range(100, 200, 10)) == 10
        msgs = [parse(x) for x in _read_lines(client, 50)]
        client.close()
    t = [
        datetime.combine(date(2024, 7, 1), m.timestamp).timestamp()
        for m in msgs
        if m.sentence_type == "GGA"
    ]
    assert len(t) == 10 and min(t) >= utc[100] - 1e-3  # only what came after it
    assert srv.stats["unheard"] == 10


def test_gga_says_the_receivers_quality_while_fixes_aid_and_6_in_an_outage():
    """The pipeline's states with the survey's GNSS beside them: within lost_after of
    the latest fix the filter took, GGA carries that fix's quality (4: RTK fixed) and
    RMC its mode (R); after it, 6 and E (dead reckoning); GST the filter's sigma."""
    from types import SimpleNamespace

    from daq.daemon.nmeaserver import NmeaFeed
    from daq.outputs.geodesy import Origin
    from ins.results import StateBlock

    origin = Origin(latitude=35.7, longitude=139.7, height=40.0)
    n = 250  # 5 s at 50 Hz
    t = np.arange(n) / 50.0
    st = StateBlock(
        t,
        np.zeros((n, 3)),
        np.zeros((n, 3)),
        np.tile([1.0, 0, 0, 0], (n, 1)),
        np.ones(n, np.int32),
        np.ones(n, np.uint8),
        np.ones(n, bool),
        np.zeros(n, np.uint8),
        np.full(n, 0.03),
        np.full(n, 0.05),
    )
    with NmeaServer("tcp://127.0.0.1:0") as srv:
        client = _connect(srv)
        feed = NmeaFeed(NmeaConfig(rate_hz=1), origin, srv)
        feed.aid = SimpleNamespace(
            last_used=SimpleNamespace(t=1.0, status=3), cfg=SimpleNamespace(lost_after=2.0)
        )
        for i in range(0, n, 25):
            part = StateBlock(
                *(getattr(st, f)[i : i + 25] for f in StateBlock.__dataclass_fields__)
            )
            feed.states(part, part.valid, UTC0 + part.t)
        msgs = [parse(x) for x in _read_lines(client, 25)]
        client.close()
    gga = [m for m in msgs if m.sentence_type == "GGA"]
    rmc = [m for m in msgs if m.sentence_type == "RMC"]
    gst = [m for m in msgs if m.sentence_type == "GST"]
    sent = [datetime.combine(date(2024, 7, 1), m.timestamp).timestamp() - UTC0 for m in gga]
    q = [int(m.gps_qual) for m in gga]
    assert len(gga) == 5 and q == [4 if s <= 3.0 else 6 for s in sent] and 6 in q and 4 in q
    assert [m.mode_indicator for m in rmc] == ["R" if x == 4 else "E" for x in q]
    assert float(gst[0].std_dev_latitude) == pytest.approx(0.03 / math.sqrt(2), abs=1e-3)


def test_the_feed_turns_a_batch_of_fixed_frame_samples_into_sentences():
    from daq.daemon.nmeaserver import NmeaFeed
    from daq.outputs.geodesy import Origin, local_to_geodetic

    origin = Origin(latitude=35.7, longitude=139.7, height=40.0, declination=-7.5)
    with pytest.raises(NmeaError, match="navigation.origin"):
        NmeaFeed(NmeaConfig(), None, NmeaServer("tcp://127.0.0.1:0"))
    with NmeaServer("tcp://127.0.0.1:0") as srv:
        client = _connect(srv)
        feed = NmeaFeed(NmeaConfig(rate_hz=5, talker="IN"), origin, srv)
        utc = UTC0 - 0.25 + np.arange(100) / 50.0  # 2 s at 50 Hz
        vel = np.tile([1.0, 0.0, 0.0], (100, 1))  # magnetic north at 1 m/s
        xyz = (utc - utc[0])[:, None] * vel
        sent = 0
        for i in range(0, 100, 7):  # the loop's batches
            b = slice(i, i + 7)
            n = utc[b].size
            sent += feed.feed(
                utc[b], xyz[b], vel[b], np.full(n, 0.2), np.full(n, 0.1), np.ones(n, bool)
            )
        assert sent == 10  # ticks at 0.0, 0.2, ..., 1.8 s past UTC0 - 0.25's tick
        msgs = [parse(x) for x in _read_lines(client, sent * 5)]
        client.close()
    ggas = [m for m in msgs if m.sentence_type == "GGA"]
    rmcs = [m for m in msgs if m.sentence_type == "RMC"]
    assert len(ggas) == 10 and all(m.talker == "IN" for m in msgs)
    for m in ggas:
        t = datetime.combine(date(2024, 7, 1), m.timestamp).timestamp()
        assert round(t * 5) == t * 5  # on the 5 Hz ticks
        i = int(np.argmin(abs(utc - t)))
        lat, lon, _ = local_to_geodetic(xyz[i], origin)
        assert m.latitude == pytest.approx(lat[0], abs=ANGLE_TOL)
        assert m.longitude == pytest.approx(lon[0], abs=ANGLE_TOL)
    assert all(m.true_course == pytest.approx(360 - 7.5) for m in rmcs)  # true bearing of X


def test_a_hundred_clients_at_once_are_each_served_or_refused_at_once():
    """100 connections at the same moment, 16 served: with a listen backlog of 8, 82 of
    them were left connected and never served (nor closed). Now every one either gets
    the sentences or is closed within the next call."""
    with NmeaServer("tcp://127.0.0.1:0", max_clients=16) as srv:
        socks = []
        for _ in range(100):
            s = socket.socket()
            s.setblocking(False)
            s.connect_ex(srv.address)
            socks.append(s)
        heard: dict[int, str] = {}
        end = time.monotonic() + 3.0
        while time.monotonic() < end and len(heard) < len(socks):
            srv.send(sentences(FIX))
            for i, s in enumerate(socks):
                if i not in heard:
                    try:
                        heard[i] = "served" if s.recv(4096) else "refused"
                    except BlockingIOError:
                        pass
                    except OSError:
                        heard[i] = "refused"
            time.sleep(0.05)
        for s in socks:
            s.close()
        kinds = list(heard.values())
        assert len(heard) == 100, f"{100 - len(heard)} clients neither served nor refused"
        assert kinds.count("served") == 16 and srv.stats["refused"] == 84


def test_out_of_file_descriptors_a_call_returns_and_the_next_tries_again(tmp_path):
    """A server that cannot accept (the process at its open files limit) returns from
    the call, the client left queued for the next one: it used to try again at once,
    for ever, and hold the daemon's loop with it."""
    import json
    import subprocess
    import sys

    from tests.test_daq_e2e import ROOT

    child = """
import json, os, resource, sys, time
from daq.daemon.nmeaserver import NmeaServer
srv = NmeaServer("tcp://127.0.0.1:0", max_clients=500).bind()
resource.setrlimit(resource.RLIMIT_NOFILE, (len(os.listdir("/proc/self/fd")) + 4,
                                            resource.getrlimit(resource.RLIMIT_NOFILE)[1]))
print(srv.port, flush=True)
sys.stdin.readline()  # the clients have connected
worst, calls, t0 = 0.0, 0, time.monotonic()
while time.monotonic() - t0 < 1.0:
    t = time.monotonic()
    srv.poll()
    worst, calls = max(worst, time.monotonic() - t), calls + 1
    time.sleep(0.01)
print(json.dumps({"worst": worst, "calls": calls, **srv.stats}), flush=True)
"""
    p = subprocess.Popen(
        [sys.executable, "-c", child],
        cwd=ROOT,
        text=True,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
    )
    socks = []
    try:
        port = int(p.stdout.readline())
        for _ in range(50):
            socks.append(socket.socket())
            socks[-1].setblocking(False)
            socks[-1].connect_ex(("127.0.0.1", port))
        time.sleep(0.2)
        p.stdin.write("go\n")
        p.stdin.flush()
        out, _ = p.communicate(timeout=20)
    finally:
        if p.poll() is None:
            p.kill()
        for s in socks:
            s.close()
    got = json.loads(out)
    assert got["accept_failed"] > 0 and got["calls"] > 10 and got["worst"] < 0.1, got
    assert 0 < got["accepted"] < 50

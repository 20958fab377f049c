"""A GNSS receiver's NMEA 0183, read by insd itself: GGA, RMC, GST and VTG (ZDA for
the date) parsed by pynmea2 (a well-kept parser: every sentence's checksum checked,
the fields typed), gathered into one fix per epoch.

An epoch is the sentences of one time stamp (VTG has none: it belongs to the epoch
being read). It is complete when every kind of sentence the previous epoch had has
come (the receiver's own set, learned), when a sentence of another time comes, or
:data:`EPOCH_WAIT` after its first sentence (``poll``).

The fix: position and quality from GGA (quality 1, 2, 3, 4, 5 are fixes; 0 none, 6
dead reckoning), RMC's status A and its date, FAA mode E (estimated) or N as no fix;
height = GGA's altitude + geoid separation (the ellipsoidal height); the sigmas from
GST (latitude and longitude 1-sigma, altitude 1-sigma), or without GST the HDOP times
a rough user range error per quality (:data:`UERE`); velocity from RMC (or VTG) speed
and true course, north and east (no vertical in NMEA).

:class:`NmeaSerialReader` reads a serial port in a thread (pyserial), reopening it with
backoff; :func:`read_nmea_log` a file of sentences (a receiver's log, the simulator's).
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Iterator
from datetime import UTC, date, datetime, timedelta

from hal.gnss.fix import GGA_QUALITY, NAN, GnssFix
from hal.gnss.gpsd import GnssThread

KNOTS = 1852.0 / 3600.0  # m/s per knot
#: s an epoch waits for the rest of its sentences after its first
EPOCH_WAIT = 0.5
#: rough 1-sigma user range error per gpsd status (m), for a receiver without GST:
#: sigma_h = HDOP * UERE
UERE = {1: 3.0, 2: 1.0, 3: 0.02, 4: 0.3, 9: 3.0}
KINDS = ("GGA", "RMC", "GST", "VTG", "ZDA")


def _f(v) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return NAN
    return x if math.isfinite(x) else NAN


class NmeaEpochs:
    """NMEA lines in, fixes out (no I/O). ``feed(line, now)``: the fixes it completes
    (``now`` host CLOCK_MONOTONIC, s; the fix's ``arrival``); ``poll(now)``: those whose
    wait is over; ``flush()`` the last one (a file's end). ``host_utc``: the host's UTC
    now (the date of sentences without one: GGA alone), None for a log file (then a fix
    without a date waits for one). ``device`` names the fixes' source. Counters in
    ``stats`` (``checksum``: sentences whose checksum failed)."""

    def __init__(self, device: str = "", host_utc=time.time):
        import pynmea2

        self._nmea = pynmea2
        self.device = device
        self.host_utc = host_utc
        self._key: str | None = None  # the open epoch's time stamp
        self._closed: str | None = None  # the last epoch's, given
        self._epoch: dict = {}
        self._started = 0.0
        self._learned: set[str] = set()
        self._date: date | None = None
        self._last_t = None  # the time of day of the last fix given (midnight)
        self.last: dict = {}
        self.stats = {
            "sentences": 0,
            "checksum": 0,
            "bad": 0,
            "other": 0,
            "fixes": 0,
            "no_fix": 0,
            "dead_reckoning": 0,
            "undated": 0,
        }

    def feed(self, line: str, now: float) -> list[GnssFix]:
        line = line.strip()
        if not line.startswith("$"):
            return []
        self.stats["sentences"] += 1
        try:
            msg = self._nmea.parse(line, check=True)
        except self._nmea.ChecksumError:
            self.stats["checksum"] += 1
            return []
        except (self._nmea.ParseError, ValueError, AttributeError, TypeError):
            self.stats["bad"] += 1
            return []
        kind = getattr(msg, "sentence_type", "")
        if kind not in KINDS:
            self.stats["other"] += 1
            return []
        if kind == "ZDA":
            self._zda(msg)
            return []
        out: list[GnssFix] = []
        key = None if kind == "VTG" else (msg.data[0] if msg.data else "")
        if key is not None and key == self._closed and key != self._key:
            return out  # a straggler of an epoch already given
        if key is not None and key != self._key:
            out += self._close(now)
            self._key, self._started = key, now
        if self._key is None:
            return out  # a VTG before any timed sentence
        self._epoch[kind] = msg
        if self._learned and self._learned <= set(self._epoch):
            out += self._close(now)
        return out

    def poll(self, now: float) -> list[GnssFix]:
        if self._epoch and now - self._started >= EPOCH_WAIT:
            return self._close(now)
        return []

    def flush(self, now: float = NAN) -> list[GnssFix]:
        return self._close(now)

    def _zda(self, m) -> None:
        try:
            self._date = date(int(m.year), int(m.month), int(m.day))
        except (TypeError, ValueError):
            self.stats["bad"] += 1

    def _close(self, now: float) -> list[GnssFix]:
        ep, self._epoch = self._epoch, {}
        key, self._key = self._key, None
        self._closed = key
        if not ep:
            return []
        self._learned = set(ep)
        fix = self._fix(ep, key)
        if fix is None:
            return []
        self.stats["fixes"] += 1
        return [fix.with_(arrival=now)]

    def _utc(self, ep: dict, tod) -> float:
        rmc = ep.get("RMC")
        d = getattr(rmc, "datestamp", None) if rmc is not None else None
        if isinstance(d, date):
            self._date = d
        elif self._date is not None and self._last_t is not None and tod < self._last_t:
            self._date = self._date + timedelta(days=1)  # past midnight since the last
        elif self._date is None and self.host_utc is not None:
            # no date yet (GGA alone): the host's, the one that puts the fix nearest now
            now = datetime.fromtimestamp(self.host_utc(), UTC)
            best = min(
                (now.date() + timedelta(days=k) for k in (-1, 0, 1)),
                key=lambda dd: abs((datetime.combine(dd, tod) - now).total_seconds()),
            )
            self._date = best
        if self._date is None:
            return NAN
        self._last_t = tod
        return datetime.combine(self._date, tod).timestamp()

    def _fix(self, ep: dict, key) -> GnssFix | None:
        gga, rmc, gst, vtg = (ep.get(k) for k in ("GGA", "RMC", "GST", "VTG"))
        timed = next((m for m in (gga, rmc, gst) if m is not None), None)
        tod = getattr(timed, "timestamp", None)
        if tod is None:
            self.stats["bad"] += 1
            return None
        if tod.tzinfo is None:
            tod = tod.replace(tzinfo=UTC)
        faa = (getattr(rmc, "mode_indicator", "") if rmc is not None else "") or (
            getattr(vtg, "faa_mode", "") if vtg is not None else ""
        )
        status, mode = 1, 2
        sats, hdop, h = -1, NAN, NAN
        if gga is not None:
            q = int(_f(gga.gps_qual)) if math.isfinite(_f(gga.gps_qual)) else 0
            if q == 0:
                return self._none("no_fix", 1, -1)
            status = GGA_QUALITY.get(q, 1)
            sats = int(_f(gga.num_sats)) if math.isfinite(_f(gga.num_sats)) else -1
            hdop = _f(gga.horizontal_dil)
            alt, sep = _f(gga.altitude), _f(gga.geo_sep)
            if math.isfinite(alt):
                h, mode = alt + (sep if math.isfinite(sep) else 0.0), 3
        if rmc is not None and rmc.status != "A":
            return self._none("no_fix", 1, sats)
        if faa == "N":
            return self._none("no_fix", 1, sats)
        if faa in ("E", "M", "S"):
            status = {"E": 5, "M": 7, "S": 8}[faa]
        if status in (5, 6, 7, 8):
            return self._none("dead_reckoning", mode, sats, status)
        src = gga if gga is not None else rmc
        if src is None:
            self.stats["no_fix"] += 1
            return None
        lat, lon = _f(src.latitude), _f(src.longitude)
        if not (math.isfinite(lat) and math.isfinite(lon)) or (not src.lat and not src.lon):
            return self._none("no_fix", 1, sats)
        utc = self._utc(ep, tod)
        if not math.isfinite(utc):
            self.stats["undated"] += 1
            return None
        sh = sv = NAN
        how = ""
        if gst is not None:
            slat, slon = _f(gst.std_dev_latitude), _f(gst.std_dev_longitude)
            if math.isfinite(slat) and math.isfinite(slon):
                sh, sv, how = math.hypot(slat, slon), _f(gst.std_dev_altitude), "gst"
        if not math.isfinite(sh) and math.isfinite(hdop):
            sh, how = hdop * UERE.get(status, 3.0), "hdop"
        speed = course = NAN
        if rmc is not None:
            speed, course = _f(rmc.spd_over_grnd) * KNOTS, _f(rmc.true_course)
        if not math.isfinite(speed) and vtg is not None:
            speed, course = _f(vtg.spd_over_grnd_kmph) / 3.6, _f(vtg.true_track)
        vn = ve = NAN
        if math.isfinite(speed):
            c = math.radians(course) if math.isfinite(course) else 0.0
            vn, ve = speed * math.cos(c), speed * math.sin(c)
            if not math.isfinite(course) and speed > 0:
                vn = ve = NAN  # a speed without a direction
        self.last = {
            "mode": mode,
            "status": status,
            "satellites": sats,
            "device": self.device,
            "at": time.monotonic(),
        }
        return GnssFix(
            utc=utc,
            lat=lat,
            lon=lon,
            h=h if mode == 3 else NAN,
            sigma_h=sh,
            sigma_v=sv if mode == 3 else NAN,
            vn=vn,
            ve=ve,
            mode=mode,
            status=status,
            satellites=sats,
            device=self.device,
            sigma_from=how,
        )

    def _none(self, why: str, mode: int, sats: int, status=None) -> None:
        self.stats[why] += 1
        self.last = {
            "mode": mode if why != "no_fix" else 1,
            "status": status,
            "satellites": sats,
            "device": self.device,
            "at": time.monotonic(),
        }
        return None


def nmea_fixes(lines: Iterable[str], device: str = "") -> Iterator[GnssFix]:
    """The fixes of a sequence of NMEA lines (a log: no host clock, each fix's date from
    its RMC or a ZDA; ``arrival`` NaN)."""
    ep = NmeaEpochs(device, host_utc=None)
    for line in lines:
        yield from ep.feed(line, NAN)
    yield from ep.flush()


def read_nmea_log(path) -> tuple[list[GnssFix], dict]:
    """The fixes of an NMEA log file and the reader's counters (checksum errors, ...)."""
    ep = NmeaEpochs(str(path), host_utc=None)
    out: list[GnssFix] = []
    with open(path, encoding="ascii", errors="replace") as f:
        for line in f:
            out += ep.feed(line, NAN)
    out += ep.flush()
    return out, ep.stats


class NmeaSerialReader(GnssThread):
    """A receiver on a serial port (pyserial), its sentences through :class:`NmeaEpochs`,
    reopened with backoff when it goes away."""

    name = "gnss-nmea"

    def __init__(self, port: str, baud: int = 9600, backoff: tuple[float, float] = (0.5, 8.0)):
        super().__init__(backoff)
        self.port, self.baud = port, int(baud)
        self.epochs = NmeaEpochs(port)

    @property
    def stats(self) -> dict:
        return {**self.epochs.stats, "reconnects": self.reconnects}

    @property
    def last(self) -> dict:
        return self.epochs.last

    @property
    def where(self) -> str:
        return f"NMEA on {self.port}"

    def _run(self) -> None:
        import serial

        self.state = "connecting"
        try:
            ser = serial.Serial(self.port, self.baud, timeout=0.1)
        except serial.SerialException as e:
            raise OSError(getattr(e, "errno", None) or 0, str(e)) from None
        with ser:
            self.state = "connected"
            self.last_error = ""
            buf = b""
            while not self._stop.is_set():
                try:
                    data = ser.read(4096)
                except serial.SerialException as e:
                    raise OSError(0, str(e)) from None
                now = time.monotonic()
                if data:
                    buf += data
                    *lines, buf = buf.split(b"\n")
                    if len(buf) > 4096:  # no sentence is that long
                        buf = b""
                        self.epochs.stats["bad"] += 1
                    for line in lines:
                        self._put(self.epochs.feed(line.decode("ascii", "replace"), now))
                self._put(self.epochs.poll(now))

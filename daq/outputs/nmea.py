"""NMEA 0183 out of insd: the sentences gpsd and GPS-aware apps read, and the ``[nmea]``
section of the daemon that serves them (``daq.daemon.nmeaserver``).

insd is an inertial position source, so it says so in the sentences' own terms:

=====  ==========================================================================
GGA    fix quality 6 ("estimated / dead reckoning") while the position is valid and
       inertial, 0 and empty position fields when not; while GNSS fixes aid it (the
       latest taken within ``[gnss] lost_after`` s), the receiver's quality: 1 GPS,
       2 DGPS, 4 RTK fixed, 5 RTK float (``quality_of``); no satellites (``00``), HDOP
       empty. Altitude:
       the WGS84 **ellipsoidal** height with geoid separation ``0.0``: insd carries no
       geoid model, so the "above mean sea level" field holds the ellipsoidal height and
       a reader that adds the separation gets the ellipsoidal height back exactly
       (gpsd's ``altHAE``).
RMC    status ``A`` and FAA mode ``E`` (estimated) while valid, ``V`` and ``N`` when
       not (aided: the receiver's, ``A``, ``D``, ``R``, ``F``); magnetic variation from
       the declination when it is given.
VTG    course over ground (true, and magnetic when the declination is given), speed in
       knots and km/h, mode ``E`` / ``N`` (aided: as RMC's).
GST    1-sigma errors, m: ``sigma_h`` (the root of the two horizontal variances) split
       evenly onto latitude and longitude (``sigma_h / sqrt 2`` each; the filter's
       horizontal error is taken as circular), the same for the ellipse's axes
       (orientation 0), ``sigma_v`` for altitude; the pseudorange RMS field is empty.
ZDA    date and time, local zone 00:00.
=====  ==========================================================================

Time is the sample's UTC (hhmmss.ss); latitude and longitude carry six decimals of
minutes (2 mm); every line stays within NMEA's 82 characters. Checksums are the XOR of
the bytes between ``$`` and ``*``. The encoder is a few lines of ours; the tests parse
every sentence with pynmea2 (checksum checked) and with gpsd itself.

:class:`RateGate` picks which samples to send at 1..10 Hz.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

KNOTS_PER_MPS = 3600.0 / 1852.0
SENTENCES = ("GGA", "RMC", "VTG", "GST", "ZDA")
DEFAULT_ENDPOINT = "tcp://127.0.0.1:10110"


@dataclass(frozen=True)
class Fix:
    """One position for NMEA.

    ``utc``: Unix time, s (NaN: time fields left empty, no ZDA); ``lat``, ``lon``: WGS84,
    deg; ``h``: ellipsoidal height, m; ``speed``: over ground, m/s; ``course``: over
    ground, deg clockwise from true north (NaN: empty); ``sigma_h``: 1-sigma horizontal
    (root of the north and east variances), m; ``sigma_v``: 1-sigma vertical, m (NaN:
    empty); ``valid``: the navigator stands by this position; ``quality``: GGA's fix
    quality while valid, 6 (estimated: inertial) or, aided by GNSS, the receiver's
    (``quality_of``).
    """

    utc: float
    lat: float
    lon: float
    h: float
    speed: float = math.nan
    course: float = math.nan
    sigma_h: float = math.nan
    sigma_v: float = math.nan
    valid: bool = True
    quality: int = 6


#: GGA quality of a receiver's fix by its gpsd status (1 gps, 2 dgps, 3 RTK fixed, 4 RTK
#: float), and the FAA mode of RMC and VTG by GGA quality
GGA_QUALITY = {1: 1, 2: 2, 3: 4, 4: 5}
FAA_MODE = {1: "A", 2: "D", 4: "R", 5: "F", 6: "E"}


def quality_of(status: int) -> int:
    """GGA's quality of a position aided by a fix of gpsd ``status`` (6 if unknown)."""
    return GGA_QUALITY.get(int(status), 6)


def checksum(body: str) -> str:
    """The NMEA checksum of a sentence's body (between ``$`` and ``*``): two hex digits."""
    c = 0
    for b in body.encode("ascii"):
        c ^= b
    return f"{c:02X}"


def _sentence(talker: str, kind: str, fields: Sequence[str]) -> str:
    body = ",".join([talker + kind, *fields])
    return f"${body}*{checksum(body)}"


def _finite(x) -> bool:
    return x is not None and math.isfinite(x)


def _num(x, digits: int) -> str:
    return f"{x:.{digits}f}" if _finite(x) else ""


def _centiseconds(utc: float) -> datetime | None:
    """UTC rounded to the 1/100 s the sentences carry (so 59.999 s is the next minute)."""
    if not _finite(utc):
        return None
    cs = round(utc * 100.0)
    return datetime.fromtimestamp(cs // 100, UTC).replace(microsecond=(cs % 100) * 10_000)


def _hhmmss(t: datetime | None) -> str:
    return "" if t is None else f"{t:%H%M%S}.{t.microsecond // 10_000:02d}"


def _angle(value: float, deg_digits: int, hemis: str) -> tuple[str, str]:
    """deg -> (``[d]ddmm.mmmmmm``, hemisphere letter); minutes rounded with carry."""
    micro_min = round(abs(value) * 60.0 * 1_000_000)
    deg, rem = divmod(micro_min, 60_000_000)
    mins, frac = divmod(rem, 1_000_000)
    return f"{deg:0{deg_digits}d}{mins:02d}.{frac:06d}", hemis[0 if value >= 0 else 1]


def _position(fix: Fix) -> list[str]:
    if not (fix.valid and _finite(fix.lat) and _finite(fix.lon)):
        return ["", "", "", ""]
    lat, ns = _angle(fix.lat, 2, "NS")
    lon, ew = _angle(fix.lon, 3, "EW")
    return [lat, ns, lon, ew]


def _valid(fix: Fix) -> bool:
    return bool(fix.valid) and _finite(fix.lat) and _finite(fix.lon)


def _mode(fix: Fix) -> str:
    return FAA_MODE.get(fix.quality, "E")


def gga(fix: Fix, talker: str = "GN") -> str:
    """GGA: time, position, quality (6 estimated, the receiver's while aided) or 0,
    ellipsoidal height as altitude
    with geoid separation 0 (see the module's notes)."""
    t = _centiseconds(fix.utc)
    ok = _valid(fix)
    alt = [_num(fix.h, 3), "M", "0.0", "M"] if ok and _finite(fix.h) else ["", "M", "", "M"]
    fields = [_hhmmss(t), *_position(fix), str(fix.quality) if ok else "0", "00", "", *alt, "", ""]
    return _sentence(talker, "GGA", fields)


def rmc(fix: Fix, talker: str = "GN", declination: float | None = None) -> str:
    """RMC: time, status A/V, position, speed (knots), course (deg true), date, magnetic
    variation (the declination, E/W, when given), FAA mode E/N."""
    t = _centiseconds(fix.utc)
    ok = _valid(fix)
    var = ["", ""]
    if declination is not None and _finite(declination):
        var = [f"{abs(declination):.1f}", "E" if declination >= 0 else "W"]
    fields = [
        _hhmmss(t),
        "A" if ok else "V",
        *_position(fix),
        _num(fix.speed * KNOTS_PER_MPS, 3) if ok else "",
        _num(fix.course % 360.0, 2) if ok else "",
        "" if t is None else f"{t:%d%m%y}",
        *var,
        _mode(fix) if ok else "N",
    ]
    return _sentence(talker, "RMC", fields)


def vtg(fix: Fix, talker: str = "GN", declination: float | None = None) -> str:
    """VTG: course over ground (deg true; magnetic = true - declination when the
    declination is given), speed in knots and km/h, FAA mode E/N."""
    ok = _valid(fix)
    course = fix.course % 360.0 if ok and _finite(fix.course) else math.nan
    mag = math.nan
    if _finite(course) and declination is not None and _finite(declination):
        mag = (course - declination) % 360.0
    speed = fix.speed if ok else math.nan
    fields = [
        _num(course, 2),
        "T",
        _num(mag, 2),
        "M",
        _num(speed * KNOTS_PER_MPS, 3),
        "N",
        _num(speed * 3.6, 3),
        "K",
        _mode(fix) if ok else "N",
    ]
    return _sentence(talker, "VTG", fields)


def gst(fix: Fix, talker: str = "GN") -> str:
    """GST: 1-sigma errors, m: ``sigma_h / sqrt 2`` on each of the ellipse's axes
    (orientation 0) and on latitude and longitude, ``sigma_v`` on altitude."""
    t = _centiseconds(fix.utc)
    ok = _valid(fix)
    axis = fix.sigma_h / math.sqrt(2.0) if ok else math.nan
    v = fix.sigma_v if ok else math.nan
    fields = [
        _hhmmss(t),
        "",
        _num(axis, 3),
        _num(axis, 3),
        "0.0" if _finite(axis) else "",
        _num(axis, 3),
        _num(axis, 3),
        _num(v, 3),
    ]
    return _sentence(talker, "GST", fields)


def zda(fix: Fix, talker: str = "GN") -> str | None:
    """ZDA: UTC date and time, local zone 00:00; None when the fix has no UTC."""
    t = _centiseconds(fix.utc)
    if t is None:
        return None
    fields = [_hhmmss(t), f"{t.day:02d}", f"{t.month:02d}", f"{t.year:04d}", "00", "00"]
    return _sentence(talker, "ZDA", fields)


def sentences(
    fix: Fix,
    talker: str = "GN",
    kinds: Sequence[str] = SENTENCES,
    declination: float | None = None,
) -> list[str]:
    """The sentences of one fix, in ``kinds``' order, without line endings."""
    out = []
    for kind in kinds:
        if kind == "GGA":
            s = gga(fix, talker)
        elif kind == "RMC":
            s = rmc(fix, talker, declination)
        elif kind == "VTG":
            s = vtg(fix, talker, declination)
        elif kind == "GST":
            s = gst(fix, talker)
        elif kind == "ZDA":
            s = zda(fix, talker)
        else:
            raise ValueError(f"sentences: unknown NMEA sentence {kind!r} (one of {SENTENCES})")
        if s is not None:
            out.append(s)
    return out


def speed_course(v_enu) -> tuple[np.ndarray, np.ndarray]:
    """True-north ENU velocities (m/s, (n,3) or (n,2): east, north[, up]) -> speed over
    ground (m/s) and course over ground (deg clockwise from true north, [0, 360)), each
    (n,). Turn fixed-frame velocities into ENU with ``daq.outputs.geodesy.local_to_enu``."""
    v = np.atleast_2d(np.asarray(v_enu, float))
    speed = np.hypot(v[:, 0], v[:, 1])
    course = np.degrees(np.arctan2(v[:, 0], v[:, 1])) % 360.0
    return speed, course


_NO_PICKS = np.empty(0, dtype=np.intp)
_NO_PICKS.flags.writeable = False


class RateGate:
    """Which samples to emit at ``rate_hz``: the first sample at or after each tick
    ``k / rate_hz`` of the time axis given (s; UTC keeps the sentences' times round),
    across batches. Samples whose time is NaN are never picked."""

    def __init__(self, rate_hz: float):
        if not (rate_hz > 0 and math.isfinite(rate_hz)):
            raise ValueError(f"rate_hz: must be a positive number of Hz, not {rate_hz!r}")
        self.rate_hz = float(rate_hz)
        self._last_tick: float = -math.inf

    def pick(self, t) -> np.ndarray:
        """Indices into ``t`` (s, (n,), non-decreasing) of the samples to emit."""
        t = np.asarray(t, float)
        # the loop's usual batch has no new tick (5 Hz against 25 batches a second): its
        # last sample tells (floor(k) <= last  <=>  k < last + 1, the same k as below)
        if t.size == 0 or float(t[-1]) * self.rate_hz + 1e-6 < self._last_tick + 1.0:
            return _NO_PICKS
        # a microsecond's slack so that a sample exactly on a tick is not lost to rounding
        tick = np.floor(t * self.rate_hz + 1e-6)
        out = []
        last = self._last_tick
        finite = np.flatnonzero(np.isfinite(tick))
        if finite.size:
            k = tick[finite]
            # the highest tick emitted before each sample, this batch's and earlier ones'
            prev = np.maximum.accumulate(np.concatenate([[last], k]))[:-1]
            new = k > prev
            out = finite[new]
            self._last_tick = max(last, float(k.max()))
        return np.asarray(out, dtype=np.intp)


def parse_endpoint(endpoint: str, field: str = "nmea.endpoint") -> tuple[str, int]:
    """``tcp://HOST:PORT`` (``tcp://[::1]:10110`` for IPv6; port 0: any free port) ->
    (host, port); ValueError naming ``field`` otherwise."""
    m = re.fullmatch(r"tcp://(\[[^\]]+\]|[^:/\[\]]+):(\d{1,5})", endpoint.strip())
    if not m:
        raise ValueError(f"{field}: {endpoint!r} is not tcp://HOST:PORT")
    host, port = m.group(1).strip("[]"), int(m.group(2))
    if port > 65535:
        raise ValueError(f"{field}: port {port} is not 0..65535")
    return host, port


class NmeaConfig(BaseModel):
    """The ``[nmea]`` section: where and how insd serves NMEA 0183."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    enabled: bool | None = Field(
        None,
        description="serve NMEA 0183: true, false, or unset: on once the start point "
        "has a longitude",
    )
    endpoint: str = Field(DEFAULT_ENDPOINT, description="TCP listen address, tcp://HOST:PORT")
    allow_remote: bool = Field(
        False,
        description="serve an endpoint beyond loopback: NMEA has no authentication "
        "and no encryption, anyone who reaches the port reads the positions",
    )
    rate_hz: float = Field(5.0, ge=1.0, le=10.0, description="fixes per second, 1..10")
    talker: Literal["GN", "IN"] = Field("GN", description="talker id of every sentence")
    sentences: list[Literal["GGA", "RMC", "VTG", "GST", "ZDA"]] = Field(
        list(SENTENCES), min_length=1, description="sentences per fix, in this order"
    )
    pty: str | None = Field(
        None, description="also write to a pseudo-terminal behind this symlink (serial apps)"
    )
    max_clients: int = Field(16, ge=1, le=1024, description="TCP clients served at once")

    @field_validator("endpoint")
    @classmethod
    def _endpoint(cls, v):
        parse_endpoint(v, field="endpoint")  # field prefix added by pydantic's loc
        return v

    @field_validator("sentences")
    @classmethod
    def _distinct(cls, v):
        if len(set(v)) != len(v):
            raise ValueError("each sentence at most once")
        return v

    @field_validator("pty")
    @classmethod
    def _pty_dir(cls, v):
        if v is not None and not os.path.isdir(os.path.dirname(os.path.abspath(v))):
            raise ValueError(f"the directory of {v!r} does not exist")
        return v

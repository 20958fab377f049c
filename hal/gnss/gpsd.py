"""A gpsd client of our own: gpsd's JSON protocol over its socket.

Why not a library: the protocol is a line of JSON per report after one ``?WATCH``
command, and what insd needs is small: TPV (mode, status, time, lat, lon, altHAE,
velN/E/D or speed/track/climb, eph, epv, epx, epy), GST (the receiver's 1-sigma
errors) and SKY (satellites used), from one device, with reconnection. gpsd's own
Python client (Debian's python3-gps, the ``gps`` module) is not on PyPI and blocks in
its reads; gpsd-py3 polls with ``?POLL`` and drops GST. Some seventy lines of socket
code that never block the daemon, tested against the real gpsd
(tests/test_gnss_gpsd.py), cost less than either.

What gpsd 3.22 does that shapes this (found with gpsfake, see the tests):

- a TPV comes when the receiver's cycle ends (RMC); the GST of the same epoch may come
  after it, so a TPV is held until its GST arrives, the next TPV comes or
  :data:`GST_WAIT` passes, while this device sends GST (and for its first epochs, until
  that is known);
- the first TPV of a device may lack ``time``: it is no fix;
- ``eph``/``epv`` come from DOPs times a user range error at 95 % (15 m for HDOP 0.8
  on an RTK fix): taken as the sigma only without GST, at face value (pessimistic);
- GGA quality 6 (dead reckoning, as insd's own NMEA says) is TPV status 5.
"""

from __future__ import annotations

import json
import logging
import math
import queue
import select
import socket
import threading
import time
from collections.abc import Callable
from datetime import datetime

from hal.gnss.fix import NAN, NOT_A_FIX, GnssFix, is_real

log = logging.getLogger("insd")
#: s a TPV waits for its epoch's GST (once the device has sent one)
GST_WAIT = 0.5
#: a device's first epochs wait for a GST before it is known whether it sends any
LEARN_EPOCHS = 3
WATCH = '?WATCH={"enable":true,"json":true}\n'


def parse_time(text) -> float:
    """gpsd's ISO 8601 UTC (``2024-06-01T12:00:00.000Z``) -> Unix s; NaN if none."""
    if not isinstance(text, str) or not text:
        return NAN
    try:
        return datetime.fromisoformat(text.replace("Z", "+00:00")).timestamp()
    except ValueError:
        return NAN


def _num(d: dict, key: str) -> float:
    v = d.get(key)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        return NAN
    return float(v)


def tpv_fix(tpv: dict, gst: dict | None = None, satellites: int = -1) -> GnssFix | None:
    """The fix of one TPV report (with its epoch's GST, if any), or None when it is no
    measured position (mode 1, dead reckoning, no time, no coordinates)."""
    mode, status = tpv.get("mode"), tpv.get("status")
    utc = parse_time(tpv.get("time"))
    lat, lon = _num(tpv, "lat"), _num(tpv, "lon")
    if not (
        is_real(mode, status) and math.isfinite(utc) and math.isfinite(lat) and math.isfinite(lon)
    ):
        return None
    h = NAN
    if mode == 3:
        h = _num(tpv, "altHAE")
        if not math.isfinite(h):  # gpsd before 3.20: alt (MSL) and the geoid separation
            h = _num(tpv, "alt") + (_num(tpv, "geoidSep") if "geoidSep" in tpv else 0.0)
    vn, ve, vd = _num(tpv, "velN"), _num(tpv, "velE"), _num(tpv, "velD")
    if not (math.isfinite(vn) and math.isfinite(ve)):
        speed, track = _num(tpv, "speed"), _num(tpv, "track")
        if math.isfinite(speed) and math.isfinite(track):
            vn = speed * math.cos(math.radians(track))
            ve = speed * math.sin(math.radians(track))
        vd = -_num(tpv, "climb")
    sigma_from = ""
    sh = sv = NAN
    if gst is not None:
        slat, slon = _num(gst, "lat"), _num(gst, "lon")
        if math.isfinite(slat) and math.isfinite(slon):
            sh, sv, sigma_from = math.hypot(slat, slon), _num(gst, "alt"), "gst"
    if not math.isfinite(sh):
        epx, epy = _num(tpv, "epx"), _num(tpv, "epy")
        sh = math.hypot(epx, epy) if math.isfinite(epx) and math.isfinite(epy) else _num(tpv, "eph")
        sv = _num(tpv, "epv")
        sigma_from = "eph" if math.isfinite(sh) else ""
    return GnssFix(
        utc=utc,
        lat=lat,
        lon=lon,
        h=h,
        sigma_h=sh,
        sigma_v=sv if mode == 3 else NAN,
        vn=vn,
        ve=ve,
        vd=vd,
        sigma_vel=_num(tpv, "eps"),
        mode=int(mode),
        status=int(status) if isinstance(status, int) else 1,
        satellites=satellites,
        device=str(tpv.get("device", "")),
        sigma_from=sigma_from,
    )


class GpsdReports:
    """gpsd's reports in, fixes out (no I/O: the client feeds it).

    ``feed(report, now)`` takes one decoded JSON object (``now``: host CLOCK_MONOTONIC,
    s) and returns the fixes it completes; ``poll(now)`` the ones whose wait for a GST
    is over. ``device``: only that receiver's reports (None: any); ``ignore(device)``:
    True for insd's own NMEA device, whose reports are never fixes. Counters in
    ``stats``; ``last`` is the latest TPV's quality (mode, status, satellites, device,
    at), fix or not, for the status."""

    def __init__(
        self,
        device: str | None = None,
        ignore: Callable[[str], bool] | None = None,
        gst_wait: float = GST_WAIT,
    ):
        self.device = device
        self.ignore = ignore or (lambda d: False)
        self.gst_wait = gst_wait
        self._pending: dict[str, tuple[dict, float]] = {}  # device -> (TPV, arrival)
        self._gst: dict[str, dict] = {}  # device -> latest GST
        self._gst_seen: set[str] = set()
        self._tpvs: dict[str, int] = {}  # device -> TPVs with a time seen
        self._sats: dict[str, int] = {}
        self._done: dict[str, str] = {}  # device -> time of the last fix given
        self.devices: list[str] = []  # gpsd's devices (DEVICES), as last reported
        self.own_seen: set[str] = set()  # insd's own devices that gpsd reads
        self.last: dict = {}
        self.stats = {
            "reports": 0,
            "tpv": 0,
            "fixes": 0,
            "no_fix": 0,
            "dead_reckoning": 0,
            "own": 0,
            "other_device": 0,
            "bad": 0,
        }

    def _wanted(self, dev: str) -> bool:
        if self.ignore(dev):
            self.stats["own"] += 1
            self.own_seen.add(dev)
            return False
        if self.device is not None and dev != self.device:
            self.stats["other_device"] += 1
            return False
        return True

    def feed(self, r: dict, now: float) -> list[GnssFix]:
        self.stats["reports"] += 1
        cls = r.get("class")
        dev = str(r.get("device", ""))
        out: list[GnssFix] = []
        if cls == "DEVICES":
            self.devices = [
                str(d.get("path", "")) for d in r.get("devices", []) if isinstance(d, dict)
            ]
            for d in self.devices:
                if self.ignore(d):
                    self.own_seen.add(d)
        elif cls == "TPV":
            self.stats["tpv"] += 1
            if not self._wanted(dev):
                return out
            self.last = {
                "mode": r.get("mode", 0),
                "status": r.get("status"),
                "satellites": self._sats.get(dev, -1),
                "device": dev,
                "at": now,
            }
            if r.get("mode") not in (2, 3):
                self.stats["no_fix"] += 1
                return out
            if r.get("status") in NOT_A_FIX:  # dead reckoning: insd's own sentences too
                self.stats["dead_reckoning"] += 1
                return out
            if not isinstance(r.get("time"), str):
                return out
            held = self._pending.pop(dev, None)
            if held is not None and held[0].get("time") != r.get("time"):
                out += self._release(dev, *held)  # the next epoch: its GST is not coming
            self._tpvs[dev] = n = self._tpvs.get(dev, 0) + 1
            # wait for this epoch's GST where the device sends one, or may (its first
            # epochs: a receiver without GST costs those a wait, once)
            may = dev in self._gst_seen or n <= LEARN_EPOCHS
            if may and self._gst.get(dev, {}).get("time") != r.get("time"):
                self._pending[dev] = (r, now)
            else:
                out += self._release(dev, r, now)
        elif cls == "GST":
            if not self._wanted(dev):
                return out
            self._gst_seen.add(dev)
            self._gst[dev] = r
            held = self._pending.get(dev)
            if held is not None and held[0].get("time") == r.get("time"):
                del self._pending[dev]
                out += self._release(dev, held[0], now)
        elif cls == "SKY":
            if not self._wanted(dev):
                return out
            n = r.get("uSat")
            if not isinstance(n, int):
                sats = r.get("satellites")
                n = (
                    sum(1 for s in sats if isinstance(s, dict) and s.get("used"))
                    if isinstance(sats, list)
                    else None
                )
            if isinstance(n, int):
                self._sats[dev] = n
        return out

    def poll(self, now: float) -> list[GnssFix]:
        out = []
        for dev, (tpv, at) in list(self._pending.items()):
            if now - at >= self.gst_wait:
                del self._pending[dev]
                out += self._release(dev, tpv, now)
        return out

    def _release(self, dev: str, tpv: dict, now: float) -> list[GnssFix]:
        if self._done.get(dev) == tpv.get("time"):
            return []  # the epoch's fix was given (gpsd may report a cycle twice)
        gst = self._gst.get(dev)
        if gst is not None and gst.get("time") != tpv.get("time"):
            gst = None  # another epoch's sigmas
        fix = tpv_fix(tpv, gst, self._sats.get(dev, -1))
        if fix is None:
            self.stats["no_fix"] += 1
            return []
        self._done[dev] = str(tpv.get("time"))
        self.stats["fixes"] += 1
        return [fix.with_(arrival=now)]


class GnssThread:
    """What the daemon's loop sees of a GNSS source running in a thread of its own (as
    the acquisition runs): ``start()``, ``take()`` the fixes since the last call (never
    blocks), ``stop()``; ``state`` (connecting, connected, lost), ``last_error``,
    ``stats``, ``last`` (the latest report's quality). Subclasses implement ``_run``."""

    name = "gnss"

    def __init__(self, backoff: tuple[float, float] = (0.5, 8.0)):
        self.backoff = backoff
        self._q: queue.SimpleQueue = queue.SimpleQueue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.state = "connecting"
        self.last_error = ""
        self.reconnects = 0

    def start(self) -> GnssThread:
        self._thread = threading.Thread(target=self._loop, name=self.name, daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout: float = 1.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)

    def take(self) -> list[GnssFix]:
        out = []
        while True:
            try:
                out.append(self._q.get_nowait())
            except queue.Empty:
                return out

    def _put(self, fixes) -> None:
        for f in fixes:
            self._q.put(f)

    def _loop(self) -> None:
        wait = self.backoff[0]
        while not self._stop.is_set():
            try:
                self._run()  # returns when the connection ends
                wait = self.backoff[0]
            except OSError as e:
                why = f"{self.where}: {e.strerror or e}"
                if why != self.last_error:
                    log.warning("gnss: %s", why)
                self.last_error = why
            if self._stop.is_set():
                break
            self.state = "lost"
            self.reconnects += 1
            self._stop.wait(wait)
            wait = min(2 * wait, self.backoff[1])

    @property
    def where(self) -> str:
        return self.name

    def _run(self) -> None:  # pragma: no cover - subclasses'
        raise NotImplementedError


class GpsdClient(GnssThread):
    """gpsd's JSON socket at ``host:port``: ``?WATCH``, reports to :class:`GpsdReports`,
    reconnect with backoff. ``device``: gpsd is asked for that receiver only, and
    others' reports are dropped anyway."""

    name = "gpsd"

    def __init__(
        self,
        host: str,
        port: int,
        device: str | None = None,
        ignore: Callable[[str], bool] | None = None,
        backoff: tuple[float, float] = (0.5, 8.0),
    ):
        super().__init__(backoff)
        self.host, self.port, self.device = host, int(port), device
        self.reports = GpsdReports(device, ignore)

    @property
    def stats(self) -> dict:
        return {**self.reports.stats, "reconnects": self.reconnects}

    @property
    def last(self) -> dict:
        return self.reports.last

    @property
    def where(self) -> str:
        return f"gpsd at {self.host}:{self.port}"

    def _watch(self) -> bytes:
        if self.device is None:
            return WATCH.encode()
        watch = {"enable": True, "json": True, "device": self.device}
        return f"?WATCH={json.dumps(watch, separators=(',', ':'))}\n".encode()

    def _run(self) -> None:
        self.state = "connecting"
        with socket.create_connection((self.host, self.port), timeout=2.0) as s:
            s.sendall(self._watch())
            s.setblocking(False)
            self.state = "connected"
            if self.last_error:
                log.info("gnss: gpsd at %s:%d again", self.host, self.port)
            self.last_error = ""
            buf = b""
            while not self._stop.is_set():
                r, _, _ = select.select([s], [], [], 0.1)
                now = time.monotonic()
                if r:
                    data = s.recv(65536)
                    if not data:
                        raise ConnectionResetError(0, "closed the connection")
                    buf += data
                    *lines, buf = buf.split(b"\n")
                    if len(buf) > 1 << 20:  # no report is that long
                        buf = b""
                        self.reports.stats["bad"] += 1
                    for line in lines:
                        self._line(line, now)
                self._put(self.reports.poll(now))

    def _line(self, line: bytes, now: float) -> None:
        line = line.strip()
        if not line:
            return
        try:
            r = json.loads(line)
        except ValueError:
            self.reports.stats["bad"] += 1
            return
        if isinstance(r, dict):
            self._put(self.reports.feed(r, now))
        else:
            self.reports.stats["bad"] += 1

"""GNSS fixes from a file, for ``insd replay IMU.csv --gnss FIXES``: a CSV, an NMEA log or
a GPX track, each read into the same records (``hal.gnss.fix.GnssFix``) and handed to the
navigator at their time through the same bridge as the daemon's (``daq.daemon.gnss``).

- CSV (``.csv``): a header with ``t`` (s, on the IMU file's timebase) or ``utc`` (Unix s
  or ISO 8601), ``lat``, ``lon`` (deg WGS84), ``h`` (m, ellipsoidal; empty: a 2-D fix);
  optional ``sigma_h``, ``sigma_v`` (m, 1-sigma), ``vn``, ``ve``, ``vd`` (m/s),
  ``quality`` (gps, dgps, rtk-float, rtk-fixed, or gpsd's status number),
  ``satellites``; other columns (the simulator's truth) are ignored.
- NMEA (``.nmea``, ``.nma``, ``.log``, ``.txt``, or any file whose first sentence
  starts with ``$``): GGA, RMC, GST, VTG by epoch (``hal.gnss.nmea``).
- GPX (``.gpx``, gpxpy): track points (else route points), their time, latitude,
  longitude and elevation (taken as the ellipsoidal height: GPX does not say which;
  most receivers write height above the geoid, so set the height right or expect a
  vertical offset), fix type, satellites and HDOP.

A fix given by UTC only is placed on the IMU file's timebase by ``utc0``, the UTC of
its t = 0 (``--gnss-utc0``); one given ``t`` keeps it. A fix without sigmas is taken at
the sigma floor, or HDOP times a rough range error where there is an HDOP.
"""

from __future__ import annotations

import csv
import math
from datetime import UTC, datetime
from functools import partial
from pathlib import Path

from hal.gnss.config import GnssConfig
from hal.gnss.fix import NAN, QUALITIES, STATUS, GnssFix, is_real

NMEA_SUFFIXES = (".nmea", ".nma", ".log", ".txt")


class GnssFileError(ValueError):
    """A file of fixes that cannot be read; the message names the file and line."""


def parse_utc(text) -> float:
    """Unix s, or ISO 8601 (``2024-06-01T01:00:00Z``; no zone: UTC) -> Unix s."""
    if isinstance(text, int | float):
        return float(text)
    s = str(text).strip()
    try:
        return float(s)
    except ValueError:
        pass
    d = datetime.fromisoformat(s.replace("Z", "+00:00"))
    if d.tzinfo is None:
        d = d.replace(tzinfo=UTC)
    return d.timestamp()


def _status(q: str) -> int:
    q = q.strip().lower()
    if not q:
        return 1
    if q.isdigit():
        return int(q)
    if q in QUALITIES:
        return QUALITIES[q][1]
    by_name = {v: k for k, v in STATUS.items()}
    if q in by_name:
        return by_name[q]
    raise ValueError(f"quality {q!r}: one of {', '.join(QUALITIES)} or a gpsd status number")


def read_fixes_csv(path) -> list[GnssFix]:
    out = []
    with open(path, newline="") as f:
        rows = csv.reader(f)
        try:
            head = [h.strip() for h in next(rows)]
        except StopIteration:
            raise GnssFileError(f"{path}: empty") from None
        col = {h: i for i, h in enumerate(head)}
        missing = [c for c in ("lat", "lon") if c not in col]
        if missing or not ({"t", "utc"} & col.keys()):
            need = missing + ([] if {"t", "utc"} & col.keys() else ["t or utc"])
            raise GnssFileError(
                f"{path}: line 1: the header lacks {', '.join(need)} (has {', '.join(head)})"
            )

        def num(row, name):
            i = col.get(name)
            if i is None or i >= len(row) or not row[i].strip():
                return NAN
            return float(row[i])

        for line, row in enumerate(rows, start=2):
            if not row or not any(c.strip() for c in row):
                continue
            try:
                t = num(row, "t")
                utc = (
                    parse_utc(row[col["utc"]]) if "utc" in col and row[col["utc"]].strip() else NAN
                )
                lat, lon, h = num(row, "lat"), num(row, "lon"), num(row, "h")
                status = _status(row[col["quality"]]) if "quality" in col else 1
                sats = num(row, "satellites")
                if not (math.isfinite(lat) and math.isfinite(lon)):
                    raise ValueError("lat and lon need numbers")
                if not (math.isfinite(t) or math.isfinite(utc)):
                    raise ValueError("needs t or utc")
            except (ValueError, IndexError) as e:
                raise GnssFileError(f"{path}: line {line}: {e}") from None
            out.append(
                GnssFix(
                    utc=utc,
                    lat=lat,
                    lon=lon,
                    h=h,
                    sigma_h=num(row, "sigma_h"),
                    sigma_v=num(row, "sigma_v"),
                    vn=num(row, "vn"),
                    ve=num(row, "ve"),
                    vd=num(row, "vd"),
                    mode=3 if math.isfinite(h) else 2,
                    status=status,
                    satellites=int(sats) if math.isfinite(sats) else -1,
                    device=str(path),
                    sigma_from="file" if "sigma_h" in col else "",
                    t=t,
                )
            )
    return out


def read_fixes_gpx(path) -> list[GnssFix]:
    from daq.extras import need

    gpxpy = need("gpxpy", f"--gnss {path}")
    from hal.gnss.nmea import UERE

    try:
        with open(path) as f:
            g = gpxpy.parse(f)
    except Exception as e:  # gpxpy raises its own GPXException and XML errors
        raise GnssFileError(f"{path}: not a GPX file: {e}") from None
    pts = [p for trk in g.tracks for seg in trk.segments for p in seg.points]
    pts = pts or [p for r in g.routes for p in r.points]
    fix_status = {"2d": (2, 1), "3d": (3, 1), "dgps": (3, 2), "pps": (3, 9)}
    out = []
    for k, p in enumerate(pts):
        if p.time is None:
            raise GnssFileError(f"{path}: point {k}: no time (a fix needs its UTC)")
        t = p.time if p.time.tzinfo else p.time.replace(tzinfo=UTC)
        mode, status = fix_status.get(p.type_of_gpx_fix or "", (3, 1))
        if (p.type_of_gpx_fix or "") == "none":
            continue
        h = float(p.elevation) if p.elevation is not None else NAN
        hdop = p.horizontal_dilution
        sh = hdop * UERE.get(status, 3.0) if hdop is not None else NAN
        out.append(
            GnssFix(
                utc=t.timestamp(),
                lat=float(p.latitude),
                lon=float(p.longitude),
                h=h,
                sigma_h=sh,
                mode=mode if math.isfinite(h) else 2,
                status=status,
                device=str(path),
                satellites=int(p.satellites) if p.satellites is not None else -1,
                sigma_from="hdop" if math.isfinite(sh) else "",
            )
        )
    return out


def _is_nmea(path: Path) -> bool:
    if path.suffix.lower() in NMEA_SUFFIXES:
        return True
    try:
        with open(path, errors="replace") as f:
            for line in f:
                line = line.strip()
                if line and not line.startswith("#"):
                    return line.startswith("$")
    except OSError:
        return False
    return False


def read_fixes(path, utc0: float | None = None) -> tuple[list[GnssFix], list[str]]:
    """The real fixes of a file (CSV, NMEA log or GPX, by suffix or content) with their
    board time ``t``: their own, or ``utc - utc0``; and notes on what was left out.
    GnssFileError naming the file when it cannot be read, or when fixes given by UTC
    only come without ``utc0``."""
    p = Path(path)
    notes: list[str] = []
    try:
        if p.suffix.lower() == ".gpx":
            fixes = read_fixes_gpx(p)
        elif _is_nmea(p):
            from hal.gnss.nmea import read_nmea_log

            fixes, stats = read_nmea_log(p)
            if stats["checksum"]:
                notes.append(f"{p}: {stats['checksum']} sentences with a bad checksum skipped")
        else:
            fixes = read_fixes_csv(p)
    except OSError as e:
        raise GnssFileError(f"{p}: {e.strerror or e}") from None
    real = [f for f in fixes if is_real(f.mode, f.status)]
    if len(real) < len(fixes):
        notes.append(
            f"{p}: {len(fixes) - len(real)} fixes of no measured position "
            "(dead reckoning, time or simulated status) left out"
        )
    out = []
    for f in real:
        if not math.isfinite(f.t):
            if utc0 is None:
                raise GnssFileError(
                    f"{p}: its fixes have UTC only: give --gnss-utc0 (the UTC "
                    "of the IMU file's t = 0)"
                )
            f = f.with_(t=f.utc - utc0)
        out.append(f)
    if out and not any(math.isfinite(f.sigma_h) for f in out):
        notes.append(f"{p}: no sigmas: each fix taken at the sigma floor (--gnss-sigma-floor)")
    out.sort(key=lambda f: f.t)
    return out, notes


class FileFixes:
    """A file's fixes handed to the navigator of a ``ins.survey.SurveyStream`` at their
    time (its ``aids``), through a ``daq.daemon.gnss.GnssBridge`` made with the
    stream's navigator at the first of them; ``counts`` the bridge's."""

    def __init__(self, fixes: list[GnssFix], cfg: GnssConfig, origin, rate_hz: float = 0.0):
        self.fixes, self.cfg, self.origin, self.rate = fixes, cfg, origin, rate_hz
        self.bridge = None

    def aids(self) -> list:
        return [(f.t, partial(self._give, f)) for f in self.fixes]

    def _give(self, fix: GnssFix, nav) -> None:
        if self.bridge is None:
            from daq.daemon.gnss import GnssBridge

            self.bridge = GnssBridge(self.cfg, nav, self.rate or 1.0, self.origin)
        self.bridge.fix(fix, 0.0, nav.t_last)

    @property
    def counts(self) -> dict:
        if self.bridge is None:
            return {"fixes": 0, "used": 0, "gated": 0, "not_used": 0}
        return dict(self.bridge.counts)

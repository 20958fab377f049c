"""A surveyed trajectory in the formats GIS and GPS software read: GeoJSON, GPX, KML, CSV.

:class:`Track` is the post-processed trajectory (after every segment's correction and
smoothing), in the survey's fixed frame Σ(XYZ) (X magnetic north, Y west, Z up, m, origin
at the start point), with the stops and the known points. :func:`write` writes it:

- ``geojson`` (the ``geojson`` library; RFC 7946: WGS84, ``[lon, lat, h]``, h ellipsoidal
  in m): one LineString of the valid samples with the survey's properties, a Point per
  stop and per known point (at the known position, with the residuals).
- ``gpx`` (``gpxpy``): one track, one track segment per insd segment, each point with its
  UTC time and elevation (the ellipsoidal height); waypoints for stops and known points.
- ``kml`` (``simplekml``): the line and the points in folders; coordinates carry the
  ellipsoidal height, drawn clamped to the ground (KML's heights are above sea level).
- ``csv``: :data:`CSV_COLUMNS`, one row per sample, the one column set of every insd
  trajectory file; without an origin the geodetic and grid cells are empty.

Each geodetic document is the library's, made with a placeholder where the line's points
go; the points are spliced in, in the library's own text, a bulk at a time
(:func:`_write_spliced`): a day's line is never held whole as the library's objects.

Residuals of a known point are estimated minus known, in Σ(XYZ) (north, west, up, m).
The geodetic formats need the origin: :class:`ExportError` otherwise. Every format but
``csv`` is written with a library of an extra (:data:`LIBRARY`): ``daq.extras.MissingExtra``
naming it when it is not installed.
"""

from __future__ import annotations

import csv
import json
import math
import re
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from daq.extras import need
from daq.outputs.geodesy import Origin, geodetic_to_grid, local_to_geodetic
from ins.marks import PHASE_NAMES

FORMATS = ("geojson", "gpx", "kml", "csv", "parquet", "arrow")
SUFFIX = {
    "geojson": ".geojson",
    "gpx": ".gpx",
    "kml": ".kml",
    "csv": ".csv",
    "parquet": ".parquet",
    "arrow": ".arrow",
}
#: the library each format is written with (the extras that install them: daq.extras)
LIBRARY = {
    "geojson": "geojson",
    "gpx": "gpxpy",
    "kml": "simplekml",
    "parquet": "pyarrow",
    "arrow": "pyarrow",
}
_NAMES = {
    "geojson": "GeoJSON",
    "gpx": "GPX",
    "kml": "KML",
    "parquet": "Parquet",
    "arrow": "Arrow IPC",
}

#: The CSV's columns: name, unit and meaning (docs/outputs.md carries the same table).
CSV_COLUMNS = (
    ("t", "s", "board time (the sample counter / rate)"),
    ("utc", "s", "UTC of the sample, Unix seconds (empty when unknown)"),
    ("northing", "m", "X: towards magnetic north from the start point"),
    ("westing", "m", "Y: towards magnetic west from the start point"),
    ("elevation", "m", "Z: up from the start point"),
    ("lat", "deg", "WGS84 latitude (empty without an origin)"),
    ("lon", "deg", "WGS84 longitude (empty without an origin)"),
    ("h", "m", "height above the WGS84 ellipsoid (empty without an origin)"),
    ("sigma_h", "m", "1-sigma horizontal uncertainty (root of both variances)"),
    ("sigma_v", "m", "1-sigma vertical uncertainty"),
    ("segment", "", "segment number (stop to stop)"),
    ("valid", "", "1 when the navigator stands by the position, else 0"),
    ("grid_easting", "grid unit", "easting in the origin's grid (empty without one)"),
    ("grid_northing", "grid unit", "northing in the origin's grid (empty without one)"),
    ("vx", "m/s", "velocity along X (magnetic north), the real-time estimate"),
    ("vy", "m/s", "velocity along Y (west)"),
    ("vz", "m/s", "velocity along Z (up)"),
    ("roll", "deg", "roll of the platform"),
    ("pitch", "deg", "pitch of the platform"),
    ("heading", "deg", "heading clockwise from magnetic north, [0, 360)"),
    ("phase", "", "align | moving | stopped"),
)
_CSV_FORMAT = {
    "t": "%.6f",
    "utc": "%.4f",
    "northing": "%.4f",
    "westing": "%.4f",
    "elevation": "%.4f",
    "lat": "%.9f",
    "lon": "%.9f",
    "h": "%.4f",
    "sigma_h": "%.4f",
    "sigma_v": "%.4f",
    "segment": "%d",
    "valid": "%d",
    "grid_easting": "%.4f",
    "grid_northing": "%.4f",
    "vx": "%.4f",
    "vy": "%.4f",
    "vz": "%.4f",
    "roll": "%.4f",
    "pitch": "%.4f",
    "heading": "%.4f",
    "phase": "%s",
}
#: GeoJSON coordinates: nine decimals of a degree is 0.1 mm (the library's default, six,
#: would be 11 cm)
GEOJSON_PRECISION = 9


class ExportError(ValueError):
    """A track that cannot be written in the format asked for; the message says why."""


@dataclass
class Track:
    """The post-processed trajectory of one survey.

    ``t`` (n,) s board time; ``utc`` (n,) Unix s or NaN; ``xyz`` (n,3) m in Σ(XYZ)
    (X magnetic north, Y west, Z up); ``sigma_h``, ``sigma_v`` (n,) m 1-sigma or NaN;
    ``segment`` (n,) int; ``valid`` (n,) bool; ``vel`` (n,3) m/s in Σ(XYZ); ``att`` (n,3)
    roll, pitch, heading (deg, heading clockwise from magnetic north); ``phase`` (n,)
    ``ins.marks.Phase`` codes. ``stops``: ``(segment, t, xyz)`` per stop;
    ``known_points``: ``(name, t, known xyz, estimated xyz)``; ``origin``: the start
    point on the Earth, or None; ``meta``: instrument and settings, JSON-able.
    Missing per-sample arrays default to NaN (utc, sigmas, vel, att), 0 (segment),
    True (valid), 255 (phase: unknown).
    """

    t: np.ndarray
    xyz: np.ndarray
    utc: np.ndarray | None = None
    sigma_h: np.ndarray | None = None
    sigma_v: np.ndarray | None = None
    segment: np.ndarray | None = None
    valid: np.ndarray | None = None
    vel: np.ndarray | None = None
    att: np.ndarray | None = None
    phase: np.ndarray | None = None
    stops: list = field(default_factory=list)
    known_points: list = field(default_factory=list)
    origin: Origin | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, float).reshape(-1)
        n = self.t.size
        self.xyz = np.asarray(self.xyz, float).reshape(-1, 3) if n else np.zeros((0, 3))
        if self.xyz.shape != (n, 3):
            raise ValueError(f"xyz: shape {self.xyz.shape}, the track has {n} samples")

        def column(name, value, default, dtype):
            a = np.full(n, default, dtype) if value is None else np.asarray(value, dtype)
            if a.shape != (n,):
                raise ValueError(f"{name}: shape {a.shape}, the track has {n} samples")
            return a

        self.utc = column("utc", self.utc, np.nan, float)
        self.sigma_h = column("sigma_h", self.sigma_h, np.nan, float)
        self.sigma_v = column("sigma_v", self.sigma_v, np.nan, float)
        self.segment = column("segment", self.segment, 0, np.int64)
        self.valid = column("valid", self.valid, True, bool)
        self.phase = column("phase", self.phase, 255, np.uint8)
        for name in ("vel", "att"):
            v = getattr(self, name)
            v = np.full((n, 3), np.nan) if v is None else np.asarray(v, float).reshape(-1, 3)
            if v.shape != (n, 3):
                raise ValueError(f"{name}: shape {v.shape}, the track has {n} samples")
            setattr(self, name, v)
        self.stops = [(int(s), float(t), np.asarray(p, float).reshape(3)) for s, t, p in self.stops]
        self.known_points = [
            (str(name), float(t), np.asarray(k, float).reshape(3), np.asarray(e, float).reshape(3))
            for name, t, k, e in self.known_points
        ]
        if self.origin is not None and not isinstance(self.origin, Origin):
            self.origin = Origin(**self.origin)

    def __len__(self) -> int:
        return self.t.size

    def usable(self) -> np.ndarray:
        """Mask of the samples that can be drawn: valid and with a finite position."""
        return self.valid & np.isfinite(self.xyz).all(axis=1)

    def utc_at(self, t) -> np.ndarray:
        """UTC (Unix s) at board times ``t`` (s), interpolated on the track's own pairs;
        NaN when the track has no UTC."""
        ok = np.isfinite(self.utc) & np.isfinite(self.t)
        t = np.atleast_1d(np.asarray(t, float))
        if ok.sum() < 1:
            return np.full(t.shape, np.nan)
        if ok.sum() == 1:
            return self.utc[ok][0] + (t - self.t[ok][0])
        return np.interp(t, self.t[ok], self.utc[ok], left=np.nan, right=np.nan)

    def thin(self, rate_hz: float) -> Track:
        """The track at most ``rate_hz`` samples a second (the first of each 1/rate_hz of
        board time, and each segment's last sample), stops and known points kept."""
        if not rate_hz > 0:
            raise ValueError(f"rate_hz: must be positive, not {rate_hz!r}")
        tick = np.floor(self.t * rate_hz + 1e-6)
        keep = np.ones(len(self), bool)
        keep[1:] = (tick[1:] != tick[:-1]) | (self.segment[1:] != self.segment[:-1])
        keep[:-1] |= self.segment[:-1] != self.segment[1:]
        if len(self):
            keep[-1] = True
        return Track(
            self.t[keep],
            self.xyz[keep],
            self.utc[keep],
            self.sigma_h[keep],
            self.sigma_v[keep],
            self.segment[keep],
            self.valid[keep],
            self.vel[keep],
            self.att[keep],
            self.phase[keep],
            list(self.stops),
            list(self.known_points),
            self.origin,
            dict(self.meta),
        )

    def residuals(self) -> list[dict]:
        """Each known point's closure: estimated - known, m, in Σ(XYZ), with its
        horizontal and vertical size."""
        out = []
        for name, t, known, est in self.known_points:
            d = est - known
            out.append(
                {
                    "name": name,
                    "t": t,
                    "known": known,
                    "estimated": est,
                    "d_north": float(d[0]),
                    "d_west": float(d[1]),
                    "d_up": float(d[2]),
                    "horizontal": float(math.hypot(d[0], d[1])),
                    "vertical": float(abs(d[2])),
                }
            )
        return out


def columns(track: Track) -> dict[str, np.ndarray]:
    """The CSV's column set (:data:`CSV_COLUMNS`) as arrays; geodetic and grid columns are
    NaN without an origin (or a grid)."""
    n = len(track)
    lat = lon = h = e = nn = np.full(n, np.nan)
    if track.origin is not None and n:
        lat, lon, h = local_to_geodetic(track.xyz, track.origin)
        if track.origin.grid:
            e, nn = geodetic_to_grid(lat, lon, track.origin.grid)
            bad = ~np.isfinite(lat)
            e, nn = np.where(bad, np.nan, e), np.where(bad, np.nan, nn)
    return {
        "t": track.t,
        "utc": track.utc,
        "northing": track.xyz[:, 0],
        "westing": track.xyz[:, 1],
        "elevation": track.xyz[:, 2],
        "lat": lat,
        "lon": lon,
        "h": h,
        "sigma_h": track.sigma_h,
        "sigma_v": track.sigma_v,
        "segment": track.segment,
        "valid": track.valid.astype(np.int64),
        "grid_easting": e,
        "grid_northing": nn,
        "vx": track.vel[:, 0],
        "vy": track.vel[:, 1],
        "vz": track.vel[:, 2],
        "roll": track.att[:, 0],
        "pitch": track.att[:, 1],
        "heading": _heading(track.att[:, 2]),
        "phase": _PHASE_LABELS[np.minimum(track.phase, 3)],
    }


def _heading(h: np.ndarray) -> np.ndarray:
    """Heading in [0, 360) after the CSV's rounding (359.99997 is not "360.0000")."""
    return np.round(h, 4) % 360.0


_GEODETIC = ("geojson", "gpx", "kml")
_PHASE_LABELS = np.array(list(PHASE_NAMES) + [""], dtype=object)


def require(format: str, what: str | None = None) -> None:
    """``daq.extras.MissingExtra`` saying ``what`` (default: the format's name) needs an
    extra when the library ``format`` is written with is not installed."""
    if format in LIBRARY:
        need(LIBRARY[format], what or _NAMES[format])


def write(track: Track, format: str, path) -> Path:
    """Write ``track`` as ``format`` (one of :data:`FORMATS`) to ``path``; returns the
    path. ExportError when a geodetic format is asked of a track without an origin;
    MissingExtra when the format's library is not installed."""
    if format not in FORMATS:
        raise ExportError(f"format: {format!r} is not one of {', '.join(FORMATS)}")
    require(format)
    if format in _GEODETIC and track.origin is None:
        raise ExportError(
            f"{format} needs the survey's origin on the Earth (latitude, longitude, height: "
            "navigation.origin); only csv can be written in local coordinates alone"
        )
    path = Path(path)
    if format in ("parquet", "arrow"):
        _columnar(track, path, format)
    else:
        {"geojson": _geojson, "gpx": _gpx, "kml": _kml, "csv": _csv}[format](track, path)
    return path


# -- helpers ---------------------------------------------------------------------------


def _jsonable(x):
    """``x`` with NaN and infinities as None and numpy values as Python ones (RFC 8259
    has no NaN; GeoJSON readers refuse it)."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _iso(utc: float) -> str | None:
    if not math.isfinite(utc):
        return None
    return (
        datetime.fromtimestamp(utc, UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")
    )


def _dt(utc: float) -> datetime | None:
    return datetime.fromtimestamp(utc, UTC) if math.isfinite(utc) else None


def _finite_or_none(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _point_geodetic(track: Track, xyz) -> tuple[float, float, float]:
    lat, lon, h = local_to_geodetic(np.asarray(xyz, float), track.origin)
    return float(lat[0]), float(lon[0]), float(h[0])


def _sigma_at(track: Track, t: float) -> tuple[float | None, float | None]:
    if not len(track):
        return None, None
    i = int(np.clip(np.searchsorted(track.t, t), 0, len(track) - 1))
    return _finite_or_none(track.sigma_h[i]), _finite_or_none(track.sigma_v[i])


def _summary(track: Track) -> dict:
    from ins.metrics import horizontal_distance

    ok = track.usable()
    p = track.xyz[ok]
    return {
        "samples": int(len(track)),
        "valid_samples": int(ok.sum()),
        "segments": int(np.unique(track.segment).size) if len(track) else 0,
        "t_start": _finite_or_none(track.t[0]) if len(track) else None,
        "t_end": _finite_or_none(track.t[-1]) if len(track) else None,
        "utc_start": _iso(float(track.utc[0])) if len(track) else None,
        "utc_end": _iso(float(track.utc[-1])) if len(track) else None,
        "horizontal_length_m": float(horizontal_distance(p)[-1]) if p.shape[0] else 0.0,
        "sigma_h_max_m": _finite_or_none(np.nanmax(track.sigma_h))
        if np.isfinite(track.sigma_h).any()
        else None,
        "sigma_v_max_m": _finite_or_none(np.nanmax(track.sigma_v))
        if np.isfinite(track.sigma_v).any()
        else None,
    }


def _known_point_properties(track: Track, r: dict) -> dict:
    lat, lon, h = _point_geodetic(track, r["estimated"])
    return {
        "kind": "known_point",
        "name": r["name"],
        "t": r["t"],
        "utc": _iso(float(track.utc_at(r["t"])[0])),
        "known_northing": float(r["known"][0]),
        "known_westing": float(r["known"][1]),
        "known_elevation": float(r["known"][2]),
        "estimated_northing": float(r["estimated"][0]),
        "estimated_westing": float(r["estimated"][1]),
        "estimated_elevation": float(r["estimated"][2]),
        "estimated_lat": lat,
        "estimated_lon": lon,
        "estimated_h": h,
        "residual_north_m": r["d_north"],
        "residual_west_m": r["d_west"],
        "residual_up_m": r["d_up"],
        "residual_horizontal_m": r["horizontal"],
        "residual_vertical_m": r["vertical"],
    }


# -- writers ---------------------------------------------------------------------------


#: points made text at a time by the geodetic writers: what is held of the track's bulk
_BULK = 1 << 14


def _usable_geodetic(track: Track, mask: np.ndarray | None = None):
    """(lat deg, lon deg, h m, index) of the usable samples (and ``mask``), a bulk of
    :data:`_BULK` at a time (the conversion is point by point: the same bits whole)."""
    idx = np.flatnonzero(track.usable() if mask is None else track.usable() & mask)
    for lo in range(0, idx.size, _BULK):
        i = idx[lo : lo + _BULK]
        lat, lon, h = local_to_geodetic(track.xyz[i], track.origin)
        yield lat, lon, h, i


def _write_spliced(path: Path, text: str, pattern: str, bulk, count: int = 0) -> None:
    """Write the library's document ``text`` with each match of ``pattern`` (a
    placeholder, at most ``count`` of them when given) replaced by what ``bulk(match)``
    yields. The document is the library's; the points are made and written a bulk at a
    time, in the library's own text, rather than held whole (288,000 points of a day at
    10 Hz cost the libraries about 100 MB as objects)."""
    pos = 0
    with open(path, "w", encoding="utf-8") as fh:
        for k, m in enumerate(re.finditer(pattern, text)):
            if count and k == count:
                break
            fh.write(text[pos : m.start()])
            for piece in bulk(m):
                fh.write(piece)
            pos = m.end()
        fh.write(text[pos:])


def _geojson(track: Track, path: Path) -> None:
    import geojson

    props = {
        "kind": "trajectory",
        "height": "ellipsoidal, WGS84, m",
        "origin": track.origin.model_dump(),
        **_summary(track),
        "meta": _jsonable(track.meta),
    }
    # the line's coordinates are spliced in (below): the first "coordinates" of the
    # text, its geometry coming before any property
    features = [
        geojson.Feature(
            geometry=geojson.LineString([], precision=GEOJSON_PRECISION), properties=props
        )
    ]
    for k, (seg, t, p) in enumerate(track.stops):
        la, lo, hh = _point_geodetic(track, p)
        sh, sv = _sigma_at(track, t)
        features.append(
            geojson.Feature(
                geometry=geojson.Point((lo, la, hh), precision=GEOJSON_PRECISION),
                properties={
                    "kind": "stop",
                    "index": k,
                    "segment": seg,
                    "t": t,
                    "utc": _iso(float(track.utc_at(t)[0])),
                    "northing": float(p[0]),
                    "westing": float(p[1]),
                    "elevation": float(p[2]),
                    "sigma_h": sh,
                    "sigma_v": sv,
                },
            )
        )
    for r in track.residuals():
        la, lo, hh = _point_geodetic(track, r["known"])
        features.append(
            geojson.Feature(
                geometry=geojson.Point((lo, la, hh), precision=GEOJSON_PRECISION),
                properties=_known_point_properties(track, r),
            )
        )
    text = geojson.dumps(geojson.FeatureCollection(features), default=str, allow_nan=False)

    def coordinates(m):
        yield m.group(1) + "["
        sep = ""
        for lat, lon, h, _ in _usable_geodetic(track):
            # RFC 7946: lon, lat, height; rounded as the library rounds (Python's round)
            c = [
                [round(x, GEOJSON_PRECISION) for x in p]
                for p in np.column_stack([lon, lat, h]).tolist()
            ]
            yield sep + json.dumps(c, allow_nan=False)[1:-1]
            sep = ", "
        yield "]"

    _write_spliced(path, text + "\n", r'("coordinates": )\[\]', coordinates, count=1)


def _gpx(track: Track, path: Path) -> None:
    import gpxpy.gpx as g
    from gpxpy.gpxfield import gpx_fields_to_xml

    ok = track.usable()
    doc = g.GPX()
    doc.creator = "insd"
    doc.name = str(track.meta.get("survey", "insd survey"))
    doc.description = (
        "insd inertial survey; elevation is the WGS84 ellipsoidal height (m); "
        f"origin {track.origin.latitude:.9f}, {track.origin.longitude:.9f}"
    )
    doc.time = _dt(float(track.utc[0])) if len(track) else None
    trk = g.GPXTrack(name=doc.name)
    doc.tracks.append(trk)
    segments = np.unique(track.segment[ok])
    for k in range(segments.size):  # a placeholder point each, its points spliced in
        gs = g.GPXTrackSegment()
        gs.points.append(g.GPXTrackPoint(latitude=0.0, longitude=0.0, name=f"{_MARK}{k}"))
        trk.segments.append(gs)
    for k, (seg, t, p) in enumerate(track.stops):
        la, lo, hh = _point_geodetic(track, p)
        doc.waypoints.append(
            g.GPXWaypoint(
                latitude=la,
                longitude=lo,
                elevation=hh,
                time=_dt(float(track.utc_at(t)[0])),
                name=f"stop {k + 1}",
                type="stop",
                description=f"end of segment {seg}; N {p[0]:.3f} W {p[1]:.3f} Z {p[2]:.3f} m",
            )
        )
    for r in track.residuals():
        la, lo, hh = _point_geodetic(track, r["known"])
        doc.waypoints.append(
            g.GPXWaypoint(
                latitude=la,
                longitude=lo,
                elevation=hh,
                time=_dt(float(track.utc_at(r["t"])[0])),
                name=r["name"],
                type="known point",
                description=_residual_text(r),
            )
        )

    def points(m):
        indent, seg = m.group(1), segments[int(m.group(2))]
        for lat, lon, h, i in _usable_geodetic(track, track.segment == seg):
            utc = track.utc[i].tolist()
            yield "".join(
                gpx_fields_to_xml(
                    g.GPXTrackPoint(latitude=a, longitude=b, elevation=c, time=_dt(u)),
                    "trkpt",
                    "1.1",
                    indent=indent,
                )
                for a, b, c, u in zip(lat.tolist(), lon.tolist(), h.tolist(), utc, strict=True)
            )

    pattern = rf"\n( *)<trkpt [^>]*>\s*<name>{_MARK}(\d+)</name>\s*</trkpt>"
    _write_spliced(path, doc.to_xml(version="1.1"), pattern, points)


#: the name of a placeholder the geodetic writers splice a track's points in for
_MARK = "insd-points-of-"


def _residual_text(r: dict) -> str:
    return (
        f"residual (estimated - known) N {r['d_north']:+.3f} W {r['d_west']:+.3f} "
        f"Z {r['d_up']:+.3f} m; horizontal {r['horizontal']:.3f} m, "
        f"vertical {r['vertical']:.3f} m"
    )


def _kml(track: Track, path: Path) -> None:
    import simplekml

    kml = simplekml.Kml(name=str(track.meta.get("survey", "insd survey")))
    line = kml.newlinestring(name="trajectory")
    # one placeholder point (off the Earth: no real one is written so), the line's
    # points spliced in; a line without points is the library's own
    any_point = bool(track.usable().any())
    line.coords = [(999.0, 999.0, 999.0)] if any_point else []
    line.altitudemode = simplekml.AltitudeMode.clamptoground
    line.description = (
        "insd inertial survey; heights are WGS84 ellipsoidal (m); "
        f"{json.dumps(_jsonable(_summary(track)))}"
    )
    line.style.linestyle.width = 3
    line.style.linestyle.color = simplekml.Color.red
    stops = kml.newfolder(name="stops")
    for k, (seg, _t, p) in enumerate(track.stops):
        la, lo, hh = _point_geodetic(track, p)
        pt = stops.newpoint(name=f"stop {k + 1}", coords=[(lo, la, hh)])
        pt.description = f"end of segment {seg}; N {p[0]:.3f} W {p[1]:.3f} Z {p[2]:.3f} m"
        pt.altitudemode = simplekml.AltitudeMode.clamptoground
    known = kml.newfolder(name="known points")
    for r in track.residuals():
        la, lo, hh = _point_geodetic(track, r["known"])
        pt = known.newpoint(name=r["name"], coords=[(lo, la, hh)])
        pt.description = _residual_text(r)
        pt.altitudemode = simplekml.AltitudeMode.clamptoground

    def coordinates(m):
        sep = ""
        for lat, lon, h, _ in _usable_geodetic(track):
            # the library's text of a coordinate: "{lon},{lat},{h}", space-separated
            yield sep + " ".join(
                f"{a},{b},{c}"
                for a, b, c in zip(lon.tolist(), lat.tolist(), h.tolist(), strict=True)
            )
            sep = " "

    _write_spliced(path, kml.kml(), r"999\.0,999\.0,999\.0", coordinates, count=1)


TABULAR = ("csv", "parquet", "arrow")


class TrackWriter:
    """A trajectory written piece by piece in a tabular format (``csv``, ``parquet``,
    ``arrow``): ``write`` successive :class:`Track` pieces (their rows, in order), then
    ``close``. What is held is one piece. The CSV rounds to :data:`_CSV_FORMAT` and
    leaves what is not finite empty; Parquet and Arrow IPC keep float64 as computed
    (the heading not rounded either), NaN where the CSV is empty."""

    def __init__(self, format: str, path) -> None:
        from daq.record.tables import TableWriter

        if format not in TABULAR:
            raise ExportError(
                f"format: {format!r} is not written piece by piece ({', '.join(TABULAR)} are)"
            )
        self.format = format
        csv_ = format == "csv"
        self._table = TableWriter(path, format, _CSV_FORMAT if csv_ else None, blank_nan=csv_)

    def __enter__(self) -> TrackWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def rows(self) -> int:
        return self._table.rows

    def write(self, track: Track) -> None:
        cols = columns(track)
        if self.format != "csv":
            cols["heading"] = track.att[:, 2] % 360.0
        self._table.write({name: cols[name] for name, _, _ in CSV_COLUMNS})

    def close(self) -> None:
        self._table.close()


def _csv(track: Track, path: Path) -> None:
    with TrackWriter("csv", path) as w:
        w.write(track)


def _columnar(track: Track, path: Path, format: str) -> None:
    with TrackWriter(format, path) as w:
        w.write(track)


def read_csv(path, origin: Origin | None = None) -> Track:
    """A Track from a CSV written by :func:`write` (stops and known points are not in the
    CSV; ``origin`` is not either, give it to get the geodetic outputs again)."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows or rows[0][: len(CSV_COLUMNS)] != [c[0] for c in CSV_COLUMNS]:
        raise ExportError(f"{path}: not an insd trajectory CSV (its header differs)")
    header, body = rows[0], rows[1:]

    def col(name, dtype=float):
        if name not in header:  # a file of an earlier insd: fewer columns
            return None
        j = header.index(name)
        return np.array([float(r[j]) if r[j] != "" else np.nan for r in body], dtype)

    def triple(*names):
        cols = [col(c) for c in names]
        return None if any(c is None for c in cols) else np.column_stack(cols).reshape(-1, 3)

    phase = None
    if "phase" in header:
        j, code = header.index("phase"), {p: i for i, p in enumerate(PHASE_NAMES)}
        phase = np.array([code.get(r[j], 255) for r in body], np.uint8)

    return Track(
        t=col("t"),
        utc=col("utc"),
        xyz=np.column_stack([col("northing"), col("westing"), col("elevation")])
        if body
        else np.zeros((0, 3)),
        sigma_h=col("sigma_h"),
        sigma_v=col("sigma_v"),
        segment=col("segment").astype(np.int64),
        valid=col("valid").astype(bool),
        vel=triple("vx", "vy", "vz"),
        att=triple("roll", "pitch", "heading"),
        phase=phase,
        origin=origin,
    )

"""The survey's place on the Earth: local fixed-frame metres to true north, geodetic
coordinates and a projected grid.

Inside insd positions stay in the fixed frame Σ(XYZ) of the survey: origin at the start
point, **X magnetic north, Y west, Z up** along the ellipsoid normal, metres, a plane
tangent to the WGS84 ellipsoid at the origin. This module is the edge where they meet the
world:

- :func:`local_to_enu`: Σ(XYZ) -> true-north ENU (east, north, up; m), by the magnetic
  declination (east positive: magnetic north lies this far east of true north).
- :func:`local_to_geodetic`: Σ(XYZ) -> WGS84 latitude, longitude (deg) and ellipsoidal
  height (m), through the origin's tangent plane (pymap3d's formulas) and ECEF;
  :func:`geodetic_frame` the same for one origin, point by point as the daemon publishes.
- :func:`local_to_grid`: Σ(XYZ) -> easting, northing of a projected grid named by an EPSG
  code (a UTM zone, a Japanese plane rectangular zone, ...), through a pyproj Transformer
  built once per grid and cached.
- :func:`plan_axes`: the true-north east/north axes a plan view is drawn on.

The origin is an :class:`Origin` (validated: latitude and longitude in range, the grid a
projected CRS that PROJ knows and that covers the origin; errors name the field).
"""

from __future__ import annotations

import functools
import math

import numpy as np
from pydantic import field_validator

from daq.extras import MissingExtra, need
from ins.config import Origin as NavOrigin

#: how far (deg) an origin may lie outside a grid's published area of use: work across a
#: zone boundary stays possible, a wrong zone number or hemisphere is caught.
GRID_AREA_MARGIN_DEG = 1.0


class Origin(NavOrigin):
    """The start point (``ins.config.Origin``: latitude, longitude, height, declination,
    grid, point) with its grid checked against PROJ: a projected CRS that PROJ knows and
    whose area of use covers the origin (errors name the field). The daemon's
    ``[navigation.origin]`` is one. A grid without pyproj installed is an error of the
    field naming the 'grid' extra."""

    @field_validator("grid")
    @classmethod
    def _grid_is_a_projected_crs_here(cls, v, info):
        if v is None:
            return v
        try:
            crs = _crs(v)
        except MissingExtra as e:
            raise ValueError(str(e)) from None
        if crs is None:
            raise ValueError(f"{v} is not an EPSG code PROJ knows")
        if not crs.is_projected:
            raise ValueError(f"{v} ({crs.name}) is not a projected grid (no easting/northing)")
        lat, lon = info.data.get("latitude"), info.data.get("longitude")
        area = crs.area_of_use
        if area is not None and lat is not None and lon is not None:
            w, s, e, n = area.bounds
            d = GRID_AREA_MARGIN_DEG
            inside_lon = (w - d <= lon <= e + d) if w <= e else (lon >= w - d or lon <= e + d)
            if not (s - d <= lat <= n + d and inside_lon):
                raise ValueError(
                    f"{v} ({crs.name}) covers latitude {s:g}..{n:g}, longitude {w:g}..{e:g}; "
                    f"the origin ({lat:g}, {lon:g}) is outside it"
                )
        return v


@functools.lru_cache(maxsize=64)
def _crs(code: str):
    """The pyproj CRS of an EPSG code, or None when PROJ does not know it; MissingExtra
    without pyproj."""
    need("pyproj", "a projected grid")
    from pyproj import CRS
    from pyproj.exceptions import CRSError

    try:
        return CRS.from_user_input(code)
    except CRSError:
        return None


@functools.lru_cache(maxsize=16)
def _grid_transformer(code: str):
    """WGS84 (lon, lat, deg) -> the grid's (easting, northing), built once per grid.
    ``always_xy`` fixes the order whatever the CRS's own axis order (EPSG:6677 lists
    northing first). pyproj Transformers are thread-safe since 3.1."""
    need("pyproj", "a projected grid")
    from pyproj import Transformer

    return Transformer.from_crs("EPSG:4326", code, always_xy=True)


def _as_points(xyz) -> np.ndarray:
    p = np.asarray(xyz, dtype=float)
    if p.ndim == 1:
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"positions must have shape (n, 3) or (3,), not {np.shape(xyz)}")
    return p


def local_to_enu(xyz, declination: float) -> np.ndarray:
    """Σ(XYZ) positions (m, (n,3) or (3,): X magnetic north, Y west, Z up) -> true-north
    ENU (m, (n,3): east, north, up).

    ``declination`` (deg, east positive) is the angle of magnetic north east of true
    north: X points along the true bearing ``declination``, Y along ``declination - 90``
    (= 270 + declination), so with the bearing b's unit vector (sin b, cos b) in (E, N):
    ``E = X sin D - Y cos D``, ``N = X cos D + Y sin D``, ``U = Z``.
    """
    p = _as_points(xyz)
    d = math.radians(declination)
    s, c = math.sin(d), math.cos(d)
    out = np.empty_like(p)
    out[:, 0] = p[:, 0] * s - p[:, 1] * c
    out[:, 1] = p[:, 0] * c + p[:, 1] * s
    out[:, 2] = p[:, 2]
    return out


def enu_to_local(enu, declination: float) -> np.ndarray:
    """True-north ENU (m, (n,3)) -> Σ(XYZ) (m: X magnetic north, Y west, Z up); the
    inverse of :func:`local_to_enu` (a rotation about Z, so its transpose)."""
    p = _as_points(enu)
    d = math.radians(declination)
    s, c = math.sin(d), math.cos(d)
    out = np.empty_like(p)
    out[:, 0] = p[:, 0] * s + p[:, 1] * c
    out[:, 1] = -p[:, 0] * c + p[:, 1] * s
    out[:, 2] = p[:, 2]
    return out


def plan_axes(xyz, declination: float) -> tuple[np.ndarray, np.ndarray]:
    """The horizontal axes of a plan view on true north: (east, north), m, each (n,),
    east to the right and north up, from Σ(XYZ) positions (m)."""
    enu = local_to_enu(xyz, declination)
    return enu[:, 0], enu[:, 1]


def local_to_geodetic(xyz, origin: Origin) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Σ(XYZ) positions (m) -> WGS84 (latitude deg, longitude deg, ellipsoidal height m),
    each (n,). Exact through ECEF, no small-distance approximation: the origin's tangent
    plane to ECEF as pymap3d's ``enu2ecef`` does it, then :func:`ecef_to_geodetic`.
    NaN positions give NaN. :func:`geodetic_frame` gives the same, point by point."""
    return geodetic_frame(origin).arrays(xyz)


def geodetic_frame(origin: Origin) -> GeodeticFrame:
    """The origin's :class:`GeodeticFrame`, built once per origin."""
    return _frame(origin.latitude, origin.longitude, origin.height, origin.declination)


@functools.lru_cache(maxsize=16)
def _frame(lat: float, lon: float, h: float, declination: float) -> GeodeticFrame:
    return GeodeticFrame(lat, lon, h, declination)


class GeodeticFrame:
    """Σ(XYZ) of one origin -> WGS84, with the origin's terms computed once (the
    declination's rotation, the tangent plane's axes, the origin in ECEF) into the
    compiled :class:`ins.geodetic.TangentPlane`.

    :meth:`arrays` takes (n,3) positions (exports); :meth:`point` one position (the
    daemon's published samples, an NMEA fix), a microsecond each. Both run the same
    loop, so they give the same bits, and the bits of pymap3d's ``enu2ecef`` followed by
    :func:`ecef_to_geodetic` (tests/test_geodesy.py)."""

    def __init__(self, latitude: float, longitude: float, height: float, declination: float = 0.0):
        import pymap3d

        from ins.geodetic import TangentPlane

        d = math.radians(declination)  # as local_to_enu
        lat0, lon0 = np.radians(latitude), np.radians(longitude)  # as pymap3d's enu2uvw
        ecef0 = pymap3d.geodetic2ecef(latitude, longitude, height, deg=True)
        self._plane = TangentPlane(
            math.sin(d),
            math.cos(d),
            float(np.cos(lat0)),
            float(np.sin(lat0)),
            float(np.cos(lon0)),
            float(np.sin(lon0)),
            *(float(v) for v in ecef0),
        )

    def arrays(self, xyz) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(n,3) or (3,) positions (m) -> (lat deg, lon deg, h m), each (n,)."""
        p = _as_points(xyz)
        out = np.empty_like(p)
        self._plane.arrays(p, out)
        return out[:, 0], out[:, 1], out[:, 2]

    def point(self, x: float, y: float, z: float) -> tuple[float, float, float]:
        """One position (m) -> (lat deg, lon deg, h m) as floats."""
        return self._plane.point(x, y, z)


def ecef_to_geodetic(x, y, z) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """WGS84 ECEF (m) -> (latitude deg, longitude deg in [-180, 180), ellipsoidal height
    m), each (n,): Heikkinen's closed form (1982), exact (no iteration) for points
    above a few km below the surface (``ins.geodetic``).

    Ours rather than a library's for the daemon's publish rate: pymap3d's
    ``ecef2geodetic`` takes 157 us a call on a few points and this one 1 (the two agree
    to 1e-13 deg and 5 nm, tests/test_geodesy.py); PROJ's is as fast but loading PROJ
    costs the daemon 13 MB, so PROJ is loaded only for a grid."""
    from ins.geodetic import ecef_to_geodetic as kernel

    ecef = np.column_stack([np.atleast_1d(np.asarray(v, float)) for v in (x, y, z)])
    out = np.empty_like(ecef)
    kernel(ecef, out)
    return out[:, 0], out[:, 1], out[:, 2]


def geodetic_to_local(lat, lon, h, origin: Origin) -> np.ndarray:
    """WGS84 latitude, longitude (deg) and ellipsoidal height (m) -> Σ(XYZ) (m, (n,3));
    the inverse of :func:`local_to_geodetic` (pymap3d ``geodetic2enu``), for control
    points surveyed geodetically."""
    import pymap3d

    e, n, u = pymap3d.geodetic2enu(
        np.atleast_1d(np.asarray(lat, float)),
        np.atleast_1d(np.asarray(lon, float)),
        np.atleast_1d(np.asarray(h, float)),
        origin.latitude,
        origin.longitude,
        origin.height,
        deg=True,
    )
    return enu_to_local(np.column_stack([e, n, u]), origin.declination)


def geodetic_to_grid(lat, lon, grid: str) -> tuple[np.ndarray, np.ndarray]:
    """WGS84 latitude, longitude (deg) -> the grid's (easting, northing), each (n,), in
    the grid's unit (m for UTM and the Japanese zones). WGS84 is taken as the grid's
    datum's realisation as PROJ does (JGD2011 and WGS84 differ by centimetres)."""
    e, n = _grid_transformer(grid).transform(
        np.atleast_1d(np.asarray(lon, float)), np.atleast_1d(np.asarray(lat, float))
    )
    return np.asarray(e, float), np.asarray(n, float)


def local_to_grid(xyz, origin: Origin) -> tuple[np.ndarray, np.ndarray]:
    """Σ(XYZ) positions (m) -> (easting, northing) of ``origin.grid``, each (n,);
    a ValueError naming ``grid`` when the origin has none."""
    if origin.grid is None:
        raise ValueError('grid: the origin names no grid (set grid = "EPSG:...")')
    lat, lon, _ = local_to_geodetic(xyz, origin)
    return geodetic_to_grid(lat, lon, origin.grid)


def grid_name(origin: Origin) -> str | None:
    """The grid's CRS name as PROJ gives it (``"WGS 84 / UTM zone 54N"``), or None."""
    if origin.grid is None:
        return None
    return _crs(origin.grid).name

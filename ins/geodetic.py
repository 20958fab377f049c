"""WGS84 geodetic coordinates of the survey's fixed frame (a compiled module, see
``ins.kernels``): the loop over every published position and every exported one.

Σ(XYZ) (X magnetic north, Y west, Z up, m, in the plane tangent to the ellipsoid at
the origin) -> true-north ENU by the declination -> ECEF by the tangent plane's axes
(pymap3d's ``enu2uvw`` term by term, so the same bits as its ``enu2ecef``) -> latitude,
longitude (deg) and ellipsoidal height (m) by Heikkinen's closed form (1982), exact
(no iteration) for points above a few km below the surface.

One implementation for one point (the daemon's published samples, an NMEA fix) and for
arrays (exports): built, a point costs about a microsecond where numpy's scalar calls
took 50; uncompiled, the same arithmetic runs in Python. Only + - * / and libm's sqrt,
cbrt and atan2 (no ``hypot``, no ``pow``: Python's and C's differ in the last bit), so
the two give the same bits.
"""

from __future__ import annotations

import math

from ins.earth import WGS84_A, WGS84_E2

try:
    import cython
except ImportError:  # not built and no Cython: the same code runs uncompiled
    from ins import cyshim as cython

if cython.compiled:
    from cython.cimports.libc.math import atan2, cbrt, sqrt
else:
    from math import atan2, cbrt, sqrt

# C constants when built (a global's lookup a call otherwise)
_A = cython.declare(cython.double, WGS84_A)
_E2 = cython.declare(cython.double, WGS84_E2)
_R2D = cython.declare(cython.double, 180.0 / math.pi)  # as numpy's degrees
_NAN = cython.declare(cython.double, math.nan)
_INF = cython.declare(cython.double, math.inf)


@cython.cfunc
@cython.exceptval(check=False)
def _heikkinen(
    x: cython.double,
    y: cython.double,
    z: cython.double,
) -> tuple[cython.double, cython.double, cython.double]:
    """ECEF (m) -> (lat deg, lon deg in [-180, 180), h m), a C tuple when built (no
    object made, nothing shared between threads). NaN or infinite input gives NaN out,
    all three; so does a point within 43 km of the Earth's centre (``g <= 0``), where the
    form's roots have no real value (Python would raise where C gives NaN)."""
    a: cython.double = _A
    e2: cython.double = _E2
    b2: cython.double = a * a * (1.0 - e2)
    ep2: cython.double = e2 / (1.0 - e2)
    p: cython.double = sqrt(x * x + y * y)
    f: cython.double = 54.0 * b2 * z * z
    g: cython.double = p * p + (1.0 - e2) * z * z - e2 * (a * a - b2)
    if not (g > 0.0 and g < _INF):
        return _NAN, _NAN, _NAN
    c: cython.double = e2 * e2 * f * p * p / (g * g * g)
    s: cython.double = cbrt(1.0 + c + sqrt(c * c + 2.0 * c))
    k: cython.double = s + 1.0 + 1.0 / s
    pp: cython.double = f / (3.0 * k * k * g * g)
    q: cython.double = sqrt(1.0 + 2.0 * e2 * e2 * pp)
    # at a pole the root's argument is 0 less rounding: clipped, the form stays exact
    # (NaN is not below 0, so it goes on)
    rr: cython.double = (
        0.5 * a * a * (1.0 + 1.0 / q) - pp * (1.0 - e2) * z * z / (q * (1.0 + q)) - 0.5 * pp * p * p
    )
    if rr < 0.0:
        rr = 0.0
    r0: cython.double = -pp * e2 * p / (1.0 + q) + sqrt(rr)
    t: cython.double = p - e2 * r0
    u: cython.double = sqrt(t * t + z * z)
    v: cython.double = sqrt(t * t + (1.0 - e2) * z * z)
    z0: cython.double = b2 * z / (a * v)
    lon: cython.double = atan2(y, x) * _R2D
    if lon >= 180.0:  # the antimeridian is -180
        lon -= 360.0
    return atan2(z + ep2 * z0, p) * _R2D, lon, u * (1.0 - b2 / (a * v))


def ecef_to_geodetic(ecef: cython.const[cython.double][:, :], out: cython.double[:, :]) -> None:
    """(n, 3) ECEF (m) -> ``out`` (n, 3): latitude (deg), longitude (deg, [-180, 180)),
    ellipsoidal height (m)."""
    i: cython.Py_ssize_t
    for i in range(ecef.shape[0]):
        # float(): a C double built; as Python, a float, not numpy's scalar
        out[i, 0], out[i, 1], out[i, 2] = _heikkinen(
            float(ecef[i, 0]), float(ecef[i, 1]), float(ecef[i, 2])
        )


@cython.cclass
class TangentPlane:
    """Σ(XYZ) of one origin -> WGS84, with the origin's terms computed once: the
    declination's rotation (``sd``, ``cd``: its sine and cosine), the tangent plane's
    axes (sines and cosines of the origin's latitude and longitude) and the origin in
    ECEF (m)."""

    sd: cython.double
    cd: cython.double
    clat: cython.double
    slat: cython.double
    clon: cython.double
    slon: cython.double
    x0: cython.double
    y0: cython.double
    z0: cython.double

    def __init__(
        self,
        sd: float,
        cd: float,
        clat: float,
        slat: float,
        clon: float,
        slon: float,
        x0: float,
        y0: float,
        z0: float,
    ):
        self.sd, self.cd = sd, cd
        self.clat, self.slat, self.clon, self.slon = clat, slat, clon, slon
        self.x0, self.y0, self.z0 = x0, y0, z0

    @cython.cfunc
    @cython.exceptval(check=False)
    def _to(
        self,
        x: cython.double,
        y: cython.double,
        z: cython.double,
    ) -> tuple[cython.double, cython.double, cython.double]:
        # Σ(XYZ) -> ENU (daq.outputs.geodesy.local_to_enu), then pymap3d's enu2uvw and its shift
        e: cython.double = x * self.sd - y * self.cd
        n: cython.double = x * self.cd + y * self.sd
        t: cython.double = self.clat * z - self.slat * n
        w: cython.double = self.slat * z + self.clat * n
        u: cython.double = self.clon * t - self.slon * e
        v: cython.double = self.slon * t + self.clon * e
        return _heikkinen(self.x0 + u, self.y0 + v, self.z0 + w)

    def point(self, x: cython.double, y: cython.double, z: cython.double) -> tuple:
        """One position (m) -> (lat deg, lon deg, h m) as floats."""
        lat: cython.double
        lon: cython.double
        h: cython.double
        lat, lon, h = self._to(x, y, z)
        return (float(lat), float(lon), float(h))

    def arrays(self, xyz: cython.const[cython.double][:, :], out: cython.double[:, :]) -> None:
        """(n, 3) positions (m) -> ``out`` (n, 3): lat deg, lon deg, h m."""
        i: cython.Py_ssize_t
        for i in range(xyz.shape[0]):
            out[i, 0], out[i, 1], out[i, 2] = self._to(
                float(xyz[i, 0]), float(xyz[i, 1]), float(xyz[i, 2])
            )

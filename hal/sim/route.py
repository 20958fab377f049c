"""Route geometry of the simulated trailer: a smooth 3-D curve through waypoints.

The plan is a polyline of waypoints (X north, Y west, metres) whose bends are
smoothed by symmetric transition curves: the curvature rises and falls as a
raised cosine, from 0 to 1/``radius`` at the apex and back, so heading, its rate
(curvature) and the rate of curvature are all continuous. A circular fillet would
step the curvature, hence the yaw rate and the centripetal acceleration, between
two samples; a strap-down integrator cannot resolve a step in time and would lose
millimetres per bend, and the simulator is the reference it is judged against.

The vertical profile (elevation Z, up) runs along straight grade lines between the
waypoints' elevations, joined at each interior waypoint by a vertical curve of
length ``vertical_curve`` (horizontal metres) whose grade changes as the integral of
a raised cosine: grade and vertical curvature continuous, the analogue of the
road designer's parabolic curve one derivative smoother.

The route is parametrised by the inclined arc length ``s`` (m, along the road
surface), the distance a measuring wheel reads. Internally everything is a
function of the horizontal chainage ``h``; ``s(h)`` and the plan positions are
integrals with no closed form and are evaluated by 10-point Gauss-Legendre
quadrature from knots at most 2 m apart (errors ~1e-12 m), and ``h(s)`` by Newton
iteration. Headings, grades and their derivatives are closed-form.

Frames: fixed frame Σ(XYZ) of ``ins.earth``, origin at the first waypoint (the
coordinates of a route file are taken relative to it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hal.tomlfile import TomlFileError, read_toml

ROUTES_DIR = Path(__file__).resolve().parents[1] / "routes"

_GL_X, _GL_W = np.polynomial.legendre.leggauss(10)
_KNOT = 2.0  # m, largest quadrature knot spacing
_TWO_PI = 2.0 * math.pi


class RouteError(ValueError):
    """A route definition that cannot be built; the message names the field."""


def _gl(f, a: np.ndarray, b: np.ndarray, *args) -> np.ndarray:
    """∫_a^b f(x, *args) dx per element, 10-point Gauss-Legendre. ``f`` maps
    (n, 10) nodes (plus per-row args broadcast as (n, 1)) to (n, 10) or (n, 10, k)."""
    half = 0.5 * (b - a)
    x = (0.5 * (a + b))[:, None] + half[:, None] * _GL_X[None, :]
    y = f(x, *(np.asarray(p)[:, None] for p in args))
    if y.ndim == 3:
        return np.einsum("nmk,m->nk", y, _GL_W) * half[:, None]
    return (y @ _GL_W) * half


# --- pieces ----------------------------------------------------------------
# A plan piece of length L starting with heading psi0 turns as
#   psi(u) = psi0 + c (u - L/2π sin(2π u/L)),  kappa = dpsi/dh = c (1 - cos(2π u/L)),
# c = ±1/(2R); c = 0 is a straight. Total turn c L, peak curvature 2c = ±1/R.
# A vertical piece of length L starting at grade G1 changes grade by dG as
#   G(u) = G1 + dG (u/L - sin(2π u/L)/2π); dG = 0 is a grade line.


def _plan_heading(u, psi0, c, length):
    return psi0 + c * (u - length / _TWO_PI * np.sin(_TWO_PI * u / length))


def _plan_dir(u, psi0, c, length):
    p = _plan_heading(u, psi0, c, length)
    return np.stack([np.cos(p), np.sin(p)], axis=-1)


def _vert_grade(u, g1, dg, length):
    w = u / length
    return g1 + dg * (w - np.sin(_TWO_PI * w) / _TWO_PI)


def _slope_factor(u, g1, dg, length):
    """ds/dh = sqrt(1 + G^2)."""
    return np.sqrt(1.0 + _vert_grade(u, g1, dg, length) ** 2)


@dataclass(frozen=True)
class Waypoint:
    """A plan vertex (m, fixed frame) with the smoothing of the bend and of the
    vertical curve there (None: the route's defaults)."""

    x: float
    y: float
    z: float
    radius: float | None = None
    vertical_curve: float | None = None


@dataclass(frozen=True)
class RouteState:
    """The route at inclined arc lengths ``s`` (m), all arrays over n points.

    ``r`` (n,3) position, m; ``tangent`` (n,3) unit dr/ds; ``dtangent`` (n,3)
    d²r/ds², 1/m; ``heading`` yaw ψ (rad, from X toward Y) and ``heading_s`` dψ/ds
    (rad/m); ``pitch`` θ = atan(grade) (rad, nose up) and ``pitch_s`` dθ/ds
    (rad/m); ``h`` horizontal chainage (m); ``grade`` dZ/dh.
    """

    s: np.ndarray
    h: np.ndarray
    r: np.ndarray
    tangent: np.ndarray
    dtangent: np.ndarray
    heading: np.ndarray
    heading_s: np.ndarray
    pitch: np.ndarray
    pitch_s: np.ndarray
    grade: np.ndarray


class Route:
    """A smooth 3-D route through ``waypoints`` (first one is the origin).

    ``bend_radius`` (m): default smallest radius of curvature at a bend's apex;
    ``vertical_curve`` (m, horizontal): default length of the vertical curves.
    """

    def __init__(
        self,
        waypoints: list[Waypoint],
        bend_radius: float = 15.0,
        vertical_curve: float = 10.0,
        name: str = "route",
        gnss_outages: tuple[tuple[float, float], ...] = (),
    ) -> None:
        if len(waypoints) < 2:
            raise RouteError(f"{name}: waypoint: need at least 2 waypoints, got {len(waypoints)}")
        if not bend_radius > 0:
            raise RouteError(f"{name}: bend_radius: must be > 0, got {bend_radius}")
        if not vertical_curve > 0:
            raise RouteError(f"{name}: vertical_curve: must be > 0, got {vertical_curve}")
        self.name = name
        # where the sky is closed: (start, length) m of inclined distance along the route
        # (``[[gnss.outage]]`` start_m, length_m: under trees, a bridge, a tunnel)
        self.gnss_outages = tuple((float(a), float(b)) for a, b in gnss_outages)
        self.bend_radius = float(bend_radius)
        self.vertical_curve = float(vertical_curve)
        w0 = waypoints[0]
        self.waypoints = [
            Waypoint(w.x - w0.x, w.y - w0.y, w.z - w0.z, w.radius, w.vertical_curve)
            for w in waypoints
        ]
        self._build_plan()
        self._build_vertical()

    # --- construction -------------------------------------------------------
    def _build_plan(self) -> None:
        wp = self.waypoints
        pts = np.array([[w.x, w.y] for w in wp])
        legs = np.diff(pts, axis=0)
        dist = np.hypot(legs[:, 0], legs[:, 1])
        for i, d in enumerate(dist):
            if d < 1e-6:
                raise RouteError(f"{self.name}: waypoint[{i + 1}]: coincides with waypoint[{i}]")
        az = np.arctan2(legs[:, 1], legs[:, 0])
        m = len(wp)
        tan_len = np.zeros(m)
        bends = {}
        for i in range(1, m - 1):
            delta = math.remainder(az[i] - az[i - 1], _TWO_PI)
            if abs(delta) < 1e-12:
                continue
            if abs(delta) > math.radians(170.0):
                raise RouteError(
                    f"{self.name}: waypoint[{i}]: bend of {math.degrees(delta):.1f} deg "
                    "is sharper than 170 deg"
                )
            radius = wp[i].radius if wp[i].radius is not None else self.bend_radius
            if not radius > 0:
                raise RouteError(f"{self.name}: waypoint[{i}].radius: must be > 0, got {radius}")
            length = 2.0 * abs(delta) * radius
            c = math.copysign(1.0 / (2.0 * radius), delta)
            edges = np.linspace(0.0, length, math.ceil(length / _KNOT) + 1)
            k = len(edges) - 1
            chord = _gl(
                _plan_dir, edges[:-1], edges[1:], np.zeros(k), np.full(k, c), np.full(k, length)
            ).sum(axis=0)
            # symmetric curve: the chord is 2 T cos(delta/2) long
            tan_len[i] = math.hypot(*chord) / (2.0 * math.cos(delta / 2.0))
            bends[i] = (length, c)
        for i in range(m - 1):
            if tan_len[i] + tan_len[i + 1] > dist[i] + 1e-9:
                raise RouteError(
                    f"{self.name}: waypoint[{i}]..waypoint[{i + 1}]: leg of {dist[i]:.2f} m "
                    f"is shorter than its bends' tangents ({tan_len[i]:.2f} + "
                    f"{tan_len[i + 1]:.2f} m); lower the radius"
                )
        pieces = []  # (h0, L, psi0, c, X0, Y0)
        h = 0.0
        self._vertex_h = np.zeros(m)
        for i in range(m - 1):
            u = legs[i] / dist[i]
            start = pts[i] + tan_len[i] * u
            straight = dist[i] - tan_len[i] - tan_len[i + 1]
            if straight > 1e-12:
                pieces.append((h, straight, az[i], 0.0, *start))
                h += straight
            if i + 1 in bends:
                length, c = bends[i + 1]
                p0 = pts[i + 1] - tan_len[i + 1] * u
                pieces.append((h, length, az[i], c, *p0))
                self._vertex_h[i + 1] = h + length / 2.0
                h += length
            else:
                self._vertex_h[i + 1] = h
        self._vertex_h[-1] = h
        self.horizontal_length = h
        self._plan = np.array(pieces, dtype=float)
        # quadrature knots: piece boundaries and at most _KNOT apart inside
        kh, kp = [], []
        for j, (h0, length, *_rest) in enumerate(pieces):
            n = max(1, math.ceil(length / _KNOT))
            kh.extend(h0 + length * np.arange(n) / n)
            kp.extend([j] * n)
        kh, kp = np.array(kh), np.array(kp)
        P = self._plan[kp]
        first = np.append(True, kp[1:] != kp[:-1])
        ends = np.where(np.append(first[1:], True), P[:, 0] + P[:, 1], np.append(kh[1:], h))
        seg = _gl(_plan_dir, kh - P[:, 0], ends - P[:, 0], P[:, 2], P[:, 3], P[:, 1])
        # knot positions: accumulate knot to knot from each piece's start point
        xy = np.empty_like(seg)
        for k in range(len(kh)):
            xy[k] = P[k, 4:6] if first[k] else xy[k - 1] + seg[k - 1]
        self._pk_h, self._pk_piece, self._pk_xy = kh, kp, xy

    def _build_vertical(self) -> None:
        wp = self.waypoints
        hv = self._vertex_h
        z = np.array([w.z for w in wp])
        grades = np.diff(z) / np.diff(hv)
        m = len(wp)
        half = np.zeros(m)
        for i in range(1, m - 1):
            lv = wp[i].vertical_curve if wp[i].vertical_curve is not None else self.vertical_curve
            if not lv > 0:
                raise RouteError(
                    f"{self.name}: waypoint[{i}].vertical_curve: must be > 0, got {lv}"
                )
            half[i] = lv / 2.0
        for i in range(m - 1):
            if half[i] + half[i + 1] > hv[i + 1] - hv[i] + 1e-9:
                raise RouteError(
                    f"{self.name}: waypoint[{i}]..waypoint[{i + 1}]: vertical curves overlap "
                    f"({2 * half[i]:.2f} and {2 * half[i + 1]:.2f} m on "
                    f"{hv[i + 1] - hv[i]:.2f} m); shorten vertical_curve"
                )
        pieces = []  # (h0, L, z0, G1, dG)
        h = 0.0
        zc = z[0]
        for i in range(m - 1):
            line = hv[i + 1] - half[i + 1] - h
            if line > 1e-12:
                pieces.append((h, line, zc, grades[i], 0.0))
                h += line
                zc += grades[i] * line
            if i + 1 < m - 1:
                lv = 2 * half[i + 1]
                dg = grades[i + 1] - grades[i]
                pieces.append((h, lv, zc, grades[i], dg))
                zc += lv * (grades[i] + dg / 2.0)
                h += lv
        self._vert = np.array(pieces, dtype=float)
        kh, kp = [], []
        for j, (h0, length, *_rest) in enumerate(pieces):
            n = max(1, math.ceil(length / _KNOT))
            kh.extend(h0 + length * np.arange(n) / n)
            kp.extend([j] * n)
        kh, kp = np.array(kh), np.array(kp)
        ends = np.append(kh[1:], self.horizontal_length)
        V = self._vert[kp]
        ds = _gl(_slope_factor, kh - V[:, 0], ends - V[:, 0], V[:, 3], V[:, 4], V[:, 1])
        self._vk_h, self._vk_piece = kh, kp
        self._vk_s = np.concatenate([[0.0], np.cumsum(ds)])
        self.length = float(self._vk_s[-1])

    # --- evaluation in horizontal chainage -----------------------------------
    def _plan_at(self, h: np.ndarray):
        k = np.clip(np.searchsorted(self._pk_h, h, side="right") - 1, 0, len(self._pk_h) - 1)
        P = self._plan[self._pk_piece[k]]
        u = h - P[:, 0]
        uk = self._pk_h[k] - P[:, 0]
        xy = self._pk_xy[k] + _gl(_plan_dir, uk, u, P[:, 2], P[:, 3], P[:, 1])
        psi = _plan_heading(u, P[:, 2], P[:, 3], P[:, 1])
        kappa = P[:, 3] * (1.0 - np.cos(_TWO_PI * u / P[:, 1]))
        return xy, psi, kappa

    def _vert_at(self, h: np.ndarray):
        j = np.clip(np.searchsorted(self._vert[:, 0], h, side="right") - 1, 0, len(self._vert) - 1)
        h0, length, z0, g1, dg = self._vert[j].T
        w = (h - h0) / length
        grade = g1 + dg * (w - np.sin(_TWO_PI * w) / _TWO_PI)
        grade_h = dg / length * (1.0 - np.cos(_TWO_PI * w))
        z = z0 + length * (g1 * w + dg * (w * w / 2.0 + (np.cos(_TWO_PI * w) - 1.0) / _TWO_PI**2))
        return z, grade, grade_h

    def _s_at(self, h: np.ndarray) -> np.ndarray:
        k = np.clip(np.searchsorted(self._vk_h, h, side="right") - 1, 0, len(self._vk_h) - 1)
        V = self._vert[self._vk_piece[k]]
        return self._vk_s[k] + _gl(
            _slope_factor, self._vk_h[k] - V[:, 0], h - V[:, 0], V[:, 3], V[:, 4], V[:, 1]
        )

    def h_of_s(self, s) -> np.ndarray:
        """Horizontal chainage (m) at inclined arc length(s) ``s`` (m), Newton on s(h)."""
        s = np.clip(np.atleast_1d(np.asarray(s, dtype=float)), 0.0, self.length)
        kh = np.append(self._vk_h, self.horizontal_length)
        h = np.interp(s, self._vk_s, kh)
        todo = np.arange(len(s))
        for _ in range(10):  # Newton on the points not yet converged
            hh = h[todo]
            _, g, _ = self._vert_at(hh)
            step = (self._s_at(hh) - s[todo]) / np.sqrt(1.0 + g * g)
            h[todo] = np.clip(hh - step, 0.0, self.horizontal_length)
            todo = todo[np.abs(step) > 1e-13]
            if not len(todo):
                break
        return h

    # --- public evaluation -------------------------------------------------------
    def evaluate(self, s) -> RouteState:
        """Position, tangent and their s-derivatives at inclined arc length(s) ``s`` (m)."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        if len(s) > 1 and np.all(s[1:] >= s[:-1]):
            # monotone in time: evaluate each distinct s once (the stops repeat it)
            new = np.concatenate([[True], s[1:] != s[:-1]])
            if not new.all():
                st = self.evaluate(s[new])
                idx = np.cumsum(new) - 1
                return RouteState(**{k: v[idx] for k, v in vars(st).items()})
        h = self.h_of_s(s)
        xy, psi, kappa = self._plan_at(h)
        z, g, g_h = self._vert_at(h)
        sigma = np.sqrt(1.0 + g * g)
        h_s = 1.0 / sigma
        h_ss = -g * g_h / sigma**4
        c, sn = np.cos(psi), np.sin(psi)
        dir_h = np.stack([c, sn, g], axis=-1)  # dr/dh
        ddir_h = np.stack([-kappa * sn, kappa * c, g_h], axis=-1)  # d²r/dh²
        return RouteState(
            s=s,
            h=h,
            r=np.column_stack([xy, z]),
            tangent=dir_h * h_s[:, None],
            dtangent=ddir_h * (h_s**2)[:, None] + dir_h * h_ss[:, None],
            heading=psi,
            heading_s=kappa * h_s,
            pitch=np.arctan(g),
            pitch_s=g_h / sigma**3,
            grade=g,
        )

    @property
    def elevation_difference(self) -> float:
        """End elevation minus start elevation (m)."""
        return float(self._vert_at(np.array([self.horizontal_length]))[0][0])

    def __repr__(self) -> str:
        return (
            f"Route({self.name!r}, {len(self.waypoints)} waypoints, length={self.length:.2f} m, "
            f"horizontal={self.horizontal_length:.2f} m, dz={self.elevation_difference:.2f} m)"
        )

    # --- loading ---------------------------------------------------------------
    @classmethod
    def from_toml(cls, path) -> Route:
        """Load a route file (see ``hal/routes/paper.toml`` for the format)."""
        path = Path(path)
        try:
            data = read_toml(path, "route file")
        except TomlFileError as e:
            raise RouteError(str(e)) from None
        return cls.from_dict(data, source=str(path))

    @classmethod
    def from_dict(cls, data: dict, source: str = "route") -> Route:
        known = {"name", "description", "bend_radius", "vertical_curve", "waypoint", "gnss"}
        for key in data:
            if key not in known:
                raise RouteError(f"{source}: {key}: unknown field (known: {sorted(known)})")
        name = data.get("name", Path(source).stem)
        if not isinstance(name, str):
            raise RouteError(f"{source}: name: expected a string, got {name!r}")
        bend = _number(data, "bend_radius", source, 15.0)
        vcurve = _number(data, "vertical_curve", source, 10.0)
        raw = data.get("waypoint")
        if not isinstance(raw, list) or not raw:
            raise RouteError(f"{source}: waypoint: expected an array of tables [[waypoint]]")
        wps = []
        for i, w in enumerate(raw):
            where = f"waypoint[{i}]"
            if not isinstance(w, dict):
                raise RouteError(f"{source}: {where}: expected a table with x, y, z")
            for key in w:
                if key not in {"x", "y", "z", "radius", "vertical_curve"}:
                    raise RouteError(f"{source}: {where}.{key}: unknown field")
            xyz = [_number(w, k, f"{source}: {where}", None, prefix=True) for k in "xyz"]
            wps.append(
                Waypoint(
                    *xyz,
                    radius=_number(w, "radius", f"{source}: {where}", None, True, optional=True),
                    vertical_curve=_number(
                        w, "vertical_curve", f"{source}: {where}", None, True, optional=True
                    ),
                )
            )
        return cls(
            wps,
            bend_radius=bend,
            vertical_curve=vcurve,
            name=name,
            gnss_outages=_outages(data.get("gnss", {}), source),
        )


def _outages(gnss, source: str) -> list[tuple[float, float]]:
    """``[gnss]`` of a route file: ``[[gnss.outage]]`` tables of ``start_m`` (distance
    along the route where the sky closes, m) and ``length_m`` (m)."""
    if not isinstance(gnss, dict):
        raise RouteError(f"{source}: gnss: expected a table ([[gnss.outage]] start_m, length_m)")
    for key in gnss:
        if key != "outage":
            raise RouteError(f"{source}: gnss.{key}: unknown field (known: ['outage'])")
    raw = gnss.get("outage", [])
    if not isinstance(raw, list):
        raise RouteError(f"{source}: gnss.outage: expected an array of tables [[gnss.outage]]")
    out = []
    for i, o in enumerate(raw):
        where = f"{source}: gnss.outage[{i}]"
        if not isinstance(o, dict):
            raise RouteError(f"{where}: expected a table with start_m, length_m")
        for key in o:
            if key not in ("start_m", "length_m", "name"):
                raise RouteError(f"{where}.{key}: unknown field")
        a = _number(o, "start_m", where, None, prefix=True)
        b = _number(o, "length_m", where, None, prefix=True)
        if a < 0 or b <= 0:
            raise RouteError(f"{where}: start_m >= 0 and length_m > 0, not {a:g}, {b:g}")
        out.append((a, b))
    return out


def _number(d, key, where, default, prefix=False, optional=False):
    label = f"{where}.{key}" if prefix else f"{where}: {key}"
    if key not in d:
        if default is None and not optional:
            raise RouteError(f"{label}: missing")
        return default
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise RouteError(f"{label}: expected a finite number, got {v!r}")
    return float(v)


def load_route(route="paper") -> Route:
    """A :class:`Route` from a built-in name (``hal/routes/<name>.toml``), a path
    to a TOML file, or a Route (returned as is)."""
    if isinstance(route, Route):
        return route
    text = str(route)
    if "/" not in text and "\\" not in text and not text.endswith(".toml"):
        path = ROUTES_DIR / f"{text}.toml"
        if not path.exists():
            names = sorted(p.stem for p in ROUTES_DIR.glob("*.toml"))
            raise RouteError(f"route {text!r}: no such built-in route (have: {names})")
        return Route.from_toml(path)
    return Route.from_toml(text)

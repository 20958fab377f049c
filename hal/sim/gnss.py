"""The simulated trailer's GNSS receiver: fixes of the antenna along the route's truth,
with a receiver's errors, its outages where the route's sky is closed, and its NMEA.

Errors per fix quality (:data:`GRADES`), on each horizontal axis: white noise and a slow
multipath bias, a first-order Gauss-Markov process (``tau`` s), so that the horizontal
1-sigma (the root of the north and east variances) is about 2 cm for RTK fixed and
1.5 m for a code fix; the vertical twice the horizontal per axis. The receiver reports
that 1-sigma (its GST), honestly. Velocity (Doppler): white noise per axis.

Outages: ``Route.gnss_outages`` ([[gnss.outage]] start_m, length_m of a route TOML, by
distance along the route) and any more given; inside one the receiver still talks,
without a fix (GGA quality 0, RMC status V), as a real one under a bridge does.

Time: the receiver's epochs fall on its own clock's grid (whole multiples of 1/rate of
UTC); ``utc0`` is the UTC of the survey's sample t = 0 (the fake board's, or a file's),
so a fix's board time is ``utc - utc0``. ``latency`` s after its epoch a fix is out of
the receiver (what :class:`NmeaPty` waits before writing it).

Frames as in ``hal.sim``: truth in Σ(XYZ) (X magnetic north, Y west, Z up, m from the
start); the antenna is the IMU's position plus ``C_b^f lever_arm`` (body x forward,
y left, z up); WGS84 through the origin's tangent plane (pymap3d, as
``daq.outputs.geodesy``) after turning magnetic north by the declination.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime

import numpy as np

from hal.gnss.fix import QUALITIES, GnssFix

GNSS_STREAM = 7  # the receiver's draws, apart from the sensors' and the road's
KNOTS_PER_MPS = 3600.0 / 1852.0
#: UTC of t = 0 when none is given: a fixed day, so runs repeat
DEFAULT_UTC0 = datetime(2024, 6, 1, 1, 0, 0, tzinfo=UTC).timestamp()
#: FAA mode of RMC and VTG per quality
_FAA = {"gps": "A", "dgps": "D", "rtk-float": "F", "rtk-fixed": "R"}


@dataclass(frozen=True)
class Grade:
    """One fix quality's errors: white and Gauss-Markov (``tau`` s) horizontal 1-sigma
    per axis, m; velocity 1-sigma per axis, m/s; satellites and HDOP reported."""

    white: float
    bias: float
    tau: float
    vel: float
    satellites: int = 14
    hdop: float = 0.8

    @property
    def sigma_h(self) -> float:
        """The horizontal 1-sigma (root of the two axes' variances), m."""
        return math.sqrt(2.0 * (self.white**2 + self.bias**2))


GRADES = {
    "rtk-fixed": Grade(white=0.010, bias=0.010, tau=30.0, vel=0.02),
    "rtk-float": Grade(white=0.05, bias=0.13, tau=60.0, vel=0.03),
    "dgps": Grade(white=0.2, bias=0.3, tau=120.0, vel=0.05),
    "gps": Grade(white=0.6, bias=0.85, tau=120.0, vel=0.08),
}
ALIASES = {"rtk": "rtk-fixed", "code": "gps", "float": "rtk-float"}


def grade_name(name: str) -> str:
    """A quality's name (``rtk`` and ``code`` are rtk-fixed and gps); ValueError naming
    the known ones otherwise."""
    n = ALIASES.get(name, name)
    if n not in GRADES:
        known = ", ".join([*GRADES, *ALIASES])
        raise ValueError(f"GNSS quality {name!r}: one of {known}")
    return n


@dataclass(frozen=True)
class SimFixes:
    """The receiver's epochs: ``t`` (n,) board time s, ``utc`` (n,), ``ok`` (n,) a fix
    (False: an outage), ``lat``, ``lon``, ``h``, ``v_ned`` (n,3) m/s, the reported
    ``sigma_h``, ``sigma_v`` (m), and the truth: ``antenna`` (n,3) Σ(XYZ) m, ``s`` (n,)
    distance along the route m."""

    quality: str
    t: np.ndarray
    utc: np.ndarray
    ok: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    h: np.ndarray
    v_ned: np.ndarray
    sigma_h: float
    sigma_v: float
    antenna: np.ndarray
    s: np.ndarray
    satellites: int
    hdop: float

    def __len__(self) -> int:
        return len(self.t)

    def fixes(self, device: str = "sim") -> list[GnssFix]:
        """The epochs with a fix, as records (``t`` set)."""
        _, status = QUALITIES[self.quality]
        return [
            GnssFix(
                utc=float(self.utc[k]),
                lat=float(self.lat[k]),
                lon=float(self.lon[k]),
                h=float(self.h[k]),
                sigma_h=self.sigma_h,
                sigma_v=self.sigma_v,
                vn=float(self.v_ned[k, 0]),
                ve=float(self.v_ned[k, 1]),
                vd=float(self.v_ned[k, 2]),
                sigma_vel=GRADES[self.quality].vel,
                mode=3,
                status=status,
                satellites=self.satellites,
                device=device,
                sigma_from="gst",
                t=float(self.t[k]),
            )
            for k in np.flatnonzero(self.ok)
        ]


def _truth(route, profile, earth, t):
    from hal.sim.gait import FootProfile
    from hal.sim.truth import compute_truth

    if isinstance(profile, FootProfile):
        return profile.truth(route, earth, t)
    return compute_truth(route, profile, earth, t)


def simulate_fixes(
    route,
    profile,
    earth,
    origin: tuple[float, float, float],
    declination: float = 0.0,
    quality: str = "rtk-fixed",
    rate_hz: float = 1.0,
    seed: int | None = 1,
    utc0: float = DEFAULT_UTC0,
    lever_arm: Sequence[float] = (0.0, 0.0, 0.0),
    duration: float | None = None,
    outages: Sequence[tuple[float, float]] = (),
) -> SimFixes:
    """The receiver's epochs over a simulated survey (``route``, ``profile``, ``earth``
    of ``hal.sim.SimChunks``), ``origin`` (lat deg, lon deg, h m) the start point on the
    Earth, ``declination`` (deg east) of the fixed frame's magnetic north; the receiver
    at ``rate_hz`` (1..10) of ``quality``; ``outages`` more (start, length) m along the
    route besides the route's own."""
    import pymap3d

    quality = grade_name(quality)
    if not 1.0 <= rate_hz <= 10.0:
        raise ValueError(f"rate_hz: a receiver gives 1 to 10 fixes a second, not {rate_hz:g}")
    g = GRADES[quality]
    end = profile.duration if duration is None else float(duration)
    j0, j1 = math.ceil(utc0 * rate_hz - 1e-9), math.floor((utc0 + end) * rate_hz + 1e-9)
    utc = np.arange(j0, j1 + 1) / rate_hz
    t = utc - utc0
    tr = _truth(route, profile, earth, t)
    ant = tr.r + np.einsum("nij,j->ni", tr.C, np.asarray(lever_arm, float))
    # the antenna's velocity: the body's plus omega x the lever arm (omega in the fixed
    # frame); at a trailer's turn rates a few mm/s, kept for honesty
    w_f = np.einsum("nij,nj->ni", tr.C, tr.w_eb_b)
    v = tr.v + np.cross(w_f, np.einsum("nij,j->ni", tr.C, np.asarray(lever_arm, float)))
    rng = np.random.default_rng([0 if seed is None else seed, GNSS_STREAM])
    n = len(t)
    dt = 1.0 / rate_hz
    phi = math.exp(-dt / g.tau)
    q = g.bias * math.sqrt(1.0 - phi * phi)
    bias = np.empty((n, 3))
    b = rng.normal(0.0, 1.0, 3) * g.bias * np.array([1.0, 1.0, 2.0])
    drive = rng.normal(0.0, 1.0, (n, 3)) * q * np.array([1.0, 1.0, 2.0])
    for k in range(n):
        bias[k] = b
        b = phi * b + drive[k]
    white = rng.normal(0.0, 1.0, (n, 3)) * g.white * np.array([1.0, 1.0, 2.0])
    meas = ant + bias + white
    vel = v + rng.normal(0.0, g.vel, (n, 3))
    # Σ(XYZ) -> ENU by the declination (as daq.outputs.geodesy.local_to_enu)
    d = math.radians(declination)
    sd, cd = math.sin(d), math.cos(d)

    def enu(p):
        return np.column_stack([p[:, 0] * sd - p[:, 1] * cd, p[:, 0] * cd + p[:, 1] * sd, p[:, 2]])

    e = enu(meas)
    lat, lon, h = pymap3d.enu2geodetic(e[:, 0], e[:, 1], e[:, 2], *origin, deg=True)
    ve = enu(vel)
    v_ned = np.column_stack([ve[:, 1], ve[:, 0], -ve[:, 2]])
    ok = np.ones(n, bool)
    for a, length in (*route.gnss_outages, *outages):
        ok &= ~((tr.s >= a) & (tr.s < a + length))
    # the vertical: twice a horizontal axis's 1-sigma (sigma_h / sqrt 2)
    sigma_v = math.sqrt(2.0) * g.sigma_h
    return SimFixes(
        quality,
        t,
        utc,
        ok,
        np.asarray(lat),
        np.asarray(lon),
        np.asarray(h),
        v_ned,
        g.sigma_h,
        sigma_v,
        ant,
        tr.s,
        g.satellites,
        g.hdop,
    )


# ---------------------------------------------------------------------------- NMEA
def checksum(body: str) -> str:
    c = 0
    for b in body.encode("ascii"):
        c ^= b
    return f"{c:02X}"


def _sentence(body: str) -> str:
    return f"${body}*{checksum(body)}"


def _angle(value: float, deg_digits: int, hemis: str) -> tuple[str, str]:
    units = round(abs(value) * 60.0 * 10_000_000)  # 1e-7 minute: 0.2 mm
    deg, rem = divmod(units, 600_000_000)
    mins, frac = divmod(rem, 10_000_000)
    return f"{deg:0{deg_digits}d}{mins:02d}.{frac:07d}", hemis[0 if value >= 0 else 1]


def epoch_sentences(sim: SimFixes, k: int, talker: str = "GN") -> list[str]:
    """The sentences of epoch ``k``: GGA, RMC, GST and VTG with a fix, GGA, RMC, GSA
    (mode 1) and VTG without one (an outage); times to 1/100 s, the ellipsoidal height as GGA's
    altitude with geoid separation 0 (as insd's own NMEA)."""
    cs = round(float(sim.utc[k]) * 100.0)
    u = datetime.fromtimestamp(cs // 100, UTC)
    hms = f"{u:%H%M%S}.{cs % 100:02d}"
    date = f"{u:%d%m%y}"
    gga_q, _ = QUALITIES[sim.quality]
    faa = _FAA[sim.quality]
    if not sim.ok[k]:  # four sentences too, so a log paced by sentences keeps time
        return [
            _sentence(f"{talker}GGA,{hms},,,,,0,00,,,M,,M,,"),
            _sentence(f"{talker}RMC,{hms},V,,,,,,,{date},,,N"),
            _sentence(f"{talker}GSA,A,1,,,,,,,,,,,,,,,"),
            _sentence(f"{talker}VTG,,T,,M,,N,,K,N"),
        ]
    lat, ns = _angle(float(sim.lat[k]), 2, "NS")
    lon, ew = _angle(float(sim.lon[k]), 3, "EW")
    vn, ve = float(sim.v_ned[k, 0]), float(sim.v_ned[k, 1])
    speed = math.hypot(vn, ve)
    course = math.degrees(math.atan2(ve, vn)) % 360.0
    axis = sim.sigma_h / math.sqrt(2.0)
    dgps = ",1.0,0000" if gga_q in (2, 4, 5) else ",,"
    return [
        _sentence(
            f"{talker}GGA,{hms},{lat},{ns},{lon},{ew},{gga_q},{sim.satellites:02d},"
            f"{sim.hdop:.1f},{float(sim.h[k]):.4f},M,0.0,M{dgps}"
        ),
        _sentence(
            f"{talker}RMC,{hms},A,{lat},{ns},{lon},{ew},{speed * KNOTS_PER_MPS:.3f},"
            f"{course:.2f},{date},,,{faa}"
        ),
        _sentence(
            f"{talker}GST,{hms},,{axis:.4f},{axis:.4f},0.0,{axis:.4f},{axis:.4f},{sim.sigma_v:.4f}"
        ),
        _sentence(
            f"{talker}VTG,{course:.2f},T,,M,{speed * KNOTS_PER_MPS:.3f},N,{speed * 3.6:.3f},K,{faa}"
        ),
    ]


def nmea_epochs(sim: SimFixes, talker: str = "GN") -> Iterator[tuple[float, list[str]]]:
    """(UTC, sentences) of every epoch, in order."""
    for k in range(len(sim)):
        yield float(sim.utc[k]), epoch_sentences(sim, k, talker)


def write_nmea_log(path, sim: SimFixes, talker: str = "GN") -> int:
    """The receiver's log (CR LF lines, a ``#Date:`` comment first as gpsfake takes
    it); returns the epochs written."""
    n = 0
    with open(path, "w", newline="") as f:
        if len(sim):
            f.write(f"#Date: {datetime.fromtimestamp(float(sim.utc[0]), UTC):%Y-%m-%d}\r\n")
        for _, lines in nmea_epochs(sim, talker):
            f.write("".join(line + "\r\n" for line in lines))
            n += 1
    return n


def write_fixes_csv(path, sim: SimFixes) -> int:
    """The fixes as ``insd replay --gnss`` reads them (t on the samples' timebase, utc,
    lat, lon, h, sigma_h, sigma_v, vn, ve, vd, quality, satellites) with the antenna's
    truth (x_true, y_true, z_true); returns the fixes written."""
    rows = sim.fixes()
    with open(path, "w") as f:
        f.write(
            "t,utc,lat,lon,h,sigma_h,sigma_v,vn,ve,vd,quality,satellites,x_true,y_true,z_true\n"
        )
        for k, fx in zip(np.flatnonzero(sim.ok), rows, strict=True):
            x, y, z = (float(c) for c in sim.antenna[k])
            f.write(
                f"{fx.t!r},{fx.utc!r},{fx.lat!r},{fx.lon!r},{fx.h!r},{fx.sigma_h!r},"
                f"{fx.sigma_v!r},{fx.vn!r},{fx.ve!r},{fx.vd!r},{sim.quality},"
                f"{fx.satellites},{x!r},{y!r},{z!r}\n"
            )
    return len(rows)


class NmeaPty:
    """The receiver on a pseudo-terminal, as a USB receiver is to gpsd: each epoch's
    sentences written ``latency`` s after its UTC by the host's clock (a thread), to the
    pty behind ``link`` (``hal.pty.PtyPair``). Epochs already past at the start are
    skipped. ``pty``: a pair opened before (the port there before the epochs are known;
    ``link`` then unused). ``start()``, ``stop()``; ``written`` epochs so far."""

    def __init__(
        self,
        sim: SimFixes,
        link: str | None = None,
        latency: float = 0.05,
        talker: str = "GN",
        clock=time.time,
        pty=None,
    ):
        from hal.pty import PtyPair

        self.sim, self.latency, self.talker, self.clock = sim, float(latency), talker, clock
        self.pty = pty if pty is not None else PtyPair(link)
        self.written = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="gnss-pty", daemon=True)

    @property
    def path(self) -> str:
        return self.pty.path

    def start(self) -> NmeaPty:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.pty.close()

    def _run(self) -> None:
        for utc, lines in nmea_epochs(self.sim, self.talker):
            due = utc + self.latency
            wait = due - self.clock()
            if wait < -1.0:
                continue  # long past
            if wait > 0 and self._stop.wait(wait):
                return
            if self._stop.is_set():
                return
            self.pty.write("".join(line + "\r\n" for line in lines).encode("ascii"), 0.5)
            self.written += 1

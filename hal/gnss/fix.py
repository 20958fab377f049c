"""One GNSS fix as insd keeps it: a plain record, whatever it came from (gpsd, an NMEA
receiver, a file, the simulator's receiver).

Units and frames: ``utc`` Unix s of the receiver's epoch (its own time, never when the
fix arrived); ``lat``, ``lon`` WGS84 deg; ``h`` height above the WGS84 ellipsoid, m (NaN
for a 2-D fix); ``sigma_h`` 1-sigma horizontal, m, the root of the north and east
variances (as insd's own outputs give it); ``sigma_v`` 1-sigma vertical, m; ``vn``,
``ve``, ``vd`` velocity north, east, down, m/s (NaN where the fix has none);
``sigma_vel`` 1-sigma of each velocity component, m/s (NaN: unknown). ``arrival`` the
host's CLOCK_MONOTONIC when the fix was complete (s; NaN for a file's fix); ``t`` the
fix's time on the board's sample timebase (s), placed by the daemon (``daq.daemon.gnss``)
or given by a file.

Quality: ``mode`` 2 or 3 (gpsd's TPV mode: a 2-D or 3-D fix) and ``status`` in gpsd's
numbering (:data:`STATUS`), ``satellites`` used (-1: not reported), ``sigma_from``
where the sigmas came from (``"gst"``, ``"eph"``, ``"file"``, ``"floor"``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace

NAN = math.nan

#: gpsd's TPV ``status`` (3.22), which the NMEA reader uses too
STATUS = {
    0: "unknown",
    1: "gps",
    2: "dgps",
    3: "rtk-fixed",
    4: "rtk-float",
    5: "dead-reckoning",
    6: "gnss+dr",
    7: "time",
    8: "simulated",
    9: "p(y)",
}
#: statuses that are no measured position: dead reckoning (a receiver's own, or insd's
#: sentences read back: GGA quality 6 is gpsd's status 5), a timing receiver's surveyed
#: position, a receiver's simulator mode
NOT_A_FIX = frozenset({5, 6, 7, 8})
#: NMEA GGA quality -> gpsd status (as gpsd's NMEA driver maps it)
GGA_QUALITY = {1: 1, 2: 2, 3: 9, 4: 3, 5: 4, 6: 5, 7: 7, 8: 8}
#: quality names for the command line and the simulator, -> (GGA quality, gpsd status)
QUALITIES = {"gps": (1, 1), "dgps": (2, 2), "rtk-float": (5, 4), "rtk-fixed": (4, 3)}


def is_real(mode, status) -> bool:
    """Whether a report is a measured position: a 2-D or 3-D fix, not dead reckoning."""
    return mode in (2, 3) and (status is None or status not in NOT_A_FIX)


@dataclass(frozen=True)
class GnssFix:
    """A fix (see the module docstring for units and frames)."""

    utc: float
    lat: float
    lon: float
    h: float = NAN
    sigma_h: float = NAN
    sigma_v: float = NAN
    vn: float = NAN
    ve: float = NAN
    vd: float = NAN
    sigma_vel: float = NAN
    mode: int = 3
    status: int = 1
    satellites: int = -1
    device: str = ""
    sigma_from: str = ""
    arrival: float = NAN
    t: float = NAN

    @property
    def quality(self) -> str:
        return STATUS.get(self.status, str(self.status))

    @property
    def has_velocity(self) -> bool:
        return math.isfinite(self.vn) and math.isfinite(self.ve)

    def floored(self, floor: float) -> GnssFix:
        """The sigmas at least ``floor`` (m); a missing one (NaN) becomes the floor, or
        for a 3-D fix without a vertical sigma twice the horizontal (a receiver's
        vertical is rarely better)."""
        sh = self.sigma_h if math.isfinite(self.sigma_h) else NAN
        sv = self.sigma_v if math.isfinite(self.sigma_v) else NAN
        how = self.sigma_from
        if not math.isfinite(sh):
            sh, how = floor, "floor"
        if not math.isfinite(sv) and math.isfinite(self.h):
            sv = 2.0 * sh
        return replace(
            self,
            sigma_h=max(sh, floor),
            sigma_v=max(sv, floor) if math.isfinite(sv) else NAN,
            sigma_from=how,
        )

    def with_(self, **kw) -> GnssFix:
        return replace(self, **kw)

    # -- the recording's JSON: NaN as null -------------------------------------------
    def to_json(self) -> dict:
        return {
            k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in asdict(self).items()
        }

    @classmethod
    def from_json(cls, d: dict) -> GnssFix:
        """The fix of a recording's record; ValueError when it is none."""
        kw = {}
        for f in fields(cls):
            if f.name not in d:
                if f.name in ("utc", "lat", "lon"):
                    raise ValueError(f"a fix needs {f.name}")
                continue
            v = d[f.name]
            if f.type == "float":
                v = NAN if v is None else float(v)
            elif f.type == "int":
                if isinstance(v, bool) or not isinstance(v, int):
                    raise ValueError(f"{f.name}: {v!r} is not an integer")
            elif not isinstance(v, str):
                raise ValueError(f"{f.name}: {v!r} is not a string")
            kw[f.name] = v
        return cls(**kw)


FIX_KEYS = frozenset(f.name for f in fields(GnssFix))

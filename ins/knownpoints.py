"""Control points: stops whose coordinates are known.

A table of points (parsed TOML, no file access here), each with fixed-frame
coordinates, or WGS84 geodetic ones, and a 1-sigma:

    [points.BM1]
    north = 12.30      # X, m
    west = -4.10       # Y, m
    up = 0.85          # Z, m
    sigma = 0.005      # m (optional, default 0.005)

    [points.GCP7]
    latitude = 35.700112   # deg WGS84
    longitude = 139.700051 # deg east
    height = 40.85         # m above the ellipsoid
    sigma = 0.01

A geodetic point's fixed-frame ``r`` is NaN until placed by the survey's origin
(``daq.config.localize_points``, through ``daq.outputs.geodesy``: this package does no
geodesy of the map). ``SmootherNavigator.known_point(p.r, p.sigma)`` (or
``run_survey(known_points=[(t, p.r, p.sigma)])``) makes it a position update at the
next epoch at rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DEFAULT_SIGMA = 0.005  # m
#: a table's point column names a loop closure so: "same:3", this stop is stop 3's place
SAME_PREFIX = "same:"


@dataclass(frozen=True)
class SameAs:
    """A loop closure: the platform stands where it stood at stop ``stop`` (1, 2, ...:
    the stay after segment ``stop``), its coordinates not known, only that they are
    that stop's."""

    stop: int


def parse_same(name: str) -> SameAs | None:
    """``same:N`` as a :class:`SameAs`, None for any other name; ValueError for a
    ``same:`` that is not followed by a stop number."""
    if not name.startswith(SAME_PREFIX):
        return None
    text = name[len(SAME_PREFIX) :].strip()
    if not text.isdigit() or int(text) < 1:
        raise ValueError(f"{name!r}: a loop closure names a stop by its number, 'same:3'")
    return SameAs(int(text))


class KnownPointRefused(ValueError):
    """A known point too far from the estimate for their covariances (a blunder: a wrong
    name, a typo): not applied. The message gives the figures and the test; the
    navigator has noted it among its problems."""


@dataclass(frozen=True)
class KnownPoint:
    name: str
    r: np.ndarray  # (3,) m, fixed frame (X north, Y west, Z up); NaN: not placed yet
    sigma: float = DEFAULT_SIGMA  # m
    geodetic: tuple[float, float, float] | None = None  # (lat deg, lon deg, h m) WGS84

    @property
    def placed(self) -> bool:
        """Whether the fixed-frame coordinates are known."""
        return bool(np.all(np.isfinite(self.r)))


def parse_known_points(table: dict) -> dict[str, KnownPoint]:
    """Points from a parsed TOML table ``{"points": {name: {...}}}``: north, west, up
    (m) or latitude, longitude, height (WGS84 deg, m), and sigma (m); ValueError naming
    the point and the field that is wrong."""
    out = {}
    local, geo = ("north", "west", "up"), ("latitude", "longitude", "height")
    for name, p in (table.get("points") or {}).items():
        if not isinstance(p, dict):
            raise ValueError(f"known point {name!r}: a table of coordinates, not {p!r}")
        has_local, has_geo = any(k in p for k in local), any(k in p for k in geo)
        if has_local and has_geo:
            raise ValueError(
                f"known point {name!r}: give north, west, up or latitude, "
                "longitude, height, not both"
            )
        keys = geo if has_geo else local
        unknown = set(p) - set(keys) - {"sigma"}
        if unknown:
            raise ValueError(f"known point {name!r}: unknown field {', '.join(sorted(unknown))}")
        try:
            v = np.array([float(p[k]) for k in keys])
            sigma = float(p.get("sigma", DEFAULT_SIGMA))
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(
                f"known point {name!r}: needs numbers {', '.join(keys)} ({e})"
            ) from None
        if not (np.all(np.isfinite(v)) and sigma > 0):
            raise ValueError(f"known point {name!r}: coordinates must be finite and sigma > 0")
        if has_geo:
            if not (-90 <= v[0] <= 90 and -180 <= v[1] <= 180):
                raise ValueError(
                    f"known point {name!r}: latitude must be in [-90, 90] and "
                    "longitude in [-180, 180]"
                )
            out[name] = KnownPoint(name, np.full(3, np.nan), sigma, (v[0], v[1], v[2]))
        else:
            out[name] = KnownPoint(name, v, sigma)
    return out

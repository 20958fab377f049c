"""Control points: stops whose coordinates are known.

A table of points (parsed TOML, no file access here), each with fixed-frame
coordinates and a 1-sigma:

    [points.BM1]
    north = 12.30      # X, m
    west = -4.10       # Y, m
    up = 0.85          # Z, m
    sigma = 0.005      # m (optional, default 0.005)

``SmootherNavigator.known_point(p.r, p.sigma)`` (or ``run_survey(known_points=``
``[(t, p.r, p.sigma)])``) makes it a position update at the next epoch at rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class KnownPoint:
    name: str
    r: np.ndarray  # (3,) m, fixed frame (X north, Y west, Z up)
    sigma: float = 0.005  # m


def parse_known_points(table: dict) -> dict[str, KnownPoint]:
    """Points from a parsed TOML table ``{"points": {name: {north, west, up, sigma}}}``;
    ValueError naming the point and field that is wrong."""
    out = {}
    for name, p in (table.get("points") or {}).items():
        try:
            r = np.array([float(p["north"]), float(p["west"]), float(p["up"])])
            sigma = float(p.get("sigma", 0.005))
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"known point {name!r}: needs numbers north, west, up ({e})") from None
        if not (np.all(np.isfinite(r)) and sigma > 0):
            raise ValueError(f"known point {name!r}: coordinates must be finite and sigma > 0")
        out[name] = KnownPoint(name, r, sigma)
    return out

"""A small surveyed trajectory for the export and report tests: three segments of a
trailer rolling stop-and-go up a slope from a Tokyo origin, with growing 1-sigma, a
stretch of invalid samples, the stops and two known points."""

from __future__ import annotations

import math
from datetime import UTC, datetime

import numpy as np

from daq.outputs.export import Track
from daq.outputs.geodesy import Origin

ORIGIN = Origin(latitude=35.7, longitude=139.7, height=40.0, declination=-7.5, grid="EPSG:6677")
UTC0 = datetime(2024, 7, 1, 3, 0, 0, tzinfo=UTC).timestamp()


def make_track(rate_hz: float = 10.0, origin: Origin | None = ORIGIN) -> Track:
    legs = [(0.0, 30.0), (30.0, 90.0), (90.0, 60.0)]  # magnetic bearing (deg), length (m)
    t, xyz, seg, sh, sv = [], [], [], [], []
    p, clock = np.zeros(3), 5.0  # 5 s of alignment before the first go
    stops = []
    for k, (bearing, length) in enumerate(legs):
        n = int(length / 1.4 * rate_hz)
        b = math.radians(bearing)
        step = np.array([math.cos(b), -math.sin(b), 0.03]) * 1.4 / rate_hz  # Y is west
        for i in range(n):
            p = p + step
            t.append(clock)
            xyz.append(p.copy())
            seg.append(k)
            sh.append(0.01 + 0.002 * i / rate_hz)  # grows while rolling
            sv.append(0.005 + 0.0005 * i / rate_hz)
            clock += 1.0 / rate_hz
        stops.append((k, clock - 1.0 / rate_hz, p.copy()))
        clock += 5.0  # the stay
    t, xyz = np.array(t), np.array(xyz)
    valid = np.ones(t.size, bool)
    valid[40:45] = False  # a gap: flagged, not drawn
    known = [
        ("BM1", stops[0][1], stops[0][2] + [0.012, -0.020, 0.004], stops[0][2]),
        ("BM2", stops[2][1], stops[2][2] + [-0.050, 0.030, -0.010], stops[2][2]),
    ]
    return Track(
        t=t,
        utc=UTC0 + t,
        xyz=xyz,
        sigma_h=np.array(sh),
        sigma_v=np.array(sv),
        segment=np.array(seg),
        valid=valid,
        stops=stops,
        known_points=known,
        origin=origin,
        meta={
            "instrument": {"accelerometer": "JA-5V", "gyro": "JG-35FD FOG", "rate_hz": 500},
            "settings": {
                "strategy": "smoother",
                "bias_correction": True,
                "bias_window_s": 1.0,
                "declination_deg": -7.5,
            },
        },
    )

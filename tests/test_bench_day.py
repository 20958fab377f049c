"""insd bench day on a short route: every command run in a process of its own, each
with its own peak memory (not the bench's), and the exported files readable."""

from __future__ import annotations

import json

import geojson
import gpxpy
import numpy as np

from daq.bench.benchmarks import bench_day

ROUTE = """
name = "short"
description = "25 m north, two stops"
[[waypoint]]
x = 0.0
y = 0.0
z = 0.0
[[waypoint]]
x = 25.0
y = 0.0
z = 0.0
"""


def test_bench_day_runs_each_command_alone_with_its_own_peak(tmp_path):
    route = tmp_path / "short.toml"
    route.write_text(ROUTE)
    work = tmp_path / "work"
    work.mkdir()
    # the bench holds 400 MB of its own: a child's figure must not be the parent's
    ballast = np.ones(50_000_000)
    out = bench_day(str(route), work)
    assert ballast.sum() == 50_000_000
    runs = out["runs"]
    assert list(runs) == [
        "simulate --out (stop-and-go)",
        "replay (stop-and-go)",
        "replay (smoother)",
        "export GeoJSON (smoother)",
        "export GPX (smoother)",
        "export KML (smoother)",
    ]
    for name, r in runs.items():
        assert r["seconds"] > 0, name
        assert 20 < r["peak_rss_mb"] < 300, (name, r["peak_rss_mb"])
    assert 20_000 < out["samples"] < 40_000  # 25 m at 1.4 m/s, the stops, the alignment
    fc = geojson.loads((work / "day.geojson").read_text())
    assert fc.is_valid and fc["features"][0]["geometry"]["type"] == "LineString"
    gpx = gpxpy.parse((work / "day.gpx").read_text())
    assert sum(len(s.points) for s in gpx.tracks[0].segments) > 100
    assert (work / "day.kml").read_text().count("<Placemark") >= 2
    json.dumps(out)  # plain figures

"""daq.outputs.export: each format read back by a real parser (geojson, gpxpy, ElementTree on
KML, the csv module) and its coordinates checked against daq.outputs.geodesy."""

from __future__ import annotations

import csv
import json
import math
import xml.etree.ElementTree as ET
from datetime import UTC, datetime

import geojson
import gpxpy
import numpy as np
import pytest

from daq.outputs.export import CSV_COLUMNS, ExportError, Track, read_csv, write
from daq.outputs.geodesy import local_to_geodetic, local_to_grid
from tests.survey_track import ORIGIN, make_track

KML = "{http://www.opengis.net/kml/2.2}"


@pytest.fixture(scope="module")
def track() -> Track:
    return make_track()


def expected_geodetic(track: Track):
    ok = track.usable()
    lat, lon, h = local_to_geodetic(track.xyz[ok], ORIGIN)
    return ok, lat, lon, h


def read_geojson(path):
    """Validity by the geojson library; values by plain JSON (geojson.loads rounds
    coordinates to its default six decimals, 11 cm, as it builds its objects)."""
    text = path.read_text()
    obj = geojson.loads(text)
    assert obj.is_valid, obj.errors()
    return json.loads(text)


def test_geojson_is_valid_rfc7946_with_lon_lat_order(track, tmp_path):
    fc = read_geojson(write(track, "geojson", tmp_path / "s.geojson"))
    assert fc["type"] == "FeatureCollection"
    line = fc["features"][0]
    assert line["geometry"]["type"] == "LineString"
    coords = np.array(line["geometry"]["coordinates"])
    ok, lat, lon, h = expected_geodetic(track)
    assert coords.shape == (ok.sum(), 3) and ok.sum() == len(track) - 5  # the gap is out
    np.testing.assert_allclose(coords[:, 0], lon, rtol=0, atol=1e-9)  # longitude first
    np.testing.assert_allclose(coords[:, 1], lat, rtol=0, atol=1e-9)
    np.testing.assert_allclose(coords[:, 2], h, rtol=0, atol=1e-9)
    p = line["properties"]
    assert p["kind"] == "trajectory" and p["segments"] == 3 and p["samples"] == len(track)
    assert p["horizontal_length_m"] == pytest.approx(180.0, abs=0.5)  # 30 + 90 + 60 m
    assert p["utc_start"] == "2024-07-01T03:00:05.000Z"
    assert p["meta"]["instrument"]["gyro"] == "JG-35FD FOG"


def test_geojson_stops_and_known_points_with_residuals(track, tmp_path):
    fc = read_geojson(write(track, "geojson", tmp_path / "s.geojson"))
    stops = [f for f in fc["features"] if f["properties"]["kind"] == "stop"]
    known = [f for f in fc["features"] if f["properties"]["kind"] == "known_point"]
    assert len(stops) == 3 and [f["properties"]["segment"] for f in stops] == [0, 1, 2]
    for f, (_, _, p) in zip(stops, track.stops, strict=True):
        lat, lon, h = local_to_geodetic(p, ORIGIN)
        assert f["geometry"]["coordinates"] == pytest.approx([lon[0], lat[0], h[0]], abs=1e-9)
    bm1, bm2 = (f["properties"] for f in known)
    assert bm1["name"] == "BM1"
    # residual = estimated - known; BM1 was placed 12 mm north, 20 mm east, 4 mm up
    assert bm1["residual_north_m"] == pytest.approx(-0.012)
    assert bm1["residual_west_m"] == pytest.approx(0.020)
    assert bm1["residual_up_m"] == pytest.approx(-0.004)
    assert bm1["residual_horizontal_m"] == pytest.approx(math.hypot(0.012, 0.020))
    assert bm2["residual_vertical_m"] == pytest.approx(0.010)
    lat, lon, _ = local_to_geodetic(track.known_points[1][2], ORIGIN)  # at the known mark
    assert known[1]["geometry"]["coordinates"][:2] == pytest.approx([lon[0], lat[0]], abs=1e-9)


def test_gpx_track_segments_times_and_waypoints(track, tmp_path):
    gpx = gpxpy.parse(write(track, "gpx", tmp_path / "s.gpx").read_text())
    assert len(gpx.tracks) == 1 and len(gpx.tracks[0].segments) == 3
    pts = [p for s in gpx.tracks[0].segments for p in s.points]
    ok, lat, lon, h = expected_geodetic(track)
    assert len(pts) == ok.sum()
    np.testing.assert_allclose([p.latitude for p in pts], lat, rtol=0, atol=1e-9)
    np.testing.assert_allclose([p.longitude for p in pts], lon, rtol=0, atol=1e-9)
    np.testing.assert_allclose([p.elevation for p in pts], h, rtol=0, atol=1e-6)
    times = np.array([p.time.timestamp() for p in pts])
    np.testing.assert_allclose(times, track.utc[ok], rtol=0, atol=1e-3)
    assert pts[0].time == datetime(2024, 7, 1, 3, 0, 5, tzinfo=UTC)
    names = [w.name for w in gpx.waypoints]
    assert names == ["stop 1", "stop 2", "stop 3", "BM1", "BM2"]
    assert "N -0.012" in gpx.waypoints[3].description


def test_kml_parses_and_holds_the_line_and_points(track, tmp_path):
    root = ET.parse(write(track, "kml", tmp_path / "s.kml")).getroot()
    assert root.tag == f"{KML}kml"
    text = root.find(f".//{KML}LineString/{KML}coordinates").text
    coords = np.array([[float(v) for v in c.split(",")] for c in text.split()])
    ok, lat, lon, h = expected_geodetic(track)
    np.testing.assert_allclose(coords[:, 0], lon, rtol=0, atol=1e-9)
    np.testing.assert_allclose(coords[:, 1], lat, rtol=0, atol=1e-9)
    np.testing.assert_allclose(coords[:, 2], h, rtol=0, atol=1e-6)
    names = [p.find(f"{KML}name").text for p in root.iter(f"{KML}Placemark")]
    assert names == ["trajectory", "stop 1", "stop 2", "stop 3", "BM1", "BM2"]
    folders = [f.find(f"{KML}name").text for f in root.iter(f"{KML}Folder")]
    assert folders == ["stops", "known points"]


def test_csv_columns_and_values(track, tmp_path):
    path = write(track, "csv", tmp_path / "s.csv")
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == [c[0] for c in CSV_COLUMNS]
    assert len(rows) == len(track)
    lat, lon, h = local_to_geodetic(track.xyz, ORIGIN)
    e, n = local_to_grid(track.xyz, ORIGIN)
    for i in (0, 41, len(track) - 1):
        r = rows[i]
        assert float(r["t"]) == pytest.approx(track.t[i], abs=1e-6)
        assert float(r["utc"]) == pytest.approx(track.utc[i], abs=1e-4)
        assert float(r["northing"]) == pytest.approx(track.xyz[i, 0], abs=1e-4)
        assert float(r["westing"]) == pytest.approx(track.xyz[i, 1], abs=1e-4)
        assert float(r["elevation"]) == pytest.approx(track.xyz[i, 2], abs=1e-4)
        assert float(r["lat"]) == pytest.approx(lat[i], abs=1e-9)
        assert float(r["lon"]) == pytest.approx(lon[i], abs=1e-9)
        assert float(r["h"]) == pytest.approx(h[i], abs=1e-4)
        assert float(r["grid_easting"]) == pytest.approx(e[i], abs=1e-4)
        assert float(r["grid_northing"]) == pytest.approx(n[i], abs=1e-4)
        assert int(r["segment"]) == track.segment[i]
        assert r["valid"] == ("1" if track.valid[i] else "0")
    assert rows[41]["valid"] == "0"


def test_csv_without_an_origin_leaves_the_geodetic_cells_empty(tmp_path):
    track = make_track(origin=None)
    track.sigma_v[:3] = np.nan
    with open(write(track, "csv", tmp_path / "s.csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    assert all(r["lat"] == r["lon"] == r["h"] == r["grid_easting"] == "" for r in rows)
    assert rows[0]["sigma_v"] == "" and rows[3]["sigma_v"] != ""
    assert float(rows[5]["northing"]) == pytest.approx(track.xyz[5, 0], abs=1e-4)


def test_csv_reads_back_into_the_same_track(track, tmp_path):
    back = read_csv(write(track, "csv", tmp_path / "s.csv"), origin=ORIGIN)
    np.testing.assert_allclose(back.xyz, track.xyz, rtol=0, atol=1e-4)
    np.testing.assert_allclose(back.t, track.t, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(back.segment, track.segment)
    np.testing.assert_array_equal(back.valid, track.valid)
    (tmp_path / "other.csv").write_text("t,x,y\n1,2,3\n")
    with pytest.raises(ExportError, match="not an insd trajectory CSV"):
        read_csv(tmp_path / "other.csv")


@pytest.mark.parametrize("fmt", ["geojson", "gpx", "kml"])
def test_geodetic_formats_need_an_origin(fmt, tmp_path):
    with pytest.raises(ExportError, match="needs the survey's origin"):
        write(make_track(origin=None), fmt, tmp_path / "x")
    assert not (tmp_path / "x").exists()


def test_unknown_format_and_bad_shapes_are_named():
    with pytest.raises(ExportError, match="format: 'shp'"):
        write(make_track(), "shp", "x.shp")
    with pytest.raises(ValueError, match="sigma_h"):
        Track(t=[0.0, 1.0], xyz=np.zeros((2, 3)), sigma_h=[0.1])
    with pytest.raises(ValueError, match="xyz"):
        Track(t=[0.0, 1.0], xyz=np.zeros((3, 3)))


def test_thin_keeps_the_rate_and_each_segments_ends(track):
    thin = track.thin(1.0)
    assert len(thin) < len(track) / 5
    assert np.all(np.diff(thin.t) > 0)
    for s in np.unique(track.segment):
        assert track.t[track.segment == s][-1] in thin.t
    assert len(thin.stops) == len(track.stops) and len(thin.known_points) == 2


@pytest.mark.parametrize("fmt", ["geojson", "gpx", "kml"])
def test_geodetic_writers_give_the_librarys_document_of_the_whole_track(
    fmt, track, tmp_path, monkeypatch
):
    """The line's points are written a bulk at a time (here 7, so every join is
    crossed); the file is the one the library makes of the whole track at once."""
    import simplekml

    monkeypatch.setattr("daq.outputs.export._BULK", 7)
    text = write(track, fmt, tmp_path / f"s.{fmt}").read_text()
    ok, lat, lon, h = expected_geodetic(track)
    if fmt == "geojson":
        doc = json.loads(text)
        coords = np.column_stack([lon, lat, h]).tolist()
        doc["features"][0]["geometry"] = geojson.LineString(coords, precision=9)
        assert text == geojson.dumps(doc, allow_nan=False) + "\n"
    elif fmt == "gpx":
        gpx = gpxpy.parse(text)  # every point rendered again by gpxpy, whole
        assert [len(s.points) for s in gpx.tracks[0].segments] == [
            int((ok & (track.segment == k)).sum()) for k in range(3)
        ]
        assert text == gpx.to_xml(version="1.1")
    else:
        line = simplekml.Kml().newlinestring(coords=list(zip(lon, lat, h, strict=True)))
        assert text.count(f"<coordinates>{line.coords}</coordinates>") == 1
        assert "999.0" not in text  # no placeholder left

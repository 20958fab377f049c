"""daq.outputs.report: the files are there, the HTML stands alone and embeds the very PNGs, the
figures draw on true-north axes with labelled units and legends, the tables hold the
numbers computed here from the track's own definition."""

from __future__ import annotations

import base64
import math
import re
from html.parser import HTMLParser

import numpy as np
import pytest
from matplotlib.image import imread

from daq.cli import main
from daq.outputs.geodesy import local_to_geodetic, local_to_grid, plan_axes
from daq.outputs.report import FIGURES, _exaggeration, tables, write_report
from tests.survey_track import ORIGIN, make_track


class _Doc(HTMLParser):
    """Tables (rows of cell texts, per table), image sources and every attribute value."""

    def __init__(self):
        super().__init__()
        self.tables, self.images, self.attrs, self.tags = [], [], [], []
        self._cell = None

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        self.attrs.extend(v or "" for _, v in attrs)
        if tag == "table":
            self.tables.append([])
        elif tag == "tr":
            self.tables[-1].append([])
        elif tag in ("td", "th"):
            self._cell = ""
        elif tag == "img":
            self.images.append(dict(attrs)["src"])

    def handle_endtag(self, tag):
        if tag in ("td", "th"):
            self.tables[-1][-1].append(self._cell)
            self._cell = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell += data


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    track = make_track()
    out = tmp_path_factory.mktemp("report")
    paths = write_report(track, out)
    doc = _Doc()
    text = paths["html"].read_text(encoding="utf-8")
    doc.feed(text)
    return track, paths, text, doc


def _table(doc: _Doc, first_header: str) -> list[dict]:
    for t in doc.tables:
        if t and t[0] and t[0][0] == first_header:
            return [dict(zip(t[0], row, strict=True)) for row in t[1:]]
    raise AssertionError(f"no table headed {first_header!r}")


def test_the_files_are_there_and_the_pngs_are_images(report):
    _, paths, _, _ = report
    for name in ("plan", "profile", "uncertainty", "stops", "known_points", "html"):
        assert paths[name].is_file() and paths[name].stat().st_size > 0
    for name in FIGURES:
        img = imread(paths[name])
        assert img.shape[0] >= 600 and img.shape[1] >= 800  # 8 x 6 in at 130 dpi
        assert img[..., :3].std() > 0.05  # something is drawn, not a blank page


def test_the_html_stands_alone_and_embeds_the_same_pngs(report):
    _, paths, text, doc = report
    assert not re.search(r"(https?:)?//[\w.-]+\.\w", " ".join(doc.attrs))  # no URL anywhere
    assert not re.search(r"https?://", text)
    assert "link" not in doc.tags and "script" not in doc.tags and "url(" not in text
    assert len(doc.images) == 3
    embedded = [base64.b64decode(src.split(",", 1)[1]) for src in doc.images]
    assert all(src.startswith("data:image/png;base64,") for src in doc.images)
    assert embedded == [paths[n].read_bytes() for n in ("plan", "profile", "uncertainty")]


def test_known_point_and_closure_tables_hold_the_residuals(report):
    track, _, _, doc = report
    rows = _table(doc, "point")
    assert [r["point"] for r in rows] == ["BM1", "BM2"]
    # the track's BM1 was placed 12 mm north, 20 mm east, 4 mm up of where insd stood
    assert (rows[0]["dN (m)"], rows[0]["dW (m)"], rows[0]["dZ (m)"]) == (
        "-0.012",
        "+0.020",
        "-0.004",
    )
    assert float(rows[0]["horizontal (m)"]) == pytest.approx(math.hypot(0.012, 0.020), abs=5e-4)
    assert float(rows[1]["vertical (m)"]) == pytest.approx(0.010, abs=5e-4)
    closure = _table(doc, "known points")[0]
    hz = np.array([math.hypot(0.012, 0.020), math.hypot(0.050, 0.030)])
    assert float(closure["RMS horizontal (m)"]) == pytest.approx(np.sqrt(np.mean(hz**2)), abs=5e-4)
    assert float(closure["max vertical (m)"]) == pytest.approx(0.010, abs=5e-4)
    sh = track.sigma_h[np.searchsorted(track.t, track.known_points[0][1])]
    assert float(rows[0]["horizontal / sigma_h"]) == pytest.approx(hz[0] / sh, abs=0.01)


def test_stop_table_positions_distances_and_geodetic(report):
    track, _, _, doc = report
    rows = _table(doc, "stop")
    earth = _table(doc, "stop no.")
    assert [int(r["segment"]) for r in rows] == [0, 1, 2]
    ok = track.usable()
    step = np.hypot(*np.diff(track.xyz[ok][:, :2], axis=0).T)
    along = np.concatenate([[0.0], np.cumsum(step)])
    for r, g, (_, t, p) in zip(rows, earth, track.stops, strict=True):
        j = np.argmin(abs(track.t[ok] - t))
        assert float(r["distance (m)"]) == pytest.approx(along[j], abs=0.01)
        e, n = plan_axes(p, ORIGIN.declination)
        assert float(r["east true (m)"]) == pytest.approx(e[0], abs=5e-4)
        assert float(r["north true (m)"]) == pytest.approx(n[0], abs=5e-4)
        lat, lon, _ = local_to_geodetic(p, ORIGIN)
        assert float(g["lat (deg)"]) == pytest.approx(lat[0], abs=1e-9)
        assert float(g["lon (deg)"]) == pytest.approx(lon[0], abs=1e-9)
        e, n = local_to_grid(p, ORIGIN)
        assert float(g["grid easting"]) == pytest.approx(e[0], abs=5e-4)
        assert float(g["grid northing"]) == pytest.approx(n[0], abs=5e-4)
    # a 30 m first leg on magnetic north with magnetic north 7.5 deg west of true
    assert float(rows[0]["east true (m)"]) == pytest.approx(
        -30 * math.sin(math.radians(7.5)), abs=0.05
    )


def test_instrument_and_settings_are_listed(report):
    _, _, _, doc = report
    pairs = {t[0]: t[1] for table in doc.tables for t in table if len(t) == 2}
    assert pairs["instrument.gyro"] == "JG-35FD FOG"
    assert pairs["settings.strategy"] == "smoother"
    assert pairs["grid"].startswith("EPSG:6677 (JGD2011 / Japan Plane Rectangular CS IX)")


def test_plan_is_drawn_on_true_north_with_units_and_a_legend():
    track = make_track()
    ax = FIGURES["plan"](track).axes[0]
    line = next(ln for ln in ax.lines if ln.get_label() == "surveyed trajectory")
    xy = line.get_xydata()
    ok = track.usable()
    e, n = plan_axes(track.xyz, ORIGIN.declination)
    np.testing.assert_allclose(xy[ok, 0], e[ok], rtol=0, atol=1e-12)
    np.testing.assert_allclose(xy[ok, 1], n[ok], rtol=0, atol=1e-12)
    assert np.isnan(xy[~ok]).all()  # the invalid stretch is a gap in the line
    assert "(m" in ax.get_xlabel() and "east" in ax.get_xlabel()
    assert "true north" in ax.get_ylabel()
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "surveyed trajectory" in labels and "stops" in labels
    assert "known point (mark)" in labels and "known point (estimated)" in labels
    assert any(lb.startswith("1-sigma horizontal band") for lb in labels)


def test_profile_is_elevation_against_distance():
    track = make_track()
    ax = FIGURES["profile"](track).axes[0]
    line = next(ln for ln in ax.lines if ln.get_label() == "surveyed elevation")
    d, z = line.get_xydata().T
    assert d[0] == 0 and np.all(np.diff(d) >= 0)
    assert d[-1] == pytest.approx(179.6, abs=0.5)  # 30 + 90 + 60 m of legs
    np.testing.assert_allclose(z, track.xyz[track.usable(), 2], rtol=0, atol=1e-12)
    assert "distance" in ax.get_xlabel() and "(m)" in ax.get_xlabel()
    assert "elevation" in ax.get_ylabel() and "(m)" in ax.get_ylabel()


def test_without_an_origin_the_plan_says_magnetic(tmp_path):
    track = make_track(origin=None)
    ax = FIGURES["plan"](track).axes[0]
    assert "magnetic north" in ax.get_ylabel()
    paths = write_report(track, tmp_path)
    doc = _Doc()
    doc.feed(paths["html"].read_text())
    assert len(_table(doc, "stop")) == 3
    with pytest.raises(AssertionError, match="no table"):
        _table(doc, "stop no.")  # no geodetic table without an origin


def test_the_band_is_widened_only_when_too_thin_to_see():
    assert _exaggeration(2.0, 100.0) == 1.0
    f = _exaggeration(0.1, 150.0)
    assert f in (1, 2, 5, 10, 20, 50, 100) and 0.01 * 150 <= 0.1 * f <= 0.03 * 150
    assert _exaggeration(0.0, 100.0) == 1.0


def test_tables_function_agrees_with_the_html(report):
    track, _, _, doc = report
    t = tables(track)
    rows = _table(doc, "stop")
    assert [f"{r['distance_m']:.2f}" for r in t["stops"]] == [r["distance (m)"] for r in rows]


def test_the_tables_have_their_header_and_the_plans_stop_numbers_never_overlap(tmp_path):
    import csv as csvmod

    from daq.outputs import report
    from daq.outputs.report import write_report
    from daq.post.trajectory import track_from_file
    from ins.config import NavConfig

    path = tmp_path / "s.csv"
    assert main(["simulate", "--interval", "3", "--seed", "2", "--out", str(path)]) == 0
    track = track_from_file(str(path), NavConfig(strategy="stop-and-go"))
    placed = []
    real = report._label_stops

    def spy(fig, ax, x, y):
        real(fig, ax, x, y)
        fig.draw_without_rendering()
        placed.extend(t.get_window_extent() for t in ax.texts if t.get_text().isdigit())

    report._label_stops = spy
    try:
        paths = write_report(track, tmp_path / "rep")
    finally:
        report._label_stops = real
    assert len(track.stops) > 40 and len(placed) > 30  # most stops numbered
    assert not any(a.overlaps(b) for i, a in enumerate(placed) for b in placed[i + 1 :])
    with open(paths["known_points"]) as f:  # no known point: still its header
        assert next(csvmod.reader(f))[:3] == ["name", "t_s", "known_northing_m"]
    with open(paths["stops"]) as f:
        rows = list(csvmod.DictReader(f))
    assert len(rows) == len(track.stops)
    assert all(len(r["northing_m"].split(".")[1]) == 3 for r in rows)  # mm, not 16 digits

"""The export's trajectory: built as the pipeline streams, it is the batch stitch of the
same survey (segments corrected, republished after a known point, stays held), and the
commands that write it read a recording and a CSV into the same columns."""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from daq.cli import main
from daq.daemon.pipeline import Pipeline
from daq.outputs.export import CSV_COLUMNS, read_csv
from daq.post.playback import replay_recording
from daq.post.trajectory import TrackBuilder
from hal.button import DinButton
from hal.config import ButtonConfig
from hal.fake import FakeBoard
from hal.sim import Scenario
from ins.config import NavConfig
from ins.results import StateBlock
from ins.stitch import stitch

ROOT = Path(__file__).resolve().parents[1]


class Everything:
    """An observer that keeps copies of all it is given (the batch view)."""

    def __init__(self):
        self.blocks, self.segments = [], []

    def states(self, st, valid, utc):
        self.blocks.append(st.copy())

    def segment(self, seg):
        self.segments.append(seg)

    def known_point(self, name, t, r, sigma):
        pass


def test_the_streamed_trajectory_is_the_batch_stitch_with_a_known_point():
    board = FakeBoard.from_sim(scenario=Scenario(interval=10.0, seed=5))
    blk = board.block()
    builder, batch = TrackBuilder(), Everything()
    p = Pipeline(
        NavConfig(strategy="smoother"),
        board.cal,
        "t",
        lambda *a: None,
        {"pos": 0, "seg": 0, "event": 0, "status": 0},
        button=DinButton(ButtonConfig(source="din")),
        observers=[builder, batch],
    )
    stop3 = board.mark_index[5]  # the third stop
    for i in range(0, stop3 + 500, 7):  # odd reads, as live
        p.feed(blk[i : min(i + 7, stop3 + 500)])
    assert p.state["phase"] == "stopped"
    ok, detail = p.known_point("BM1", [30.05, 0.02, 0.6], 0.003)
    assert ok, detail
    for i in range(stop3 + 500, len(blk), 13):
        p.feed(blk[i : i + 13])
    states = StateBlock.concat(batch.blocks)
    track = builder.track()
    assert len(track) == len(states)
    assert np.array_equal(track.xyz, stitch(states, batch.segments))
    # republished: more segments than stops, and the one before the point moved to it
    assert len(batch.segments) > len(track.stops)
    assert len(track.known_points) == 1
    name, _, known, est = track.known_points[0]
    assert name == "BM1" and np.linalg.norm(est - known) < 0.01
    # the smoother's segments run through the stays (smoothed there too)
    assert batch.segments[0].t[-1] > track.stops[0][1] + 1.0


def test_stays_are_held_and_the_rate_keeps_the_first_sample_of_each_tick():
    board = FakeBoard.from_sim(scenario=Scenario(interval=10.0, seed=5))
    blk = board.block()[:30001]
    full, thin, batch = TrackBuilder(), TrackBuilder(rate_hz=10), Everything()
    p = Pipeline(
        NavConfig(strategy="stop-and-go"),
        board.cal,
        "t",
        lambda *a: None,
        {"pos": 0, "seg": 0, "event": 0, "status": 0},
        button=DinButton(ButtonConfig(source="din")),
        observers=[full, thin, batch],
    )
    for i in range(0, len(blk), 33):
        p.feed(blk[i : i + 33])
    a, b = full.track(), thin.track()
    states = StateBlock.concat(batch.blocks)
    assert np.array_equal(a.xyz, stitch(states, batch.segments))
    # the paper's segments end at the stop: the stay after it is held at the stop's end
    for index, t_stop, end in a.stops:
        held = (states.segment == index) & (states.t > t_stop)
        assert held.sum() > 1000 and np.all(a.xyz[held] == end)
    assert len(b) == 601  # 60 s at 10 Hz, and the last sample
    assert b.t[-1] == a.t[-1]
    k = np.searchsorted(a.t, b.t)
    assert np.array_equal(b.xyz, a.xyz[k]) and np.array_equal(b.segment, a.segment[k])


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """One lap of the fake board, recorded by ``insd run`` (fast pace)."""
    from tests.test_daq_e2e import free_port

    tmp = tmp_path_factory.mktemp("rec")
    cfg = tmp / "c.toml"
    cfg.write_text(
        '[source]\nkind = "fake"\npace = "fast"\n[daemon]\nlaps = 1\n'
        f'[recording]\ndirectory = "{tmp / "rec"}"\n'
        f'[stream]\nendpoints = ["tcp://127.0.0.1:{free_port()}"]\nipc = false\n'
        f'[control]\nendpoint = "tcp://127.0.0.1:{free_port()}"\n'
        f'[nmea]\nendpoint = "tcp://127.0.0.1:{free_port()}"\n'
        "[web]\nenabled = false\n"
    )
    subprocess.run(
        [sys.executable, "-m", "daq.cli", "run", "--config", str(cfg), "--no-status-line"],
        cwd=ROOT,
        check=True,
        timeout=300,
        capture_output=True,
    )
    (survey,) = (d.parent for d in (tmp / "rec").glob("*/stream.rec"))
    return survey


def test_export_writes_every_format_from_a_recording(recording, tmp_path, capsys):
    import geojson
    import gpxpy

    for suffix in ("geojson", "gpx", "kml", "csv"):
        assert main(["export", str(recording), "--out", str(tmp_path / f"t.{suffix}")]) == 0
    said = capsys.readouterr().out
    stops = {m["index"] for m in replay_recording(recording, "seg")}
    assert len(stops) > 5 and f"{len(stops)} stops" in said
    fc = geojson.loads((tmp_path / "t.geojson").read_text())
    assert fc.is_valid
    line = next(f for f in fc["features"] if f["geometry"]["type"] == "LineString")
    lon, lat, h = np.array(line["geometry"]["coordinates"]).T
    assert 139.69 < lon.min() and lon.max() < 139.71 and 35.69 < lat.min() < lat.max() < 35.71
    gpx = gpxpy.parse((tmp_path / "t.gpx").read_text())
    points = [p for s in gpx.tracks[0].segments for p in s.points]
    assert all(p.time is not None for p in points)  # each with the sample's UTC
    times = [p.time.timestamp() for p in points]
    # (never backwards; this fast-paced board delivers faster than real time, so the
    # clock fit cannot follow it and the times are not the samples' real ones)
    assert all(b >= a for a, b in zip(times, times[1:], strict=False))
    ET.parse(tmp_path / "t.kml")
    track = read_csv(tmp_path / "t.csv")
    # 10 Hz by default, corrected positions on the map
    assert np.median(np.diff(track.t)) == pytest.approx(0.1)
    assert len(track.stops) == 0 and np.isfinite(track.utc).all()


def test_a_recording_and_a_csv_give_the_same_columns(recording, tmp_path):
    assert main(["replay", str(recording), "--out", str(tmp_path / "r.csv")]) == 0
    assert main(["simulate", "--seed", "3", "--out", str(tmp_path / "s.csv")]) == 0
    assert main(["replay", str(tmp_path / "s.csv"), "--out", str(tmp_path / "p.csv")]) == 0
    assert (
        main(["export", str(tmp_path / "s.csv"), "--out", str(tmp_path / "e.csv"), "--rate", "0"])
        == 0
    )
    names = [c[0] for c in CSV_COLUMNS]
    for f in ("r.csv", "p.csv", "e.csv"):
        assert (tmp_path / f).read_text().split("\n", 1)[0].split(",") == names, f
    # replay --out and export --rate 0 of one CSV: the same file
    assert (tmp_path / "p.csv").read_bytes() == (tmp_path / "e.csv").read_bytes()
    rec = read_csv(tmp_path / "r.csv")
    assert np.isfinite(rec.att).all() and set(np.unique(rec.phase)) == {0, 1, 2}


def test_report_from_a_recording(recording, tmp_path, capsys):
    assert main(["report", str(recording), "--out", str(tmp_path / "rep")]) == 0
    html = (tmp_path / "rep" / "report.html").read_text()
    assert html.count("data:image/png;base64,") == 3
    assert "smoother" in html and recording.name in html  # instrument and settings
    for f in ("plan.png", "profile.png", "uncertainty.png", "stops.csv"):
        assert (tmp_path / "rep" / f).stat().st_size > 1000


@pytest.mark.parametrize(
    "argv, says",
    [
        (["--grid", "EPSG:32655"], "covers latitude"),  # UTM 55N does not hold Tokyo
        (["--format", "shp"], "invalid choice"),
        (["--rate", "-1"], "a rate in Hz >= 0"),
    ],
)
def test_export_refuses_what_cannot_be_right(recording, tmp_path, capsys, argv, says):
    try:
        code = main(["export", str(recording), "--out", str(tmp_path / "x.csv"), *argv])
    except SystemExit as e:  # argparse
        code = e.code
    assert code == 2
    assert says in capsys.readouterr().err


def test_export_of_a_recording_with_navigation_flags_navigates_it_as_replay(
    recording, tmp_path, capsys
):
    flags = ["--strategy", "stop-and-go", "--no-nhc"]
    assert main(["replay", str(recording), "--out", str(tmp_path / "r.csv"), *flags]) == 0
    assert (
        main(["export", str(recording), "--out", str(tmp_path / "e.csv"), "--rate", "0", *flags])
        == 0
    )
    err = capsys.readouterr().err
    assert (
        "insd export: navigating with nhc, strategy over the recording's config: the "
        "positions are not the live ones"
    ) in err
    assert main(["export", str(recording), "--out", str(tmp_path / "live.csv"), "--rate", "0"]) == 0
    again = (tmp_path / "e.csv").read_bytes()
    assert again == (tmp_path / "r.csv").read_bytes()
    assert again != (tmp_path / "live.csv").read_bytes()


def test_replay_of_a_recording_with_too_short_an_alignment_is_exit_2(recording, capsys):
    assert main(["replay", str(recording), "--align-min", "1000"]) == 2
    err = capsys.readouterr().err.splitlines()[-1]
    assert err.startswith(f"insd replay: {recording}: alignment: ")
    assert err.endswith("s, under align_min (1000 s): positions invalid")


def test_export_of_a_csv_without_an_origin_says_how_to_place_it(tmp_path, capsys):
    assert main(["simulate", "--seed", "3", "--out", str(tmp_path / "s.csv")]) == 0
    capsys.readouterr()
    assert main(["export", str(tmp_path / "s.csv"), "--out", str(tmp_path / "s.gpx")]) == 2
    assert "--latitude and --longitude" in capsys.readouterr().err
    assert (
        main(
            [
                "export",
                str(tmp_path / "s.csv"),
                "--out",
                str(tmp_path / "s.gpx"),
                "--latitude",
                "35.7",
                "--longitude",
                "139.7",
                "--grid",
                "EPSG:6677",
            ]
        )
        == 0
    )
    assert main(["export", str(tmp_path / "s.csv"), "--out", str(tmp_path / "s.csv2")]) == 2
    assert "no suffix that names one" in capsys.readouterr().err


def test_export_names_one_survey_among_many(recording, tmp_path, capsys):
    root = tmp_path / "root"
    root.mkdir()
    for name in ("a", "b"):
        (root / name).symlink_to(recording, target_is_directory=True)
    assert main(["export", str(root), "--out", str(tmp_path / "x.csv")]) == 2
    assert "holds 2 surveys: name one (a, b)" in capsys.readouterr().err

"""The pipeline in process, frames of the fake board in: what the navigator notes and
carries on from reaches the stream as an event."""

from __future__ import annotations

import json

from daq.daemon.pipeline import Pipeline
from hal.button import DinButton
from hal.config import ButtonConfig
from hal.fake import FakeBoard
from hal.sim import Scenario
from ins.config import NavConfig


def test_a_known_point_left_pending_at_a_go_is_published_as_a_problem():
    board = FakeBoard.from_sim(scenario=Scenario(interval=10.0, seed=2))
    blk = board.block()
    got = []
    seq = {"pos": 0, "seg": 0, "event": 0, "status": 0}
    p = Pipeline(
        NavConfig(strategy="smoother"),
        board.cal,
        "test",
        lambda topic, msg: got.append((topic, msg)),
        seq,
        button=DinButton(ButtonConfig(source="din")),
    )
    go2 = board.mark_index[2]  # the go after the first stop
    p.feed(blk[: go2 - 1])
    assert p.state["phase"] == "stopped"
    # this stop's coordinates (within the gate here), 1 sample before the go: they must not
    # land on the next stop, another point
    ok, detail = p.known_point("BM1", list(p.state["pos"]), 0.005)
    assert ok, detail
    p.feed(blk[go2 - 1 : go2 + 2000])
    events = [m for t, m in got if t == "event"]
    problems = [e for e in events if e.kind == "problem"]
    assert len(problems) == 1 and "known point dropped" in problems[0].detail
    assert p.nav.strategy.known_points_used == 0
    # and the coordinates, of another stop, moved no position
    pos = [m for t, m in got if t == "pos"]
    assert max(abs(m.x) for m in pos) < 20.0


def _received_in_reads(blk, rate, per_read=10, seed=0):
    """Host receipt times as a USB link gives them: every read's frames share the
    read's return time, 0..8 ms after its last frame was sampled."""
    import numpy as np

    rng = np.random.default_rng(seed)
    n = len(blk)
    sampled = 1000.0 + np.arange(n) / rate
    last = np.minimum((np.arange(n) // per_read + 1) * per_read - 1, n - 1)
    blk.host_time[:] = sampled[last] + rng.uniform(0, 0.008, n // per_read + 1)[last // per_read]
    return sampled


def test_each_pos_carries_its_own_utc_and_its_place_on_the_earth():
    import numpy as np

    from daq.outputs.geodesy import Origin, geodetic_to_grid, local_to_geodetic

    board = FakeBoard.from_sim(scenario=Scenario(interval=10.0, seed=3))
    blk = board.block()[:20000]
    _received_in_reads(blk, 500.0)
    origin = Origin(latitude=35.7, longitude=139.7, height=40.0, grid="EPSG:6677")
    got = []
    p = Pipeline(
        NavConfig(strategy="stop-and-go", origin=origin),
        board.cal,
        "t",
        lambda topic, msg: got.append(msg) if topic == "pos" else None,
        {"pos": 0, "seg": 0, "event": 0, "status": 0},
        utc_offset=1.7e9,
        button=DinButton(ButtonConfig(source="din")),
    )
    for i in range(0, len(blk), 10):  # fed read by read, as live
        p.feed(blk[i : i + 10])
    utc = np.array([m.utc for m in got])
    t = np.array([m.t for m in got])
    # one time per sample, not the reads' shared stamps (the fit settles in seconds,
    # well within the alignment's standstill); then 1/50 s apart like the samples
    assert len(set(utc.tolist())) == len(utc)
    steps = np.diff(utc)[t[1:] > 10.0]
    assert np.all(np.abs(steps - 0.02) < 2e-4), (steps.min(), steps.max())
    # on the lower envelope of the receipt times: the sampling instant, not 0..8 ms late
    lag = (utc - 1.7e9 - (1000.0 + t))[t > 10.0]
    assert np.abs(lag).max() < 5e-4, (lag.min(), lag.max())
    at = np.array([m.counter for m in got]) - int(blk.counter[0])
    receipt_lag = blk.host_time[at] - (1000.0 + t)
    assert receipt_lag.mean() > 2e-3  # what pos/1's utc carried
    xyz = np.array([[m.x, m.y, m.z] for m in got])
    lat, lon, h = local_to_geodetic(xyz, origin)
    e, n = geodetic_to_grid(lat, lon, "EPSG:6677")
    assert np.array_equal([m.lat for m in got], lat)
    assert np.array_equal([m.lon for m in got], lon)
    assert np.array_equal([m.h for m in got], h)
    assert np.allclose([m.grid_easting for m in got], e, atol=1e-6)
    assert np.allclose([m.grid_northing for m in got], n, atol=1e-6)
    assert json.loads(got[-1].to_json())["schema"] == "insd.pos/2"
    # built as dicts (daq.payloads.Fields): each one is a valid PosMsg, with its bytes
    from daq.payloads import PosMsg

    assert all(PosMsg(**m.data).to_json() == m.to_json() for m in got)


def test_without_a_longitude_the_geodetic_fields_are_null():
    board = FakeBoard.from_sim(scenario=Scenario(interval=10.0, seed=3))
    got = []
    p = Pipeline(
        NavConfig(strategy="stop-and-go"),
        board.cal,
        "t",
        lambda topic, msg: got.append(msg) if topic == "pos" else None,
        {"pos": 0, "seg": 0, "event": 0, "status": 0},
    )
    p.feed(board.block()[:2000])
    m = json.loads(got[-1].to_json())
    assert m["lat"] is None and m["lon"] is None and m["h"] is None
    assert m["grid_easting"] is None and m["northing"] == m["x"]


def test_a_too_short_alignment_is_a_problem_event_and_invalid_positions():
    # the fake board's simulated survey aligns 10 s: the daemon told to want 20
    board = FakeBoard.from_sim(scenario=Scenario(interval=10.0, seed=2))
    blk = board.block()
    got = []
    seq = {"pos": 0, "seg": 0, "event": 0, "status": 0}
    p = Pipeline(
        NavConfig(strategy="stop-and-go", align_min=20.0),
        board.cal,
        "test",
        lambda topic, msg: got.append((topic, msg)),
        seq,
        button=DinButton(ButtonConfig(source="din")),
    )
    p.feed(blk[: board.mark_index[1] + 10])
    problems = [m for t, m in got if t == "event" and m.kind == "problem"]
    assert len(problems) == 1
    assert problems[0].detail.startswith("alignment: 10.")
    assert problems[0].detail.endswith("under align_min (20 s): positions invalid")
    moving = [m for t, m in got if t == "pos" and m.phase == "moving"]
    assert moving and not any(m.valid for m in moving)

"""``insd run --fake-button off``: the simulated trailer keeps its own timetable whatever
is marked, so a go pressed late loses what rolled before it (9.6 m of a northward route
for 5 s). The navigator cannot put it back; it says so at the go (the stationarity
detector on the alignment's standstill), through the pipeline and the daemon."""

from __future__ import annotations

import json

import pytest

from daq.daemon.pipeline import Pipeline
from hal.fake import FakeBoard
from hal.sim import Scenario
from ins.config import NavConfig


@pytest.fixture(scope="module")
def board():
    return FakeBoard.from_sim(scenario=Scenario(), button="off")


def problems(board, late: float, strategy: str) -> list[str]:
    """The problem events of the board's first segment, its go marked ``late`` s after
    the trailer left (as software marks, in the daemon's reads)."""
    blk = board.block()
    blk = blk[blk.counter < 25 * board.rate_hz]
    events = []
    p = Pipeline(
        NavConfig(strategy=strategy),
        board.cal,
        "s",
        lambda t, m: events.append(json.loads(m.to_json())) if t == "event" else None,
        {"pos": 0, "seg": 0, "event": 0, "status": 0},
        rate_hz=board.rate_hz,
    )
    marks = [("go", board.marks[0][1] + late), board.marks[1]]
    for i in range(0, len(blk), 20):
        b = blk[i : i + 20]
        p.feed(b)
        while marks and marks[0][1] <= b.counter[-1] / board.rate_hz:
            assert p.software_mark(*marks.pop(0))[0]
    return [e["detail"] for e in events if e["kind"] == "problem"]


@pytest.mark.parametrize("strategy", ["smoother", "stop-and-go"])
def test_a_go_pressed_5_s_after_the_trailer_left_is_a_problem(board, strategy):
    (p,) = [p for p in problems(board, 5.0, strategy) if p.startswith("alignment: ")]
    t_go = board.marks[0][1]
    assert f"before the go at t={t_go + 5.0:.3f} s (the go pressed late?)" in p, p
    moved = float(p.split(" s before the go")[0].rsplit(", ", 1)[1])
    assert 4.5 < moved < 5.0, p  # the detector sees the rolling within 0.5 s of its start


@pytest.mark.parametrize("late", [0.0, 0.3])
def test_a_go_pressed_as_the_trailer_leaves_is_none(board, late):
    assert not [p for p in problems(board, late, "stop-and-go") if p.startswith("alignment")]


def test_the_daemon_with_the_fake_button_off_reports_a_late_go(daemon_factory, board):
    d = daemon_factory('[source]\nkind = "fake"\npace = "realtime"\nbutton = "off"\n')
    t_go = board.marks[0][1]
    d.pump(until=lambda t, m: t == "pos" and m["t"] >= t_go + 3.0, timeout=60)
    go = d.ctl.mark("go")
    assert go["accepted"], go
    p = d.pump(until=lambda t, m: t == "event" and m["kind"] == "problem", timeout=5)
    assert p["detail"].startswith("alignment: the data moves from t=") and "late" in p["detail"]
    assert d.terminate() < 2.0 and d.proc.returncode == 0, d.output()

"""A toggle press lost in a gap must not invert stop and go for the rest of the survey.

After a gap the phase is checked against the stationarity detector: a lost stop or go is
derived from the data, the toggle re-synchronised, and no position is valid from the gap
to the first stop after the phase was found right. The fake board's frames with a hole
cut where a press was, through the pipeline; and once through the daemon, on the fake
board unplugged around a stop while it samples on."""

from __future__ import annotations

import json

import pytest

from daq.daemon.pipeline import Pipeline
from daq.payloads import EventMsg
from hal.button import DinButton
from hal.calibration import Calibration
from hal.config import ButtonConfig
from hal.fake import FakeBoard
from hal.sim import Scenario
from ins.config import NavConfig
from tests.test_daemon_wiring import streamed_equals_replay

RATE = 500.0


@pytest.fixture(scope="module")
def board():
    return FakeBoard.from_sim(scenario=Scenario())


def truth_phase(marks, t):
    ph = "align"
    for k, tm in marks:
        if tm <= t + 1e-9:
            ph = "moving" if k == "go" else "stopped"
    return ph


def near_a_mark(marks, t, slack=0.3):
    return any(abs(t - tm) <= slack for _, tm in marks)


def survey(board, holes, strategy="stop-and-go", mode="toggle", until=80.0, batch=20):
    """The board's frames up to ``until`` s with ``holes`` [(t0, t1)] cut out, through a
    pipeline in the daemon's batches; its pos and event messages."""
    blk = board.block()
    keep = blk.counter < until * RATE
    for t0, t1 in holes:
        keep &= ~((blk.counter >= t0 * RATE) & (blk.counter < t1 * RATE))
    blk = blk[keep]
    out = {"pos": [], "event": [], "seg": []}
    seq = {"pos": 0, "seg": 0, "event": 0, "status": 0}
    p = Pipeline(
        NavConfig(strategy=strategy),
        Calibration.load(),
        "s",
        lambda t, m: out[t].append(json.loads(m.to_json())),
        seq,
        rate_hz=RATE,
        button=DinButton(ButtonConfig(mode=mode)),
    )
    for i in range(0, len(blk), batch):
        p.feed(blk[i : i + batch])
    return out


def check(board, out, holes, derived):
    """The survey's invariants: the marks that were not lost are taken as what they
    are; ``derived`` [(kind, t_min, t_max)] come from the detector; no valid position
    from a hole to the stop that follows the resolution; every valid position has the
    trailer's phase (a stay held, motion integrated)."""
    marks = board.marks
    ev = [e for e in out["event"] if e["kind"] in ("stop", "go")]
    assert all(e["accepted"] for e in ev), [e for e in ev if not e["accepted"]]
    got = [(e["kind"], e["t"], e["source"]) for e in ev]
    din = [(k, t) for k, t, s in got if s == "din"]
    lost = [(k, t) for k, t in marks if any(a <= t < b for a, b in holes)]
    sent = [(k, t) for k, t in marks if (k, t) not in lost and t < board.counter[-1] / RATE]
    # every press that was not lost is taken as the crew meant it (its kind)
    assert [k for k, _ in din] == [k for k, t in sent if t <= din[-1][1] + 0.01], got
    det = [(k, t) for k, t, s in got if s == "detector"]
    assert len(det) == len(derived), got
    for (k, t), (kind, lo, hi) in zip(det, derived, strict=True):
        assert k == kind and lo <= t <= hi, (got, derived)
    checks = [e for e in out["event"] if e["kind"] == "phase-check"]
    assert checks, out["event"]
    # no valid position from a hole to the first stop after the resolution
    first_hole = holes[0][0]
    resolved = checks[0]["t"]
    stop_after = min(t for k, t in marks if k == "stop" and t > resolved)
    pos = out["pos"]
    for m in pos:
        if first_hole <= m["t"] <= stop_after:
            assert not m["valid"], m
        if m["valid"] and m["phase"] != "align" and not near_a_mark(marks, m["t"]):
            assert m["phase"] == truth_phase(marks, m["t"]), m
    assert any(m["valid"] for m in pos if m["t"] > stop_after + 1.5)
    return det


@pytest.mark.parametrize("strategy", ["stop-and-go", "smoother"])
def test_a_stop_lost_in_a_gap_is_derived_and_the_next_press_is_a_go(board, strategy):
    t_stop = board.marks[1][1]  # 20.64 s
    holes = [(t_stop - 0.3, t_stop + 0.7)]
    out = survey(board, holes, strategy)
    # at rest from the hole's end; REST_S (2 s) of it while moving make the stop
    check(board, out, holes, [("stop", t_stop + 0.7, t_stop + 0.9)])


def test_a_go_lost_in_a_gap_is_derived_and_the_next_press_is_a_stop(board):
    t_go = board.marks[2][1]  # 25.64 s
    holes = [(t_go - 0.3, t_go + 0.7)]
    out = survey(board, holes)
    check(board, out, holes, [("go", t_go + 0.7, t_go + 0.8)])


def test_a_stop_lost_with_the_stay_ending_soon_after_the_gap(board):
    """The gap ends 1 s before the go: too little rest for evidence, so the go press is
    taken as the stop it then seems; the rolling after it gives the go back."""
    t_stop, t_go = board.marks[1][1], board.marks[2][1]
    holes = [(t_stop - 0.3, t_go - 1.0)]
    out = survey(board, holes)
    ev = [(e["kind"], e["source"]) for e in out["event"] if e["kind"] in ("stop", "go")]
    assert ev[:4] == [("go", "din"), ("stop", "din"), ("go", "detector"), ("stop", "din")], ev
    stop = next(e for e in out["event"] if e["kind"] == "stop" and e["source"] == "din")
    assert abs(stop["t"] - t_go) < 0.01  # the press, at rest: a stop there is right


@pytest.mark.parametrize("which", ["moving", "stopped", "both presses"])
def test_a_gap_that_loses_no_press_or_two_derives_nothing(board, which):
    t_go1, t_stop, t_go2 = (board.marks[k][1] for k in range(3))
    holes = {
        "moving": [(15.0, 16.0)],
        "stopped": [(t_stop + 1.5, t_stop + 2.5)],
        "both presses": [(t_stop - 0.5, t_go2 + 0.5)],
    }[which]
    out = survey(board, holes)
    check(board, out, holes, [])


def test_two_buttons_resync_too(board):
    """Two-button mode: a lost stop leaves the go button ignored (already moving); the
    derived stop makes it count."""
    blk = board.block()
    cfg = ButtonConfig(mode="two-button")
    # the fake board presses input 0 at each mark: put the go presses on input 1
    for k, i in zip((m[0] for m in board.marks), board.mark_index, strict=True):
        if k == "go":
            blk.din[i : i + 100] = 2
    t_stop = board.marks[1][1]
    keep = (blk.counter < 80 * RATE) & ~(
        (blk.counter >= (t_stop - 0.3) * RATE) & (blk.counter < (t_stop + 0.7) * RATE)
    )
    blk = blk[keep]
    events = []
    p = Pipeline(
        NavConfig(strategy="stop-and-go"),
        Calibration.load(),
        "s",
        lambda t, m: events.append(m) if isinstance(m, EventMsg) else None,
        {"pos": 0, "seg": 0, "event": 0, "status": 0},
        button=DinButton(cfg),
    )
    for i in range(0, len(blk), 20):
        p.feed(blk[i : i + 20])
    ev = [(e.kind, e.source) for e in events if e.kind in ("stop", "go") and e.accepted]
    assert ev[:4] == [("go", "din"), ("stop", "detector"), ("go", "din"), ("stop", "din")], ev


def test_the_daemon_on_a_board_unplugged_across_a_stop(daemon_factory, board):
    """The surveyor's view: the device lost, a gap, then a stop from the detector (the
    status line stops saying "moving"), the next press a go, invalid until the stop
    after that, valid again; the replay derives the same."""
    t_stop, t_go, t_stop2 = (board.marks[k][1] for k in (1, 2, 3))
    d = daemon_factory(f"""
[source]
kind = "fake"
pace = "realtime"
[source.faults]
vanish_at = {t_stop - 0.3}
vanish_for = 1.0
vanish_keeps_sampling = true
[navigation]
strategy = "stop-and-go"
""")
    derived = d.pump(
        until=lambda t, m: t == "event" and m["source"] == "detector" and m["kind"] == "stop",
        timeout=60,
    )
    assert derived["accepted"] and "derived after a gap" in derived["detail"]
    # the status line says so within its next two beats (one may have been made as the
    # derived stop was being applied)
    st = d.pump(until=lambda t, m: t == "status" and m["phase"] != "moving", timeout=3)
    assert st["phase"] == "stopped" and not st["valid"]
    go = d.pump(until=lambda t, m: t == "event" and m["source"] == "din", timeout=10)
    assert go["kind"] == "go" and go["accepted"] and abs(go["t"] - t_go) < 0.01
    stop = d.pump(until=lambda t, m: t == "event" and m["source"] == "din", timeout=20)
    assert stop["kind"] == "stop" and stop["accepted"] and abs(stop["t"] - t_stop2) < 0.01
    d.pump(until=lambda t, m: t == "pos" and m["t"] > t_stop2 + 1.0, timeout=5)
    assert d.terminate() < 2.0 and d.proc.returncode == 0, d.output()
    pos = d.messages("pos")
    assert not any(m["valid"] for m in pos if t_stop - 0.3 < m["t"] <= t_stop2)
    assert all(m["valid"] and m["phase"] == "stopped" for m in pos if m["t"] > t_stop2 + 0.1)
    assert abs(pos[-1]["northing"] - 20.0) < 1.0  # the second stop, 20 m out
    assert streamed_equals_replay(d) > 100

"""``insd survey new`` must not invert a toggle button.

The toggle alternates stop and go, so its state is the survey's phase: a new survey
carries it on from the one before (and records it, so the replay's button starts
alike). A survey begun on the move aligns on nothing: its positions while the data
moves are invalid, and the next press, a stop, starts the alignment's standstill again
rather than flipping the phase. Through the pipeline on the fake board's frames, and
once through the daemon, ``survey new`` just after the board's go."""

from __future__ import annotations

import json

import numpy as np
import pytest

from daq.daemon.pipeline import Pipeline
from daq.post.playback import find_recordings
from hal.button import DinButton
from hal.config import ButtonConfig
from hal.fake import FakeBoard
from hal.sim import Scenario
from ins.config import NavConfig
from tests.test_daemon_wiring import streamed_equals_replay
from tests.test_phase_after_gap import near_a_mark, truth_phase

RATE = 500.0


@pytest.fixture(scope="module")
def board():
    return FakeBoard.from_sim(scenario=Scenario())


def survey_from(board, start, state, strategy, until=60.0):
    """The board's frames from ``start`` s (a survey begun then) through a pipeline whose
    button carries on ``state``; its pos and event messages."""
    blk = board.block()
    blk = blk[(blk.counter >= start * RATE) & (blk.counter < until * RATE)]
    out = {"pos": [], "event": [], "seg": []}
    p = Pipeline(
        NavConfig(strategy=strategy),
        board.cal,
        "s",
        lambda t, m: out[t].append(json.loads(m.to_json())),
        {"pos": 0, "seg": 0, "event": 0, "status": 0},
        rate_hz=RATE,
        button=DinButton(ButtonConfig(), state),
    )
    for i in range(0, len(blk), 20):
        p.feed(blk[i : i + 20])
    return out


def wrong(board, pos):
    """Valid positions in a phase the trailer was not in (aligning counts as at rest)."""
    return [
        m
        for m in pos
        if m["valid"]
        and not near_a_mark(board.marks, m["t"])
        and (m["phase"] == "moving") != (truth_phase(board.marks, m["t"]) == "moving")
    ]


def valid_before(pos, t):
    """The valid positions before ``t`` (s): their count, first and last (t, phase)."""
    v = [(round(m["t"], 3), m["phase"]) for m in pos if m["valid"] and m["t"] < t]
    return len(v), v[:3], v[-3:]


@pytest.mark.parametrize("strategy", ["smoother", "stop-and-go"])
def test_a_survey_begun_on_the_move_keeps_the_toggle_and_aligns_at_the_next_stop(board, strategy):
    t_go, t_stop, t_go2, t_stop2 = (board.marks[k][1] for k in range(4))
    out = survey_from(board, t_go + 2.0, {"stopped": False, "din": 0}, strategy)
    marks = [
        (e["kind"], e["t"], e["detail"])
        for e in out["event"]
        if e["kind"] in ("stop", "go") and e["accepted"]
    ]
    rejected = [e for e in out["event"] if e["kind"] in ("stop", "go") and not e["accepted"]]
    assert not rejected, rejected
    # the board's presses mean what the crew meant: the first a stop (the standstill
    # starts again there), then go, stop, ...
    assert [k for k, _, _ in marks][:4] == ["stop", "go", "stop", "go"], marks
    assert abs(marks[0][1] - t_stop) < 0.01 and "standstill starts again" in marks[0][2]
    assert abs(marks[1][1] - t_go2) < 0.01 and abs(marks[2][1] - t_stop2) < 0.01
    pos = out["pos"]
    # held at the start while rolling: invalid; at rest after the stop: valid again
    rolling = [m for m in pos if m["t"] < t_stop - 0.5]
    assert rolling and not any(m["valid"] for m in rolling)
    assert all(m["valid"] for m in pos if t_stop + 0.1 < m["t"] < t_go2)
    assert not wrong(board, pos)
    # the second segment is the route's 10 m between its stops, aligned at the first
    at_stop2 = next(m for m in pos if m["t"] > t_stop2 + 0.5)
    assert at_stop2["valid"] and abs(at_stop2["northing"] - 10.0) < 0.5, at_stop2


def test_without_the_state_the_board_s_presses_read_inverted(board):
    """What ``survey new`` did: a fresh toggle, the board's stop read as a go."""
    t_stop = board.marks[1][1]
    out = survey_from(board, board.marks[0][1] + 2.0, None, "stop-and-go", until=40.0)
    first = next(e for e in out["event"] if e["kind"] in ("stop", "go"))
    assert first["kind"] == "go" and abs(first["t"] - t_stop) < 0.01
    # but no position held at the start while the data rolled is valid
    assert not any(m["valid"] for m in out["pos"] if m["t"] < t_stop - 0.5)


def test_the_button_state_carries_an_edge_on_the_boundary(board):
    blk = board.block()
    i = int(np.argmax(blk.din & 1))  # the first press, on the first sample of a survey
    assert DinButton(ButtonConfig()).process(blk[i : i + 5]) == []  # no edge seen
    (m,) = DinButton(ButtonConfig(), {"stopped": True, "din": 0}).process(blk[i : i + 5])
    assert m.kind == "go" and m.counter == blk.counter[i]
    b = DinButton(ButtonConfig(), {"stopped": False, "din": 1})
    assert b.state() == {"stopped": False, "din": 1}


def test_the_daemon_survey_new_just_after_the_board_s_go(daemon_factory, board):
    t_go, t_stop, t_go2, t_stop2 = (board.marks[k][1] for k in range(4))
    d = daemon_factory('[source]\nkind = "fake"\npace = "realtime"\n')
    go = d.pump(until=lambda t, m: t == "event" and m["kind"] == "go", timeout=60)
    assert go["source"] == "din" and abs(go["t"] - t_go) < 0.01
    d.pump(until=lambda t, m: t == "pos" and m["t"] > t_go + 1.0, timeout=5)
    assert d.ctl.request("new-survey")["ok"]
    start = d.pump(until=lambda t, m: t == "event" and m["kind"] == "survey-start", timeout=5)
    new = start["survey"]
    stop = d.pump(until=lambda t, m: t == "event" and m["source"] == "din", timeout=20)
    assert stop["survey"] == new and stop["kind"] == "stop" and stop["accepted"], stop
    assert "standstill starts again" in stop["detail"] and abs(stop["t"] - t_stop) < 0.01
    go2 = d.pump(until=lambda t, m: t == "event" and m["source"] == "din", timeout=10)
    assert go2["kind"] == "go" and go2["accepted"] and abs(go2["t"] - t_go2) < 0.01
    d.pump(until=lambda t, m: t == "pos" and m["t"] > t_stop2 + 1.0, timeout=20)
    assert d.terminate() < 2.0 and d.proc.returncode == 0, d.output()
    pos = [m for m in d.messages("pos") if m["survey"] == new]
    assert valid_before(pos, t_stop - 0.5)[0] == 0, valid_before(pos, t_stop - 0.5)
    assert not wrong(board, pos)
    at_stop2 = next(m for m in pos if m["t"] > t_stop2 + 0.5)
    assert at_stop2["valid"] and abs(at_stop2["northing"] - 10.0) < 0.5, at_stop2
    (rec,) = [r for r in find_recordings(d.rec) if r.name == new]
    assert json.loads((rec / "meta.json").read_text())["button"]["stopped"] is False
    assert streamed_equals_replay(d) > 100  # the replay's button starts where the live one was


@pytest.mark.parametrize("lost", [True, False])
def test_a_gap_while_aligning_on_the_move(board, lost):
    """Begun on the move, the survey has the trailer moving until the stop that starts
    its standstill: a gap that loses that press derives the stop (not a go on the
    rolling), and the board's next press is the go; a gap while rolling that loses no
    press leaves the toggle as it was (the board's stop is a stop)."""
    t_go, t_stop, t_go2, t_stop2 = (board.marks[k][1] for k in range(4))
    blk = board.block()
    keep = (blk.counter >= (t_go + 2.0) * RATE) & (blk.counter < 60.0 * RATE)
    hole = (t_stop - 0.3, t_stop + 0.7) if lost else (t_go + 4.0, t_go + 4.5)
    keep &= ~((blk.counter >= hole[0] * RATE) & (blk.counter < hole[1] * RATE))
    out = {"pos": [], "event": [], "seg": []}
    p = Pipeline(
        NavConfig(strategy="smoother"),
        board.cal,
        "s",
        lambda t, m: out[t].append(json.loads(m.to_json())),
        {"pos": 0, "seg": 0, "event": 0, "status": 0},
        rate_hz=RATE,
        button=DinButton(ButtonConfig(), {"stopped": False, "din": 0}),
    )
    blk = blk[keep]
    for i in range(0, len(blk), 20):
        p.feed(blk[i : i + 20])
    marks = [
        (e["kind"], e["source"])
        for e in out["event"]
        if e["kind"] in ("stop", "go") and e["accepted"]
    ]
    first = ("stop", "detector") if lost else ("stop", "din")
    assert marks[:3] == [first, ("go", "din"), ("stop", "din")], marks
    assert not [
        e for e in out["event"] if e["kind"] == "problem" and e["detail"].startswith("alignment")
    ]
    assert not wrong(board, out["pos"])
    # invalid from the gap to the stop after the phase was found right (the go's rolling),
    # valid once that stop's segment is out (the smoother's settle, 1 s)
    at_stop2 = next(m for m in out["pos"] if m["t"] > t_stop2 + 2.0)
    assert at_stop2["valid"] and abs(at_stop2["northing"] - 10.0) < 0.5, at_stop2

"""The daemon wired to what hal and the recorder report: board restarts, the counters of
the counter confirmation, why a device does not deliver, unique survey ids, the lock on
the recording directory. Real daemon processes on real ptys."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import numpy as np

from daq.post.playback import find_recordings, replay_messages
from daq.record.recorder import survey_id
from tests.chaos_board import ChaosBoard
from tests.test_daq_e2e import ROOT, free_port


def serial(link) -> str:
    return f'[source]\nkind = "serial"\nport = "{link}"\n'


def streamed_equals_replay(d) -> int:
    """Every streamed pos and seg message is what the replay of its recording gives."""
    streamed = {
        (t, json.loads(x)["survey"], json.loads(x)["seq"]): x
        for t, x in d.got
        if t in ("pos", "seg")
    }
    n = 0
    for rec in find_recordings(d.rec):
        for t, x in replay_messages(rec, ("pos", "seg")):
            key = (t, rec.name, json.loads(x)["seq"])
            if key in streamed:
                assert streamed.pop(key) == x, key
                n += 1
    assert not streamed, f"{len(streamed)} streamed messages the replay did not give"
    return n


def test_a_board_restart_in_a_stay_is_an_event_and_a_gap_invalid_until_the_next_stop(
    daemon_factory, tmp_path
):
    """The board reboots 1 s into a stay and is down 1 s: the daemon says so (an event
    naming the counters and the downtime, status counters), keeps the downtime as a gap
    on the timebase, and publishes positions invalid from there to the next stop (the
    trailer could have moved meanwhile), valid after it; the replay agrees."""
    link = str(tmp_path / "ttyBOARD")
    board = ChaosBoard(link).start()
    try:
        d = daemon_factory(serial(link))
        stop = d.pump(until=lambda t, m: t == "event" and m["kind"] == "stop", timeout=60)
        assert stop["accepted"] and stop["source"] == "din"
        d.pump(until=lambda t, m: t == "pos" and m["t"] > stop["t"] + 1.0, timeout=10)
        before = d.messages("pos")[-1]
        assert before["valid"] and before["phase"] == "stopped"
        board.inject("restart", 1.0)
        ev = d.pump(until=lambda t, m: t == "event" and m["kind"] == "board-restart", timeout=10)
        assert "board restarted" in ev["detail"] and "back to 0" in ev["detail"], ev
        gap = d.pump(
            until=lambda t, m: (
                t == "event" and m["kind"] == "gap" and "board restarted" in m["detail"]
            ),
            timeout=5,
        )
        st = d.pump(until=lambda t, m: t == "status" and m["counter_resets"] == 1, timeout=5)
        assert 400 <= st["reset_gap_frames"] <= 600, st  # 1 s down at 500 Hz
        assert st["lost_frames"] == 0 and st["unconfirmed_frames"] >= 0
        assert st["device_error"] == "" and st["din_mismatch"] == 0
        seg = d.pump(until=lambda t, m: t == "seg" and m["t_go"] > ev["t"], timeout=40)
        d.pump(until=lambda t, m: t == "pos" and m["t"] > seg["t_stop"] + 2.0, timeout=10)
        assert d.terminate() < 2.0 and d.proc.returncode == 0, d.output()
    finally:
        board.close()
    pos = [m for m in d.messages("pos") if m["survey"] == stop["survey"]]
    t = np.array([m["t"] for m in pos])
    valid = np.array([m["valid"] for m in pos])
    # the downtime is on the timebase: about a second without samples
    (hole,) = np.nonzero(np.diff(t) > 0.5)[0]
    assert 0.8 < t[hole + 1] - t[hole] < 1.3 and t[hole] <= ev["t"] <= t[hole + 1]
    assert valid[t < gap["t"]].all()  # before: valid
    assert not valid[(t > gap["t"]) & (t <= seg["t_stop"])].any()  # the rest of the stay,
    assert not seg["valid"]  # the next segment: invalid
    # after the next stop valid again, once the smoother has settled into the stay and
    # published the segment (navigation.settle, 1 s)
    assert valid[t > seg["t_stop"] + 1.2].all()
    assert streamed_equals_replay(d) > 100


def test_why_a_serial_device_does_not_open_is_in_status_and_logged_once(daemon_factory, tmp_path):
    """A port that is not there: status names it and why (not "opening" forever), the log
    says it once, not once per retry; when the board appears it clears and streams."""
    link = str(tmp_path / "ttyMISSING")
    d = daemon_factory(serial(link))
    st = d.pump(until=lambda t, m: t == "status", timeout=30)
    assert st["device"] == "opening"
    assert link in st["device_error"] and "no such device" in st["device_error"], st
    d.pump(4.0)  # several reopen attempts (0.5, 1, 2 s)
    lines = [ln for ln in d.output().splitlines() if "no such device" in ln]
    said = [ln for ln in lines if "WARNING device:" in ln]
    assert len(said) == 1, lines
    # the periodic status line (every 10 s off a terminal) says it too, not "opening" alone
    assert any(f"opening: cannot open serial port {link}" in ln for ln in lines), lines
    board = ChaosBoard(link).start()
    try:
        st = d.pump(until=lambda t, m: t == "status" and m["device"] == "streaming", timeout=20)
        assert st["device_error"] == ""
        assert "delivering again" in d.output()
        assert d.terminate() < 2.0 and d.proc.returncode == 0
    finally:
        board.close()


def test_survey_ids_are_the_recording_directories_whatever_the_clock(daemon_factory):
    """Directories for every id the clock could give in the next two minutes exist
    already (a clock set back, a restart in the same second): the daemon records to the
    next free one, and its messages carry that name, so the replay finds them."""
    d = daemon_factory('[source]\nkind = "fake"\npace = "realtime"\n')
    now = time.time()
    taken = {survey_id(now + k, lap=1) for k in range(-2, 120)}
    for sid in taken:
        (d.rec / sid).mkdir(parents=True)
    d.pump(until=lambda t, m: t == "pos" and m["t"] > 1.0, timeout=60)
    assert d.terminate() < 2.0 and d.proc.returncode == 0, d.output()
    surveys = {m["survey"] for m in d.messages("pos")}
    assert len(surveys) == 1 and not surveys & taken
    (sid,) = surveys
    assert sid[:-3] in taken and sid.endswith("-01")
    assert json.loads((d.rec / sid / "meta.json").read_text())["survey"] == sid
    assert streamed_equals_replay(d) > 10


def test_a_second_daemon_on_the_same_recording_directory_exits_2_naming_the_first(
    daemon_factory, tmp_path
):
    first = daemon_factory('[source]\nkind = "fake"\n')
    first.pump(until=lambda t, m: t == "status" and m["device"] == "streaming", timeout=60)
    cfg = tmp_path / "second.toml"
    cfg.write_text(
        f'[stream]\nendpoints = ["tcp://127.0.0.1:{free_port()}"]\nipc = false\n'
        f'[control]\nendpoint = "tcp://127.0.0.1:{free_port()}"\n'
        f'[recording]\ndirectory = "{first.rec}"\n'
        f"[web]\nport = {free_port()}\n"
    )
    r = subprocess.run(
        [sys.executable, "-m", "daq.cli", "run", "-c", str(cfg), "--no-status-line"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
        timeout=60,
    )
    assert r.returncode == 2, r.stderr
    assert str(first.rec) in r.stderr and f"pid {first.proc.pid}" in r.stderr, r.stderr
    assert first.ctl.status()["ok"]  # the first one carries on
    assert first.terminate() < 2.0 and first.proc.returncode == 0
    # released at exit: the next one starts
    again = subprocess.Popen(
        [sys.executable, "-m", "daq.cli", "run", "-c", str(cfg), "--no-status-line"],
        cwd=ROOT,
        stderr=subprocess.PIPE,
        text=True,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
    )
    try:
        time.sleep(4)
        assert again.poll() is None
    finally:
        again.terminate()
        assert again.wait(5) == 0

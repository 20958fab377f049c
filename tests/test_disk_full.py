"""A recording disk that fills: the daemon goes on navigating and publishing, says so in
an event and in its status (and warns before), what was recorded stays replayable, and
it starts (and records again) with the disk full and then freed. On a real filesystem
that fills: a tmpfs of 2 MB (needs the right to mount; skipped otherwise)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import uuid

import pytest

from tests.test_daq_e2e import ROOT


@pytest.fixture
def small_disk(tmp_path):
    """A 2 MB filesystem at ``tmp_path / "disk"``."""
    d = tmp_path / "disk"
    d.mkdir()
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=2m", f"insd-test-{uuid.uuid4().hex}", str(d)],
        capture_output=True,
        text=True,
    )
    if r.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here: {r.stderr.strip() or r.returncode}")
    try:
        yield d
    finally:
        subprocess.run(["umount", "-l", str(d)], check=False)


def _daemon(daemon_factory, disk, warn, reserve, pace="fast"):
    return daemon_factory(f"""
[source]
kind = "fake"
pace = "{pace}"
[recording]
directory = "{disk}/rec"
warn_free_mb = {warn}
reserve_free_mb = {reserve}
[web]
enabled = false
""")


def _replay(directory) -> tuple[int, dict, str]:
    proc = subprocess.run(
        [sys.executable, "-m", "daq.cli", "replay", str(directory), "--json"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
    )
    return proc.returncode, json.loads(proc.stdout) if proc.stdout else {}, proc.stderr


def _positions_go_on(d, seconds=2.0) -> None:
    t0 = d.pump(until=lambda t, m: t == "pos", timeout=10)["t"]
    end = time.monotonic() + seconds
    last = t0
    while time.monotonic() < end:
        m = d.pump(until=lambda t, m: t == "pos", timeout=10)
        last = m["t"]
    assert last > t0 + 1.0  # the board's time moves on: navigating and publishing


def test_the_disk_low_warns_then_recording_stops_cleanly_and_positions_go_on(
    daemon_factory, small_disk
):
    # in real time the recording takes 21 kB a second: 2 MB less the snapshots is under
    # 1.9 MB in about 4 s, under 1.75 MB some 7 s later (the check is once a second)
    d = _daemon(daemon_factory, small_disk, warn=1.9, reserve=1.75, pace="realtime")
    low = d.pump(until=lambda t, m: t == "event" and m["kind"] == "recording", timeout=60)
    assert not low["accepted"] and low["detail"].startswith("disk low: ")
    stop = d.pump(
        until=lambda t, m: (
            t == "event" and m["kind"] == "recording" and "recording stopped" in m["detail"]
        ),
        timeout=60,
    )
    assert "under recording.reserve_free_mb (1.75 MB)" in stop["detail"]
    st = d.pump(until=lambda t, m: t == "status" and m["recording"] is None, timeout=5)
    assert "recording stopped" in st["recording_error"] and st["disk_free_mb"] < 1.75
    _positions_go_on(d)
    assert d.terminate() < 2.0 and d.proc.returncode == 0, d.output()
    (survey,) = (p.parent for p in (small_disk / "rec").glob("*/stream.rec"))
    meta = json.loads((survey / "meta.json").read_text())
    assert meta["complete"] is False and "reserve_free_mb" in meta["stopped"]
    rc, out, err = _replay(survey)  # closed as it stopped: a whole recording
    assert rc == 0 and out["pos_messages"] > 300 and not out["truncated"], err


def test_a_write_that_finds_the_disk_full_stops_the_recording_not_the_daemon(
    daemon_factory, small_disk
):
    d = _daemon(daemon_factory, small_disk, warn=0, reserve=0)
    stop = d.pump(until=lambda t, m: t == "event" and m["kind"] == "recording", timeout=90)
    assert not stop["accepted"] and "No space left on device" in stop["detail"], stop
    _positions_go_on(d)
    st = d.ctl.status()
    assert st["ok"] and st["recording"] is None and "No space left" in st["recording_error"]
    assert d.terminate() < 2.0 and d.proc.returncode == 0, d.output()
    (survey,) = (p.parent for p in (small_disk / "rec").glob("*/stream.rec"))
    rc, out, err = _replay(survey)  # up to its last whole record
    assert rc == 0 and out["pos_messages"] > 1000, err


def test_a_daemon_started_on_a_full_disk_runs_and_records_again_once_space_is_back(
    daemon_factory, small_disk
):
    filler = small_disk / "filler"
    with open(filler, "wb") as f:  # the card full to the last byte
        try:
            while True:
                f.write(b"\0" * 65536)
                f.flush()
        except OSError:
            pass
    d = _daemon(daemon_factory, small_disk, warn=0.5, reserve=0, pace="realtime")
    # the refusal at the survey's start, or (if it went out before this subscriber was
    # heard: ZeroMQ's slow joiner) the low-space warning after it; status keeps the why
    ev = d.pump(until=lambda t, m: t == "event" and m["kind"] == "recording", timeout=30)
    assert not ev["accepted"], ev
    assert d.ctl.status()["recording_error"].startswith("not recorded: ")
    _positions_go_on(d)
    assert d.ctl.status()["recording"] is None
    filler.unlink()
    back = d.pump(
        until=lambda t, m: t == "event" and m["kind"] == "recording" and m["accepted"], timeout=10
    )
    assert "space is back; the next survey is recorded" in back["detail"]
    assert d.ctl.request("new-survey")["ok"]
    st = d.pump(until=lambda t, m: t == "status" and m["recording"], timeout=10)
    assert st["recording_error"] == "" and str(small_disk) in st["recording"]
    assert d.terminate() < 2.0 and d.proc.returncode == 0, d.output()

"""Every fault at once, in random order, against the daemon process on a pty board.

The board (tests/chaos_board.py: the simulated trailer's wire bytes, real time, its own
clock never pausing) serves a daemon reading it as a serial board, while this module
injects, at random moments and in a random order: garbage between frames, a flipped
bit, a few frames dropped, a burst of frames dropped, a counter jump, a board restart, a
device that vanishes, a flood of hostile control requests, marks with bad times, the
recording's disk filling up (a tmpfs of its own; freed again after the recording stopped,
then a new survey, as the crew would start one; needs the right to mount, else that one
fault is skipped) and a known point 100 m off sent at a stop.
The seed is ``INSD_FAULT_SEED`` (default 12); the schedule is printed with any failure.

Invariants:

- the daemon never dies, answers every request, refuses every bad mark and the wrong
  known point (by its gate, when the survey has the trailer stopped), and stops cleanly
  on SIGTERM;
- no position is valid from a fault that lost data (the board's log and the holes in the
  daemon's own recording) to the trailer's next stop; every valid position is in the
  trailer's true phase (a stay held or filtered as a stay, motion as motion), toggle
  presses lost in the gaps notwithstanding; and after the last fault valid positions
  come back;
- every recorded frame is replayable (daq.post.playback) to the bytes that were published
  (only what came after the full disk stopped a recording is not recorded);
- no valid position moves faster than the trailer can (a known point applied anyway
  would drive the filter to tens of m/s);
- the status counts what was injected (restarts, reconnects, CRC errors).
"""

from __future__ import annotations

import json
import os
import subprocess
import threading
import time
import uuid

import numpy as np
import pytest

from daq.client import Control, DaemonUnreachable
from daq.daemon.phasecheck import ROLL_S
from daq.post.playback import find_recordings, replay_messages
from daq.record.recorder import Recording
from hal.sim import Scenario
from tests.chaos_board import ChaosBoard
from tests.test_control_hardening import HOSTILE

SEED = int(os.environ.get("INSD_FAULT_SEED", "12"))
SCENARIO = Scenario(align=4.0, interval=6.0, stay=3.0)  # stops every 7.8 s, 3 s stays
WINDOW = (6.0, 33.0)  # board time of the faults, s
END = 48.0  # board time the run ends: a fault-free segment and stop after the last
BAD_MARKS = [
    {"kind": "stop", "t": 1e300},
    {"kind": "go", "t": -5.0},
    {"kind": "go", "t": True},
    {"kind": "stop", "t": "now"},
    {"kind": "halt"},
    {"kind": "go", "t": [1]},
]
# ("vanish", "press"): unplugged for 1 s from 0.3 s before the next button press, which
# is lost with it (the toggle's stop and go would be inverted from there on)
FAULTS = [
    ("garbage", 48),
    ("bitflip", None),
    ("drop", 5),
    ("drop", 60),
    ("jump", 500),
    ("restart", 1.0),
    ("vanish", 1.0),
    ("vanish", "press"),
    ("requests", None),
    ("marks", None),
    ("disk", None),
    ("known-point", None),
]
DISK_MB, WARN_MB, RESERVE_MB = 16, 4, 2  # the recording's tmpfs and its thresholds
FAST = 3.0  # m/s: faster than the trailer ever rolls (1.4 m/s)
LOSES_DATA = {
    "drop": lambda arg: arg > 10,
    "jump": lambda arg: True,
    "restart": lambda arg: True,
    "vanish": lambda arg: True,
}


def schedule(seed: int) -> list[tuple[float, str, object]]:
    rng = np.random.default_rng(seed)
    order = rng.permutation(len(FAULTS))
    slot = (WINDOW[1] - WINDOW[0]) / len(FAULTS)
    return [
        (WINDOW[0] + k * slot + float(rng.uniform(0, slot * 0.6)), *FAULTS[i])
        for k, i in enumerate(order)
    ]


def offsets(board: ChaosBoard):
    """The daemon's counter offset in force at each board sample (jumps move it)."""
    steps = sorted(
        (e["i"], e["daemon_offset"] + int(e["arg"])) for e in board.log if e["kind"] == "jump"
    )
    return lambda i: next((off for j, off in reversed(steps) if i >= j), 0)


@pytest.fixture
def recording_disk(tmp_path):
    """A small tmpfs for the recordings (None where mounting is not allowed)."""
    disk = tmp_path / "disk"
    disk.mkdir()
    r = subprocess.run(
        [
            "mount",
            "-t",
            "tmpfs",
            "-o",
            f"size={DISK_MB}m",
            f"insd-chaos-{uuid.uuid4().hex}",
            str(disk),
        ],
        capture_output=True,
    )
    if r.returncode != 0:
        yield None
        return
    try:
        yield disk
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=False)


def wait(cond, timeout: float, step: float = 0.05) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(step)
    return False


@pytest.mark.timeout(240)
def test_the_daemon_under_every_fault_at_once(daemon_factory, tmp_path, recording_disk):
    plan = schedule(SEED)
    note = f"seed {SEED}, schedule " + ", ".join(f"{k}({a}) at {t:.1f} s" for t, k, a in plan)
    link = str(tmp_path / "ttyCHAOS")
    board = ChaosBoard(link, SCENARIO, seed=SEED)
    disk = recording_disk
    rec_root = tmp_path / "rec" if disk is None else disk / "rec"
    d = daemon_factory(
        f'[source]\nkind = "serial"\nport = "{link}"\nreconnect_s = 0.2\n'
        "[daemon]\nreopen_backoff = [0.2, 0.5]\n"
        + (
            ""
            if disk is None
            else f'[recording]\ndirectory = "{rec_root}"\n'
            f"warn_free_mb = {WARN_MB}\nreserve_free_mb = {RESERVE_MB}\n"
        )
    )
    replies: list[tuple[str, dict | None]] = []
    known: list[tuple[str, dict]] = []  # (the survey's phase then, the reply)
    stop = threading.Event()

    def control_faults(kind: str) -> None:
        ctl = Control(d.control, timeout=5.0)
        if kind == "requests":
            from tests.test_control_hardening import ask

            for raw, _ in HOSTILE:
                replies.append(("request", ask(d, raw)))
        else:
            for m in BAD_MARKS:
                try:
                    replies.append(("mark", ctl.request("mark", **m)))
                except DaemonUnreachable:
                    replies.append(("mark", None))

    presses = [i for _, i in board.marks()]
    stop_presses = [i for k, i in board.marks() if k == "stop"]

    def fill_disk(entry: dict) -> None:
        """The disk full to the last byte until the recording has stopped, then freed,
        then a new survey (recorded again)."""
        ctl = Control(d.control, timeout=5.0)
        entry["survey"] = ctl.status()["survey"]
        if disk is None:
            entry["arg"] = "skipped: no tmpfs"
            return
        filler = disk / "filler"
        with open(filler, "wb") as f:
            try:
                while True:
                    f.write(b"\0" * 65536)
                    f.flush()
            except OSError:
                pass
        entry["stopped"] = wait(lambda: ctl.status()["recording"] is None, 5.0)
        filler.unlink()
        wait(lambda: (ctl.status()["disk_free_mb"] or 0) >= WARN_MB, 5.0)
        entry["new_survey"] = ctl.request("new-survey")
        entry["new_i"] = board.i

    def wrong_point() -> None:
        """1 s into the next stay, a known point 100 m north of the estimate."""
        at = (
            min((i for i in stop_presses if i > board.i + 0.2 * board.rate), default=board.n)
            + board.rate
        )
        while board.i < at and not stop.is_set():
            time.sleep(0.005)
        ctl = Control(d.control, timeout=5.0)
        st = ctl.status()
        x, y, z = st["position"]
        known.append((st["phase"], ctl.request("known-point", name="WRONG", r=[x + 100.0, y, z])))

    def inject() -> None:
        for t, kind, arg in plan:
            while board.i / board.rate < t and not stop.is_set():
                time.sleep(0.01)
            if arg == "press":
                at = min(i for i in presses if i > board.i + 0.4 * board.rate) - 0.3 * board.rate
                while board.i < at and not stop.is_set():
                    time.sleep(0.005)
                arg = 1.0
            # bytes sent while the link is away, or before the daemon has it open again,
            # are lost with it: garbage and a flipped bit go to a reader (and a full disk
            # waits for the link, so that no hole of another fault is cut by it)
            while (
                kind in ("garbage", "bitflip", "disk") and board.up_for < 1.5 and not stop.is_set()
            ):
                time.sleep(0.01)
            if stop.is_set():
                return
            if kind == "known-point":
                wrong_point()
                board.log.append({"kind": kind, "arg": arg, "i": board.i, "daemon_offset": 0})
            elif kind == "disk":
                entry = {"kind": kind, "arg": arg, "i": board.i, "daemon_offset": 0}
                board.log.append(entry)
                fill_disk(entry)
            elif kind in ("requests", "marks"):
                board.log.append({"kind": kind, "arg": arg, "i": board.i, "daemon_offset": 0})
                control_faults(kind)
            else:
                board.inject(kind, arg)

    injector = threading.Thread(target=inject, daemon=True)
    try:
        st = d.pump(until=lambda t, m: t == "status", timeout=60)
        assert st["device_error"] == "", st  # the port is open: now the board starts
        board.start()
        injector.start()
        d.pump(
            until=lambda t, m: t == "pos" and m["t"] > END + board.daemon_offset / board.rate,
            timeout=END + 30,
        )
        injector.join(5)
        status = d.ctl.status()
        assert d.terminate() < 2.0 and d.proc.returncode == 0, d.output()
    finally:
        stop.set()
        board.close()
    assert "Traceback" not in d.output(), d.output()
    assert len(board.log) == len(FAULTS), (note, board.log)

    # -- every request answered, every bad mark refused
    assert replies and all(r is not None and not r.get("accepted", r["ok"]) for _, r in replies), (
        note,
        replies,
    )
    assert sum(k == "mark" for k, _ in replies) == len(BAD_MARKS)
    # the wrong known point: refused, by the gate when the survey had the trailer stopped
    ((phase_then, kp),) = known
    assert kp["ok"] and not kp["accepted"], (note, kp)
    if phase_then == "stopped":
        assert (
            kp["detail"].startswith("WRONG: known point refused: 100.")
            and "chi-square" in kp["detail"]
        ), (note, kp)
    # the full disk: the recording stopped, the survey went on, a new one was recorded
    (full,) = [e for e in board.log if e["kind"] == "disk"]
    if disk is not None:
        assert full["stopped"] and full["new_survey"]["ok"], (note, full)

    # -- the status counts what was done to it
    assert status["counter_resets"] == 1 and status["reconnects"] >= 1, (note, status)
    # the garbage's 48 bytes and the flipped frame's 29 (a CRC error, or a broken frame
    # boundary when the bit hit SOF, LEN or EOF)
    assert status["invalid_bytes"] >= 48 + 29, (note, status)

    # -- positions: never valid after a fault that lost data, until the next stop; every
    #    valid one in the trailer's phase; valid again after the last fault
    off = offsets(board)

    def t_daemon(i: int) -> float:
        return (int(board.board.counter[min(i, board.n - 1)]) + off(i)) / board.rate

    marks = [(k, t_daemon(i)) for k, i in board.marks()]
    stops = [t for k, t in marks if k == "stop"]
    pos = d.messages("pos")
    t = np.array([m["t"] for m in pos])
    valid = np.array([m["valid"] for m in pos])
    faults = [
        t_daemon(e["i"])
        for e in board.log
        if e["kind"] in LOSES_DATA and LOSES_DATA[e["kind"]](e["arg"])
    ]
    holes = []  # (first, last) s of the holes in the daemon's own recording
    for r in find_recordings(rec_root):
        c = np.concatenate([b.counter for b in Recording(r, warn=False).frames()])
        holes += [
            (c[k] / board.rate, c[k + 1] / board.rate) for k in np.nonzero(np.diff(c) > 10)[0]
        ]
    assert len(holes) >= 3, (note, holes)  # the jump, the restart, the vanish at least
    # a fault from where it hit to the first stop after the data came back: a stop
    # pressed in a hole resolves nothing (the board's log has a fault's start only; the
    # hole it made, its end)
    spans = sorted([(tf, tf) for tf in faults] + holes)
    surveys = np.array([m["survey"] for m in pos])
    # (0.1 s either side: a restart's downtime is bridged by host time, within the read
    # period, so the board's samples land on the daemon's timebase that close); a fault
    # is its survey's (a new survey after it aligns afresh)
    for tf, tb in spans:
        nxt = min((s for s in stops if s > tb + 0.05), default=np.inf)
        hit = surveys[min(int(np.searchsorted(t, tf)), len(t) - 1)]
        bad = (t > tf + 0.1) & (t < nxt - 0.1) & valid & (surveys == hit)
        assert not bad.any(), (
            note,
            f"valid after the fault at {tf:.2f} s, before the stop at {nxt:.2f} s",
            [pos[k] for k in np.nonzero(bad)[0][:3]],
        )

    def phase(tt: float) -> str:
        ph = "align"
        for k, tm in marks:
            if tm <= tt:
                ph = "moving" if k == "go" else "stopped"
        return ph

    near = [tm for _, tm in marks]
    wrong = [
        m
        for m in pos
        if m["valid"]
        and m["phase"] != "align"
        and min(abs(m["t"] - tm) for tm in near) > 0.5
        and m["phase"] != phase(m["t"])
    ]
    assert not wrong, (note, wrong[:3])
    fast = [m for m in pos if m["valid"] and np.hypot(m["vx"], m["vy"]) > FAST]
    assert not fast, (note, fast[:3])
    # valid again from the stop that ends the first run of ROLL_S rolling (while the
    # survey is moving) after the last hole: a stay proves nothing (phasecheck); 1 s for
    # the trailer to get rolling and the detector's window (a run between ROLL_S and that
    # is not counted on: the next stop is asked for)
    last = max(tb for _, tb in spans)
    if "new_i" in full:  # the new survey after the full disk aligns afresh
        last = max(last, t_daemon(full["new_i"]))
    runs = [
        (tg, ts)
        for (kg, tg), (ks, ts) in zip(marks, marks[1:], strict=False)
        if kg == "go" and ks == "stop" and ts > last
    ]
    back = next(ts for tg, ts in runs if ts - max(tg, last) > ROLL_S + 1.0)
    assert valid[t > back + 1.5].all() and (t > back + 1.5).sum() > 10, (note, back)

    # -- every recorded frame replays to what was published
    streamed = {
        (m["survey"], m["seq"]): x
        for (tp, x), m in zip([g for g in d.got if g[0] == "pos"], pos, strict=True)
    }
    seg_streamed = {
        (json.loads(x)["survey"], json.loads(x)["seq"]): x for tp, x in d.got if tp == "seg"
    }
    frames = 0
    last_seq = {"pos": {}, "seg": {}}  # the last message of each a survey's recording gives
    for r in find_recordings(rec_root):
        frames += Recording(r, warn=False).n_frames
        for tp, x in replay_messages(r, ("pos", "seg")):
            key = (r.name, json.loads(x)["seq"])
            last_seq[tp][r.name] = max(last_seq[tp].get(r.name, -1), key[1])
            if tp == "pos" and key in streamed:
                assert streamed.pop(key) == x, (note, key)
            elif tp == "seg" and key in seg_streamed:
                assert seg_streamed.pop(key) == x, (note, key)
    # not recorded: only what the survey the disk stopped published after its last record
    cut = full.get("survey") if disk is not None else None
    unrecorded = [
        (tp, k)
        for tp, left in (("pos", streamed), ("seg", seg_streamed))
        for k in left
        if k[0] != cut or k[1] <= last_seq[tp].get(cut, -1)
    ]
    assert not unrecorded, (note, len(unrecorded), unrecorded[:3])
    assert frames > 0.7 * END * board.rate

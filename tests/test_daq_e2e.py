"""End to end with real processes: ``insd run`` as a subprocess on the fake board over a
pty, a real ZeroMQ subscriber, marks through the control socket, SIGTERM, and a replay of
the recording that equals, byte for byte, what was streamed."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import zmq

from daq.client import Control
from daq.post.playback import find_recordings, replay_messages

ROOT = Path(__file__).resolve().parents[1]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Daemon:
    """``insd run --config`` in a subprocess with a subscriber attached."""

    def __init__(
        self, tmp_path: Path, toml: str, env: dict | None = None, wrap: list[str] | None = None
    ):
        """``wrap``: a command that runs the daemon's (``setpriv ...``, ``chrt ...``)."""
        self.stream = f"tcp://127.0.0.1:{free_port()}"
        self.control = f"tcp://127.0.0.1:{free_port()}"
        self.nmea = f"tcp://127.0.0.1:{free_port()}"
        self.web = f"http://127.0.0.1:{free_port()}"  # the live page (daq.web)
        self.rec = tmp_path / "rec"
        cfg = tmp_path / "insd.toml"
        cfg.write_text(
            toml
            + f'\n[stream]\nendpoints = ["{self.stream}"]\nipc = false\n'
            + f'[control]\nendpoint = "{self.control}"\n'
            + ("" if "[recording]" in toml else f'[recording]\ndirectory = "{self.rec}"\n')
            + ("" if "[nmea]" in toml else f'[nmea]\nendpoint = "{self.nmea}"\n')
            + ("" if "[web]" in toml else f"[web]\nport = {self.web.rsplit(':', 1)[1]}\n")
        )
        env = dict(os.environ, PYTHONPATH=str(ROOT), **(env or {}))
        env.pop("NOTIFY_SOCKET", None)
        # appending: the daemon shares this file's offset, and output()'s seek(0) would
        # otherwise put its next line over the log's first ones
        self.log = open(tmp_path / "daemon.log", "a+")  # noqa: SIM115
        self.proc = subprocess.Popen(
            [
                *(wrap or []),
                sys.executable,
                "-m",
                "daq.cli",
                "run",
                "--config",
                str(cfg),
                "--no-status-line",
            ],
            cwd=ROOT,
            env=env,
            stdout=self.log,
            stderr=subprocess.STDOUT,
        )
        self.ctx = zmq.Context()
        self.sub = self.ctx.socket(zmq.SUB)
        self.sub.setsockopt(zmq.SUBSCRIBE, b"")
        self.sub.setsockopt(zmq.RCVHWM, 0)
        self.sub.connect(self.stream)
        self.got: list[tuple[str, bytes]] = []
        self.ctl = Control(self.control, timeout=5.0, context=self.ctx)

    def pump(self, seconds: float = 0.0, until=None, timeout: float = 30.0) -> dict | None:
        """Receive for ``seconds``, or until ``until(topic, msg)`` is true (returns msg)."""
        end = time.monotonic() + (seconds if until is None else timeout)
        while time.monotonic() < end:
            if self.proc.poll() is not None:
                raise AssertionError(f"daemon exited {self.proc.returncode}:\n{self.output()}")
            if self.sub.poll(50):
                topic, data = self.sub.recv_multipart()
                self.got.append((topic.decode(), data))
                if until is not None:
                    m = json.loads(data)
                    if until(topic.decode(), m):
                        return m
        if until is not None:
            raise AssertionError(f"timed out waiting; daemon said:\n{self.output()}")
        return None

    def messages(self, topic: str) -> list[dict]:
        return [json.loads(d) for t, d in self.got if t == topic]

    def output(self) -> str:
        self.log.flush()
        self.log.seek(0)
        return self.log.read()

    def terminate(self) -> float:
        t0 = time.monotonic()
        self.proc.send_signal(signal.SIGTERM)
        self.proc.wait(5.0)
        dt = time.monotonic() - t0
        while self.sub.poll(200):
            topic, data = self.sub.recv_multipart()
            self.got.append((topic.decode(), data))
        return dt

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self.sub.close(0)
        self.ctx.term()
        self.log.close()


@pytest.fixture
def daemon_factory(tmp_path):
    made = []

    def make(toml, env=None, wrap=None):
        d = Daemon(tmp_path, toml, env, wrap)
        made.append(d)
        return d

    yield make
    for d in made:
        d.close()


# real time (a software mark is "now"), the button left to the control socket
NO_BUTTON = """
[source]
kind = "fake"
pace = "realtime"
[button]
source = "none"
"""


def test_stream_marks_sigterm_and_a_replay_equal_to_the_stream(daemon_factory):
    d = daemon_factory(NO_BUTTON)
    d.pump(until=lambda t, m: t == "status" and m["device"] == "streaming")
    d.pump(until=lambda t, m: t == "pos" and m["phase"] == "align")
    go = d.ctl.mark("go")
    assert go["ok"] and go["accepted"], go
    d.pump(until=lambda t, m: t == "pos" and m["phase"] == "moving" and m["t"] > go["t"] + 2)
    stop = d.ctl.mark("stop")
    assert stop["ok"] and stop["accepted"], stop
    seg = d.pump(until=lambda t, m: t == "seg")
    assert seg["index"] == 1 and seg["t_go"] >= go["t"] and seg["t_stop"] >= stop["t"] - 0.01
    twice = d.ctl.mark("stop")  # a second stop contradicts the survey: rejected, no crash
    assert twice["ok"] and not twice["accepted"]
    rej = d.pump(until=lambda t, m: t == "event" and m["kind"] == "stop" and not m["accepted"])
    assert "stop without a go" in rej["detail"]
    st = d.ctl.status()
    assert st["ok"] and st["marks"] == 2 and st["marks_rejected"] == 1 and st["segment"] == 1
    bad = d.ctl.request("dance")
    assert not bad["ok"] and "unknown command" in bad["error"]
    assert not d.ctl.mark("sideways")["ok"]
    # the same through the command line tools
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cli = [sys.executable, "-m", "daq.cli"]
    r = subprocess.run(
        [*cli, "status", "-e", d.control],
        env=env,
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 0 and "segment 1" in r.stdout and "streaming" in r.stdout, r.stderr
    r = subprocess.run(
        [*cli, "subscribe", "-e", d.stream, "-t", "status", "-n", "2", "--validate"],
        env=env,
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=30,
    )
    lines = [json.loads(x) for x in r.stdout.splitlines()]
    assert r.returncode == 0 and [x["topic"] for x in lines] == ["status", "status"]
    r = subprocess.run(
        [*cli, "mark", "stop", "-e", d.control],
        env=env,
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 1 and json.loads(r.stdout)["accepted"] is False  # still stopped
    d.pump(0.3)
    assert d.terminate() < 2.0
    assert d.proc.returncode == 0, d.output()

    pos = d.messages("pos")
    assert len(pos) > 100
    seqs = [m["seq"] for m in pos]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))  # nothing lost on the way
    assert {m["phase"] for m in pos} >= {"align", "moving", "stopped"}
    # every message validates against its model
    from daq.payloads import parse

    for t, data in d.got[:50] + d.got[-50:]:
        parse(t, data)

    surveys = {m["survey"] for m in pos}
    dirs = {p.name: p for p in find_recordings(d.rec)}
    assert surveys <= set(dirs)
    streamed = {
        (m["survey"], m["seq"]): data
        for (t, data), m in zip([g for g in d.got if g[0] == "pos"], pos, strict=True)
    }
    streamed_seg = [data for t, data in d.got if t == "seg"]
    matched, replay_seg = 0, []
    for sid in surveys:
        meta = json.loads((dirs[sid] / "meta.json").read_text())
        assert meta["complete"]  # closed cleanly by SIGTERM
        for t, data in replay_messages(dirs[sid], ("pos", "seg")):
            if t == "seg":
                replay_seg.append(data)
                continue
            key = (sid, json.loads(data)["seq"])
            if key in streamed:
                assert streamed.pop(key) == data  # bit for bit: same bytes
                matched += 1
    assert not streamed, f"{len(streamed)} streamed positions the replay did not give"
    assert matched == len(pos)
    assert replay_seg[: len(streamed_seg)] == streamed_seg


def test_a_vanishing_device_is_reported_reopened_and_invalidates_until_the_next_stop(
    daemon_factory,
):
    d = daemon_factory(
        """
[source]
kind = "fake"
pace = "realtime"
[source.faults]
vanish_at = 12.0
vanish_for = 1.0
"""
    )
    d.pump(until=lambda t, m: t == "event" and m["detail"].endswith("-> lost"), timeout=30)
    st = d.ctl.status()
    assert st["device"] == "lost"
    d.pump(until=lambda t, m: t == "event" and m["detail"] == "lost -> streaming", timeout=10)
    back = d.pump(until=lambda t, m: t == "status", timeout=3)
    assert back["device"] == "streaming" and back["reconnects"] >= 1
    seg = d.pump(until=lambda t, m: t == "seg", timeout=20)
    assert seg["index"] == 1 and not seg["valid"]
    after = d.pump(until=lambda t, m: t == "pos" and m["t"] > seg["t_stop"] + 0.5, timeout=5)
    assert after["valid"] and after["phase"] == "stopped"
    assert d.terminate() < 2.0 and d.proc.returncode == 0
    gaps = [m for m in d.messages("event") if m["kind"] == "gap"]
    # the loss itself, and maybe frames lost with the pty's buffer (a counter gap)
    assert gaps[0]["detail"].startswith("device lost") and 11.9 < gaps[0]["t"] < 14.5
    assert all(11.9 < g["t"] < 14.5 for g in gaps)
    dev = [m["detail"] for m in d.messages("event") if m["kind"] == "device"]
    assert any("-> lost" in x for x in dev) and any("lost -> streaming" in x for x in dev)
    pos = [m for m in d.messages("pos") if m["survey"] == seg["survey"]]
    moving_after_gap = [m for m in pos if gaps[0]["t"] <= m["t"] <= seg["t_stop"]]
    assert moving_after_gap and not any(m["valid"] for m in moving_after_gap)
    assert all(m["valid"] for m in pos if m["t"] < gaps[0]["t"])
    # nothing recorded before the vanish was lost: the recording is continuous up to it

    from daq.record.recorder import Recording

    (rec_dir,) = find_recordings(d.rec)
    c = np.concatenate([b.counter for b in Recording(rec_dir).frames()])
    assert c[0] == 0 and np.all(np.diff(c[c < 12 * 500]) == 1)


def test_a_survey_of_an_uncompiled_daemon_replays_to_its_bytes_compiled(daemon_factory):
    """The daemon running the loops' source (``INSD_PURE=1``: an install without a C
    compiler; the paper's method, which keeps up with 500 Hz so), this process the
    compiled modules: the replay gives the streamed bytes, with no mode noted in the
    recording and no child process (the smoother's bits: tests/test_kernels.py)."""
    d = daemon_factory(NO_BUTTON + '[navigation]\nstrategy = "stop-and-go"\n', {"INSD_PURE": "1"})
    d.pump(until=lambda t, m: t == "pos" and m["phase"] == "align")
    go = d.ctl.mark("go")
    d.pump(until=lambda t, m: t == "pos" and m["phase"] == "moving" and m["t"] > go["t"] + 2)
    d.ctl.mark("stop")
    d.pump(until=lambda t, m: t == "seg")
    d.pump(0.3)
    assert d.terminate() < 2.0 and d.proc.returncode == 0, d.output()
    from ins import kernels

    assert all(kernels.compiled().values())  # this test process runs compiled loops
    streamed = {(t, json.loads(x)["seq"]): x for t, x in d.got if t in ("pos", "seg")}
    assert sum(t == "seg" for t, _ in streamed) == 1
    matched = 0
    for rec in find_recordings(d.rec):
        assert "kernels" not in json.loads((rec / "meta.json").read_text())
        for t, x in replay_messages(rec, ("pos", "seg")):
            key = (t, json.loads(x)["seq"])
            if key in streamed:
                assert streamed.pop(key) == x
                matched += 1
    assert not streamed and matched > 100


def test_a_recording_cut_off_by_a_kill_replays_up_to_its_last_whole_record(daemon_factory):
    import warnings

    from daq.record.recorder import RecordingWarning

    d = daemon_factory(NO_BUTTON)
    d.pump(until=lambda t, m: t == "pos" and m["t"] > 2.0)
    assert d.ctl.mark("go")["accepted"]
    d.pump(1.5)  # > fsync interval: some of it is on disk
    d.proc.kill()  # power loss: no clean close
    d.proc.wait(5)
    # the survey that was running when the power went (earlier laps were closed cleanly)
    cut = [
        r
        for r in find_recordings(d.rec)
        if not json.loads((r / "meta.json").read_text())["complete"]
    ]
    assert len(cut) == 1
    rec_dir = cut[0]
    streamed = {
        json.loads(x)["seq"]: x
        for t, x in d.got
        if t == "pos" and json.loads(x)["survey"] == rec_dir.name
    }
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        replayed = [x for t, x in replay_messages(rec_dir, ("pos",))]
    assert any(issubclass(x.category, RecordingWarning) for x in w)
    assert len(replayed) > 100
    # what was replayed is exactly what was streamed, up to where the recording ends
    common = [x for x in replayed if json.loads(x)["seq"] in streamed]
    assert len(common) > 50
    assert all(streamed[json.loads(x)["seq"]] == x for x in common)
    assert json.loads(common[-1])["seq"] > json.loads(common[0])["seq"]


def test_a_known_point_at_a_stop_pulls_the_republished_segments_to_it_and_replays(
    daemon_factory, tmp_path
):
    """The smoother in the daemon, on the fake board's own button: a control point sent
    while stopped on it is a position update, the next stop republishes the segments
    since with the closure spread, and the replay does the same, byte for byte."""
    (tmp_path / "points.toml").write_text("[points.BM0]\nnorth = 0\nwest = 0\nup = 0\n")
    d = daemon_factory(
        f"""
[source]
kind = "fake"
pace = "realtime"
interval = 5.0
stay = 4.0
[navigation]
strategy = "smoother"
known_points = "{tmp_path / "points.toml"}"
"""
    )
    d.pump(until=lambda t, m: t == "pos" and m["phase"] == "align", timeout=60)
    early = d.ctl.request("known-point", name="BM0")  # aligning: the start is the origin
    assert early["ok"] and not early["accepted"] and "align" in early["detail"]
    assert not d.ctl.request("known-point", name="BM9")["ok"]  # not in the table
    for bad in ({"r": [1, "a", 2]}, {"r": [1, 2]}, {"r": [1, 2, 3], "sigma": True}, {}):
        reply = d.ctl.request("known-point", **({"name": "X"} | bad if bad else {}))
        assert not reply["ok"] and "known-point" in reply["error"], reply
    first = d.pump(until=lambda t, m: t == "seg" and m["index"] == 1, timeout=40)
    d.pump(until=lambda t, m: t == "pos" and m["phase"] == "stopped", timeout=5)
    # a control point 2 cm north of where the filter thinks the trailer stands now
    # (the ZUPTs of the stay still move it by millimetres), known far better than the
    # filter knows its position after 5 m (about 1 cm an axis: 5 cm would be refused by
    # the known point's gate)
    x, y, z = d.ctl.status()["position"]
    r = [x + 0.02, y, z]
    kp = d.ctl.request("known-point", name="BM1", r=r, sigma=0.0005)
    assert kp["ok"] and kp["accepted"], kp
    import re

    off = re.search(r"([0-9.]+) m horizontally and", kp["detail"])
    assert off and abs(float(off.group(1)) - 0.02) < 0.003 and "1-sigma" in kp["detail"], kp
    d.pump(until=lambda t, m: t == "pos" and m["phase"] == "moving", timeout=10)
    moving = d.ctl.request("known-point", name="BM0")
    assert moving["ok"] and not moving["accepted"] and "moving" in moving["detail"]
    d.pump(until=lambda t, m: t == "seg" and m["index"] == 2, timeout=30)
    assert d.terminate() < 2.0 and d.proc.returncode == 0, d.output()

    segs = [m for m in d.messages("seg") if m["survey"] == first["survey"]]
    again = [m for m in segs if m["index"] == 1 and m["seq"] > first["seq"]]
    assert len(again) == 1  # republished with the closure
    end0, end1 = np.array(first["end"]), np.array(again[0]["end"])
    assert np.linalg.norm(end1[:2] - np.array(r[:2])) < 0.005, (end0, end1, r)
    assert 0.015 < end1[0] - end0[0] < 0.025
    # the segment's start (the trailer at the origin) moved far less than its end
    assert np.linalg.norm(np.array(again[0]["pos"][0]) - first["pos"][0]) < 0.01
    events = [m for m in d.messages("event") if m["kind"] == "known-point"]
    assert [e["accepted"] for e in events] == [False, True, False]
    (rec_dir,) = [p for p in find_recordings(d.rec) if p.name == first["survey"]]
    streamed = {
        json.loads(x)["seq"]: x
        for t, x in d.got
        if t == "seg" and json.loads(x)["survey"] == rec_dir.name
    }
    replayed = {json.loads(x)["seq"]: x for t, x in replay_messages(rec_dir, ("seg",))}
    assert len(streamed) == 3 and all(replayed[k] == x for k, x in streamed.items())
    # every attempt is recorded, the rejected ones too, and replays the same way
    ev = [json.loads(x) for t, x in replay_messages(rec_dir, ("event",))]
    assert [e["accepted"] for e in ev if e["kind"] == "known-point"] == [False, True, False]
    # adjusted as a whole in the office: the closure's report from the recording
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "daq.cli",
            "adjust",
            str(rec_dir),
            "--json",
            "--stops",
            str(tmp_path / "stops.csv"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    adjusted = json.loads(out.stdout)
    (c,) = adjusted["adjustment"]["closures"]
    assert c["name"] == "BM1" and abs(c["misclosure_h"] - 0.02) < 0.003
    assert c["residual_h"] < 0.003 and c["test"] < c["bound"]
    assert not [p for p in adjusted["problems"] if p.startswith("known point BM1 ")]
    assert "BM1" in (tmp_path / "stops.csv").read_text()


LOOP_ROUTE = """name = "lollipop"
bend_radius = 1.0
vertical_curve = 1.0
[[waypoint]]
x = 0.0
y = 0.0
z = 0.0
[[waypoint]]
x = 10.0
y = 0.0
z = 0.0
[[waypoint]]
x = 10.0
y = 6.0
z = 0.0
[[waypoint]]
x = 4.0
y = 6.0
z = 0.0
[[waypoint]]
x = 4.0
y = 0.0
z = 0.0
"""


def test_a_loop_closure_marked_at_a_stop_pulls_the_traverse_to_it_and_replays(
    daemon_factory, tmp_path
):
    """`insd mark same N` on the daemon: the fake trailer's route ends where its first stop
    was (4 m along its first leg). A loop closure on a far stop is refused as a blunder,
    one on no stop yet or while moving is refused with the reason; on stop 1 at the end
    it is taken, the segments since are republished pulled to it, the recording replays
    to the same bytes and `insd adjust` reports the loop's misclosure and residual."""
    from daq.cli import main

    assert main(["mark", "same"]) == 2  # which stop: said before any request
    assert main(["mark", "go", "3"]) == 2
    route = tmp_path / "lollipop.toml"
    route.write_text(LOOP_ROUTE)
    d = daemon_factory(
        f"""
[source]
kind = "fake"
pace = "realtime"
route = "{route}"
interval = 4.0
stay = 4.0
final_stay = 30.0
[navigation]
strategy = "smoother"
"""
    )
    first = d.pump(until=lambda t, m: t == "seg" and m["index"] == 1, timeout=60)
    assert not d.ctl.request("same-as", stop="1")["ok"]  # malformed: said, nothing done
    ahead = d.ctl.request("same-as", stop=5)
    assert ahead["ok"] and not ahead["accepted"] and "no such stop yet" in ahead["detail"]
    d.pump(until=lambda t, m: t == "pos" and m["phase"] == "moving", timeout=10)
    moving = d.ctl.request("same-as", stop=1)
    assert moving["ok"] and not moving["accepted"] and "moving" in moving["detail"]
    d.pump(until=lambda t, m: t == "seg" and m["index"] == 3, timeout=40)
    d.pump(until=lambda t, m: t == "pos" and m["phase"] == "stopped", timeout=5)
    far = d.ctl.request("same-as", stop=1)  # stop 3 is 8 m from stop 1
    assert far["ok"] and not far["accepted"] and "a wrong stop number?" in far["detail"], far
    # the end of the route: back on stop 1's place
    d.pump(until=lambda t, m: t == "seg" and m["index"] == 7, timeout=60)
    d.pump(until=lambda t, m: t == "pos" and m["phase"] == "stopped", timeout=10)
    time.sleep(1.0)
    r = subprocess.run(
        [sys.executable, "-m", "daq.cli", "mark", "same", "1", "-e", d.control],
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
        capture_output=True,
        text=True,
        timeout=30,
    )
    loop = json.loads(r.stdout)
    assert r.returncode == 0 and loop["accepted"] and "same place as stop 1" in loop["detail"]
    # republished while the trailer still stands there, the last stop's segment too
    last = d.pump(until=lambda t, m: t == "seg" and m["index"] == 7 and m["seq"] > 6, timeout=10)
    assert d.terminate() < 2.0 and d.proc.returncode == 0, d.output()
    # the segments of the last max_history (60 s) republished once, in order, the last
    # one pulled towards stop 1's place (the estimate about a centimetre off it before)
    segs = [m for m in d.messages("seg") if m["survey"] == first["survey"]]
    again = [m["index"] for m in segs[7:]]
    assert [m["index"] for m in segs[:7]] == [1, 2, 3, 4, 5, 6, 7]
    assert again == list(range(again[0], 8)) and again[0] < 7
    assert segs[-1]["seq"] == last["seq"]
    s1, s7 = np.array(segs[0]["end"][:2]), np.array(segs[6]["end"][:2])
    assert np.linalg.norm(np.array(last["end"][:2]) - s1) < 0.5 * np.linalg.norm(s7 - s1)
    events = [m for m in d.messages("event") if m["kind"] == "same-as"]
    assert [e["accepted"] for e in events] == [False, False, False, True]
    (rec_dir,) = [p for p in find_recordings(d.rec) if p.name == first["survey"]]
    streamed = {
        json.loads(x)["seq"]: x
        for t, x in d.got
        if t == "seg" and json.loads(x)["survey"] == rec_dir.name
    }
    replayed = {json.loads(x)["seq"]: x for t, x in replay_messages(rec_dir, ("seg",))}
    assert set(streamed) <= set(replayed)
    assert all(replayed[k] == x for k, x in streamed.items())
    out = subprocess.run(
        [sys.executable, "-m", "daq.cli", "adjust", str(rec_dir), "--json"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    adjusted = json.loads(out.stdout)["adjustment"]
    (lp,) = adjusted["loops"]
    assert lp["stop_same"] == 1 and lp["residual_h"] < lp["misclosure_h"], lp


def test_the_daemon_on_a_can_board_through_an_slcan_adapter(daemon_factory):
    """The fake board's CAN layout through an SLCAN adapter on a pty, python-can's
    slcan interface in the daemon: positions stream, the board's button marks the go,
    and the recording replays to the same bytes."""
    d = daemon_factory('[source]\nkind = "fake"\npace = "realtime"\ntransport = "slcan"\n')
    d.pump(until=lambda t, m: t == "status" and m["device"] == "streaming", timeout=30)
    go = d.pump(until=lambda t, m: t == "event" and m["kind"] == "go", timeout=30)
    assert go["accepted"] and go["source"] == "din"
    d.pump(until=lambda t, m: t == "pos" and m["phase"] == "moving" and m["t"] > go["t"] + 1)
    st = d.ctl.status()
    assert st["crc_errors"] == 0 and st["ring_overflows"] == 0
    # the board's rate gets through: in some second of the run, not in the one before
    # the check (python-can's slcan reads a byte at a time, and on a loaded machine the
    # daemon then falls behind for a while and catches up)
    rates = [m["sample_rate"] for m in d.messages("status") if m["device"] == "streaming"]
    assert max(rates) > 400, rates
    assert d.terminate() < 2.0 and d.proc.returncode == 0, d.output()
    pos = d.messages("pos")
    assert all(m["valid"] for m in pos)
    (rec_dir,) = find_recordings(d.rec)
    streamed = {json.loads(x)["seq"]: x for t, x in d.got if t == "pos"}
    replayed = {json.loads(x)["seq"]: x for t, x in replay_messages(rec_dir, ("pos",))}
    assert len(streamed) > 100 and all(replayed[k] == x for k, x in streamed.items())


def test_an_nmea_port_in_use_stops_the_daemon_before_anything_starts(daemon_factory):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen(1)
        port = busy.getsockname()[1]
        d = daemon_factory(
            f'[source]\nkind = "fake"\n[nmea]\nendpoint = "tcp://127.0.0.1:{port}"\n'
        )
        assert d.proc.wait(20) == 1
    out = d.output()
    assert f"nmea.endpoint: tcp://127.0.0.1:{port}: port {port} is in use" in out, out
    assert not list(d.rec.glob("*/stream.rec"))  # no survey was started

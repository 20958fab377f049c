"""The control socket against hostile requests, on the real daemon: every request is
answered or refused, and the daemon carries on streaming after each."""

from __future__ import annotations

import json

import pytest
import zmq

from tests.test_daq_e2e import NO_BUTTON


def ask(d, *frames: bytes, timeout: float = 5.0) -> dict | None:
    """Send one message (its frames) on a fresh REQ socket; the reply, None if none came."""
    s = d.ctx.socket(zmq.REQ)
    s.setsockopt(zmq.LINGER, 0)
    s.connect(d.control)
    try:
        s.send_multipart(list(frames))
        if not s.poll(int(timeout * 1000)):
            return None
        return json.loads(s.recv())
    finally:
        s.close()


HOSTILE = [
    (b"[" * 1000 + b"]" * 1000, "nested too deeply"),  # the 2 kB request
    (b"{" * 1500, "not JSON"),
    (b'{"a":' * 600 + b"1" + b"}" * 600, "unknown command"),  # deep, under the limits
    (b"[" * 5000, "too long"),
    (b" " * 5000 + b'{"cmd":"status"}', "too long"),
    (b"\xff\xfe\x00\x01", "not UTF-8"),
    ('{"cmd": "stat\u00fcs"}'.encode("latin-1"), "not UTF-8"),
    (b"", "not JSON"),
    (b"[1, 2, 3]", "JSON object"),
    (b'"status"', "JSON object"),
    (b"42", "JSON object"),
    (b"null", "JSON object"),
    (b'{"cmd": ["status"]}', "unknown command"),
    (b'{"cmd": "' + b"x" * 3000 + b'"}', "unknown command"),
    (b'{"cmd": "mark", "kind": "stop", "t": NaN}', "NaN is not JSON"),
    (b'{"cmd": "mark", "kind": "stop", "t": Infinity}', "Infinity is not JSON"),
    (b'{"cmd": "mark", "kind": {"a": 1}}', "mark kind"),
    (b'{"cmd": "known-point", "name": ["BM1"]}', "known-point"),
    (
        b'{"cmd": "known-point", "name": "X", "r": [1e308, -1e308, 1e308], "sigma": -1}',
        "known-point",
    ),
]


@pytest.mark.timeout(300)
def test_hostile_requests_are_refused_and_the_daemon_carries_on(daemon_factory):
    d = daemon_factory(NO_BUTTON)
    d.pump(until=lambda t, m: t == "status" and m["device"] == "streaming", timeout=60)
    for raw, says in HOSTILE:
        reply = ask(d, raw)
        assert reply is not None and reply["ok"] is False, (raw[:60], reply)
        assert says in reply["error"], (raw[:60], reply)
        assert d.proc.poll() is None, d.output()
    # more than one frame: refused, and the socket still answers the next request
    reply = ask(d, b'{"cmd": "status"}', b"trailing")
    assert reply == {"ok": False, "error": "a request is one message frame, not 2"}
    # a flood of 2 MB is never read: the sender is cut off without a reply
    assert ask(d, b"[" * (2 << 20), timeout=2.0) is None
    st = ask(d, b'{"cmd": "status"}')
    assert st["ok"] and st["device"] == "streaming"
    # and it still streams and marks
    seq = d.pump(until=lambda t, m: t == "pos", timeout=5)["seq"]
    d.pump(until=lambda t, m: t == "pos" and m["seq"] > seq + 20, timeout=5)
    go = d.ctl.mark("go")
    assert go["ok"] and go["accepted"], go
    assert d.terminate() < 2.0 and d.proc.returncode == 0, d.output()
    assert "Traceback" not in d.output()

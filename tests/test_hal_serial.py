"""Serial backends end to end over a real pseudo-terminal (pyserial on the slave)."""

from __future__ import annotations

import os
import threading
import time

import numpy as np
import pytest

from hal.frames import FrameBlock
from hal.protocol_ascii import encode_lines
from hal.protocol_binary import encode_frames
from hal.pty import PtyPair
from hal.source import SourceError, open_source


def frames(n, start=0):
    rng = np.random.default_rng(n)
    return (
        np.arange(start, start + n),
        rng.integers(0, 2, n),
        rng.integers(-(1 << 23), 1 << 23, (n, 6)),
    )


def read_n(src, n, timeout=5.0):
    got, deadline = [], time.monotonic() + timeout
    while sum(map(len, got)) < n and time.monotonic() < deadline:
        got.append(src.read(1000, timeout=0.1))
    return FrameBlock.concat(got)


@pytest.mark.parametrize("kind,enc", [("serial", encode_frames), ("serial-ascii", encode_lines)])
def test_frames_over_a_pty(kind, enc):
    c, d, x = frames(2000)
    with PtyPair() as pty:
        src = open_source({"kind": kind, "port": pty.path, "baud": 460800})
        try:
            wire = b"\x00garbage" + enc(c, d, x)
            t0 = time.monotonic()
            threading.Thread(target=pty.write, args=(wire,), daemon=True).start()
            blk = read_n(src, 2000)
        finally:
            src.close()
    assert np.array_equal(blk.counter, c) and np.array_equal(blk.counts, x)
    assert np.all(blk.host_time >= t0) and np.all(np.diff(blk.host_time) >= 0)
    h = src.health()
    assert h["frames"] == 2000 and h["invalid_bytes"] == 8 and h["crc_errors"] == 0


def test_exclusive_open_refuses_a_second_reader():
    with PtyPair() as pty:
        a = open_source({"kind": "serial", "port": pty.path})
        try:
            with pytest.raises(SourceError):
                open_source({"kind": "serial", "port": pty.path, "exclusive": True})
        finally:
            a.close()


def test_missing_port_is_a_clear_error():
    with pytest.raises(SourceError, match="does-not-exist"):
        open_source({"kind": "serial", "port": "/dev/serial/by-id/does-not-exist"})


def test_device_vanishes_and_comes_back_behind_its_by_id_link(tmp_path):
    link = str(tmp_path / "usb-insd_ADC6_0001-if00-port0")
    pty = PtyPair(link=link)
    src = open_source({"kind": "serial", "port": link, "reconnect_s": 0.05})
    try:
        c, d, x = frames(200)
        pty.write(encode_frames(c[:100], d[:100], x[:100]))
        first = read_n(src, 100)
        pty.vanish()
        for _ in range(5):
            src.read(100, timeout=0.05)  # notices the loss
        pty.reappear()
        deadline = time.monotonic() + 3
        while src.health()["reconnects"] == 0 and time.monotonic() < deadline:
            src.read(100, timeout=0.05)
        pty.write(encode_frames(c[100:], d[100:], x[100:]))
        second = read_n(src, 100)
    finally:
        src.close()
        pty.close()
    assert len(first) == 100 and np.array_equal(second.counter, c[100:])
    h = src.health()
    assert h["read_errors"] >= 1 and h["reconnects"] == 1
    assert not os.path.exists(link)

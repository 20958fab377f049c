"""CAN boards: the shipped DBC, pairing by counter, over python-can virtual and slcan."""

from __future__ import annotations

import threading
import time

import can
import cantools
import numpy as np

from hal.can_source import DEFAULT_DBC, CanDecoder, encode_can
from hal.frames import FrameBlock
from hal.pty import PtyPair
from hal.slcan import SlcanAdapter, slcan_frame
from hal.source import open_source


def samples(n, start=0):
    rng = np.random.default_rng(n)
    counts = rng.integers(-(1 << 15), 1 << 15, (n, 6)) << 8
    return np.arange(start, start + n), rng.integers(0, 2, n), counts


def test_vectorised_decode_agrees_with_cantools():
    db = cantools.database.load_file(str(DEFAULT_DBC))
    c, d, x = samples(50, start=4090)
    msgs = encode_can(c % 4096, d, x)
    blk = CanDecoder().feed([m[0] for m in msgs], [m[1] for m in msgs])
    assert len(blk) == 50
    for k, (fid, data) in enumerate(msgs):
        ref = db.decode_message(fid, data)
        row = k // 2
        assert ref["counter"] == blk.counter[row] % 4096 and ref["din"] == blk.din[row]
        for name, v in ref.items():
            if name.startswith("ch"):
                assert blk.counts[row, int(name[2:])] == v << 8


def test_a_lone_frame_is_not_a_sample():
    first = encode_can([7], [0], [[1] * 6])[0]
    dec = CanDecoder(stale_frames=4)
    assert len(dec.feed([first[0]], [first[1]])) == 0
    later = encode_can(np.arange(8, 20), np.zeros(12), np.zeros((12, 6)))
    dec.feed([m[0] for m in later], [m[1] for m in later])
    assert dec.health.missing_partner == 1


def test_pairs_by_counter_across_wraps_and_counts_missing_partners():
    c, d, x = samples(10000)
    msgs = encode_can(c % 4096, d, x)
    del msgs[2001]  # the rate frame of sample 1000 is lost
    msgs[5000], msgs[5003] = msgs[5003], msgs[5000]  # reordered on the bus
    msgs.insert(300, (0x7FF, b"\x00" * 8))  # somebody else's frame
    dec = CanDecoder()
    ids = [m[0] for m in msgs]
    pl = [m[1] for m in msgs]
    blk = FrameBlock.concat(
        [dec.feed(ids[i : i + 500], pl[i : i + 500], i * 0.001) for i in range(0, len(ids), 500)]
    )
    assert len(blk) == 9999 and 1000 not in blk.counter
    assert np.array_equal(blk.counter[-5:], c[-5:])  # widened through two 12-bit wraps
    mask = blk.counter != 1000
    ref = np.delete(x, 1000, axis=0)
    assert np.array_equal(blk.counts, ref) and mask.all()
    h = dec.health
    assert h.missing_partner == 1 and h.unknown_messages == 1 and h.counter_gaps == 1


def read_n(src, n, timeout=5.0):
    got, deadline = [], time.monotonic() + timeout
    while sum(map(len, got)) < n and time.monotonic() < deadline:
        got.append(src.read(1000, timeout=0.05))
    return FrameBlock.concat(got)


def test_over_the_python_can_virtual_bus():
    c, d, x = samples(500)
    src = open_source({"kind": "can", "interface": "virtual", "channel": "insd-test"})
    board = can.Bus(interface="virtual", channel="insd-test")
    try:
        for fid, data in encode_can(c % 4096, d, x):
            board.send(can.Message(arbitration_id=fid, data=data, is_extended_id=False))
        board.send(can.Message(is_error_frame=True))
        blk = read_n(src, 500)
    finally:
        board.shutdown()
        src.close()
    assert np.array_equal(blk.counter, c) and np.array_equal(blk.counts, x)
    assert src.health()["bus_errors"] == 1


def test_slcan_frame_format():
    assert slcan_frame(0x100, bytes.fromhex("0102030405060708")) == b"t10080102030405060708\r"


def test_over_slcan_on_a_pty():
    c, d, x = samples(300)
    with PtyPair() as pty:
        adapter = SlcanAdapter(pty)
        src = open_source(
            {"kind": "can", "interface": "slcan", "channel": pty.path, "bitrate": 500000}
        )
        try:
            assert adapter.is_open.wait(2.0)
            assert b"S6" in adapter.commands  # 500 kbit/s
            # 13 kB, more than a pty holds: the host reads while the adapter writes
            sent = []
            th = threading.Thread(
                target=lambda: sent.append(adapter.send(encode_can(c % 4096, d, x), timeout=5.0))
            )
            th.start()
            blk = read_n(src, 300)
            th.join(10.0)
            assert sent and sent[0] > 4096
        finally:
            src.close()
            adapter.close()
    assert np.array_equal(blk.counter, c) and np.array_equal(blk.counts, x)
    assert np.array_equal(blk.din, d)

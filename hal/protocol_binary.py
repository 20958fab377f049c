"""Binary protocol v1 of the serial ADC boards: encoder and streaming decoder.

Frame (little-endian fields; see docs/protocol.md)::

    0      1     2..5        6..7     8 .. 8+3N-1          +2            +1
    SOF    LEN   counter u32 din u16  N x count i24         CRC-16 (BE)   EOF
    0xA5   6+3N                                             over LEN..counts  0x5A

For N = 6 channels a frame is 29 bytes; at 500 Hz that is 14,500 B/s = 145 kbit/s
on an 8N1 line: 115200 baud is too slow, 230400 the minimum, 460800 the default.

CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor), sent
high byte first, so the CRC over LEN..CRC inclusive is zero for a good frame.
``binascii.crc_hqx`` computes exactly this at C speed.
"""

from __future__ import annotations

import binascii

import numpy as np

import ins  # noqa: F401 - first: its import finder keeps a stale build of hal.wire out
from hal import wire
from hal.frames import DEFAULT_RATE_HZ, FrameBlock
from hal.health import CounterTrack, Health
from hal.wire import EOF, FIXED, SOF, frame_length

COUNTER_BITS = 32


def crc16_ccitt(data: bytes, init: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE of ``data`` (check value of b"123456789" is 0x29B1)."""
    return binascii.crc_hqx(data, init)


def encode_frames(counter, din, counts) -> bytes:
    """Encode k frames: ``counter`` (k,) ints (taken modulo 2**32), ``din`` (k,)
    uint16, ``counts`` (k, nch) ints clipped to the signed 24-bit range."""
    counts = np.atleast_2d(np.asarray(counts, dtype=np.int64))
    k, nch = counts.shape
    L = frame_length(nch)
    out = np.zeros((k, L), dtype=np.uint8)
    out[:, 0] = SOF
    out[:, 1] = FIXED + 3 * nch
    c = np.asarray(counter, dtype=np.int64) & 0xFFFFFFFF
    for b in range(4):
        out[:, 2 + b] = (c >> (8 * b)) & 0xFF
    d = np.asarray(din, dtype=np.int64) & 0xFFFF
    out[:, 6] = d & 0xFF
    out[:, 7] = d >> 8
    v = np.clip(counts, -(1 << 23), (1 << 23) - 1) & 0xFFFFFF
    for b in range(3):
        out[:, 8 + b : 8 + 3 * nch : 3] = (v >> (8 * b)) & 0xFF
    out[:, L - 1] = EOF
    for r in range(k):
        crc = binascii.crc_hqx(out[r, 1 : L - 3].tobytes(), 0xFFFF)
        out[r, L - 3] = crc >> 8
        out[r, L - 2] = crc & 0xFF
    return out.tobytes()


def encode_block(block: FrameBlock) -> bytes:
    """Wire bytes of a :class:`FrameBlock` (host times are not transmitted)."""
    return encode_frames(block.counter, block.din, block.counts)


class BinaryDecoder:
    """Streaming decoder: feed it whatever the port returned, get the good frames.

    Resynchronises by scanning for SOF and checking LEN, EOF and CRC of each candidate;
    a candidate that fails is skipped one byte at a time, so a frame hidden behind
    garbage or a dropped byte is still found. The accepted frames' fields are read as
    they are found, all in one call of the compiled loop (``hal.wire.scan``). Partial
    frames wait for the next :meth:`feed`. Nothing raises on bad input: it is
    counted in :attr:`health` (``invalid_bytes``, ``crc_errors``, ``counter_gaps``,
    ``lost_frames``, ``duplicates``, ``counter_resets``, ``unconfirmed_frames``; see
    :class:`hal.health.CounterTrack`). Board restarts: :meth:`take_resets`.
    """

    def __init__(
        self, nch: int = 6, health: Health | None = None, rate_hz: float | None = DEFAULT_RATE_HZ
    ):
        self.nch = nch
        self.L = frame_length(nch)
        self.health = health if health is not None else Health()
        # rate_hz (the board's sample rate, Hz): host times then place a board restart
        self.track = CounterTrack(self.health, COUNTER_BITS, rate_hz)
        self._buf = bytearray()

    def feed(self, data: bytes, host_time: float = 0.0) -> FrameBlock:
        """Decode ``data`` received at ``host_time`` (s, CLOCK_MONOTONIC)."""
        buf = self._buf
        buf += data
        self.health.bytes += len(data)
        n, nch = len(buf), self.nch
        cap = n // self.L + 1
        raw = np.empty(cap, np.uint32)
        din = np.empty(cap, np.uint16)
        counts = np.empty((cap, nch), np.int32)
        k, used, bad, crcerr, steady = wire.scan(buf, buf, n, nch, raw, din, counts)
        del buf[:used]
        self.health.invalid_bytes += bad
        self.health.crc_errors += crcerr
        if k == 0:
            return FrameBlock.empty(0, nch)
        blk = self.track.accept(
            raw[:k].astype(np.int64), host_time, counts[:k], din[:k], steady=bool(steady)
        )
        self.health.frames += len(blk)
        return blk

    def take_resets(self):
        """Board restarts confirmed since the last call (:class:`hal.health.CounterReset`)."""
        return self.track.take_resets()

    def reset(self) -> None:
        """Forget a partial frame (after the device was reopened)."""
        self._buf.clear()

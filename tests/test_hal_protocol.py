"""Binary v1 and ASCII (v2 and v1) decoders: round trips, resync, counters, and fuzzing.

The fuzz invariant for "no corrupted frame is accepted": every frame the decoder
hands out, re-encoded, is a byte-exact substring of what went over the wire, and
when the wire carried known frames it is one of them, unaltered.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hal.frames import FrameBlock
from hal.protocol_ascii import AsciiDecoder, encode_lines, nmea_xor
from hal.protocol_binary import BinaryDecoder, crc16_ccitt, encode_frames, frame_length

FUZZ = settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def encode_lines_v1(counter, din, counts):
    return encode_lines(counter, din, counts, version=1)


CODECS = {
    "binary": (encode_frames, BinaryDecoder),
    "ascii": (encode_lines, AsciiDecoder),  # v2, CRC-16
    "ascii-v1": (encode_lines_v1, AsciiDecoder),  # XOR
}


def frames(n=50, seed=0, start=0):
    rng = np.random.default_rng(seed)
    counter = (start + np.arange(n)) % (1 << 32)
    counts = rng.integers(-(1 << 23), 1 << 23, size=(n, 6))
    din = rng.integers(0, 4, size=n)
    return counter, din, counts


def decode_all(dec, chunks, t=0.0) -> FrameBlock:
    return FrameBlock.concat([dec.feed(c, t) for c in chunks])


def as_set(blk: FrameBlock):
    return {
        (int(c) % (1 << 32), int(d), tuple(int(x) for x in row))
        for c, d, row in zip(blk.counter, blk.din, blk.counts, strict=True)
    }


def originals(counter, din, counts):
    return {
        (int(c), int(d), tuple(int(x) for x in row))
        for c, d, row in zip(counter, din, counts, strict=True)
    }


def test_crc_check_value():
    assert crc16_ccitt(b"123456789") == 0x29B1


def test_frame_is_29_bytes_and_link_budget():
    assert frame_length(6) == 29
    bits_per_s = 29 * 10 * 500  # 8N1: 10 bits a byte
    assert bits_per_s > 115200 and bits_per_s < 230400 * 0.7


@pytest.mark.parametrize("gap", [0, 3], ids=["contiguous", "garbage-between"])
def test_binary_fields_exact_at_full_scale(gap):
    """Every field read in place (a run of frames) or gathered (frames apart): the
    counts' sign at both ends of 24 bits, every din bit set beside them (a count's
    bytes are read with the byte before them, din's high byte for the first channel)."""
    edge = [-(1 << 23), -(1 << 23) + 1, -1, 0, 1, (1 << 23) - 1]
    counts = np.array([np.roll(edge, k) for k in range(6)] * 2)
    n = len(counts)
    din = np.array([0xFFFF, 0x8000, 0x00FF, 0, 0xFF00, 0x7FFF] * 2)
    counter = np.arange(n) + (1 << 32) - 5  # across the counter's wrap too
    L = frame_length(6)
    wire = encode_frames(counter, din, counts)
    if gap:
        wire = b"".join(wire[i * L : (i + 1) * L] + b"\x00\xff\x01"[:gap] for i in range(n))
    blk = BinaryDecoder().feed(wire, 1.5)
    assert blk.counts.dtype == np.int32 and blk.din.dtype == np.uint16
    np.testing.assert_array_equal(blk.counts, counts)
    np.testing.assert_array_equal(blk.din, din)
    np.testing.assert_array_equal(blk.counter - blk.counter[0], np.arange(n))
    np.testing.assert_array_equal(blk.host_time, np.full(n, 1.5))


def test_ascii_v1_checksum_is_nmea_xor():
    line = encode_lines([7], [1], [[1, -2, 3, -4, 5, -6]], version=1)
    assert line == b"$IMU,7,1,-2,3,-4,5,-6,1*%02X\r\n" % nmea_xor(b"IMU,7,1,-2,3,-4,5,-6,1")


@pytest.mark.parametrize("codec", CODECS)
def test_round_trip_in_any_chunking(codec):
    enc, Dec = CODECS[codec]
    c, d, x = frames(300)
    wire = enc(c, d, x)
    for step in (1, 7, 29, 1000, len(wire)):
        blk = decode_all(Dec(), [wire[i : i + step] for i in range(0, len(wire), step)])
        assert np.array_equal(blk.counter, c)
        assert np.array_equal(blk.counts, x) and np.array_equal(blk.din, d)
        assert blk.counts.dtype == np.int32 and blk.din.dtype == np.uint16


@pytest.mark.parametrize("codec", CODECS)
def test_counter_widened_across_the_32_bit_wrap(codec):
    enc, Dec = CODECS[codec]
    c, d, x = frames(100, start=(1 << 32) - 50)
    dec = Dec()
    blk = decode_all(dec, [enc(c, d, x)])
    assert np.array_equal(np.diff(blk.counter), np.ones(99))
    assert blk.counter[-1] == (1 << 32) + 49
    assert dec.health.counter_gaps == 0


@pytest.mark.parametrize("codec", CODECS)
def test_dropped_frames_are_counted_as_a_gap(codec):
    enc, Dec = CODECS[codec]
    c, d, x = frames(100)
    keep = np.ones(100, bool)
    keep[40:43] = False
    keep[70] = False
    dec = Dec()
    blk = decode_all(dec, [enc(c[keep], d[keep], x[keep])])
    assert len(blk) == 96
    assert dec.health.counter_gaps == 2 and dec.health.lost_frames == 4


@pytest.mark.parametrize("codec", CODECS)
def test_duplicates_dropped_and_board_reset_rebased(codec):
    enc, Dec = CODECS[codec]
    c, d, x = frames(10, start=5000)
    dec = Dec()
    dup = enc(c[:5], d[:5], x[:5]) + enc(c[4:5], d[4:5], x[4:5])
    reset = enc(np.arange(5), d[5:], x[5:])  # board restarted from 0
    blk = decode_all(dec, [dup, reset])
    assert dec.health.duplicates == 1 and dec.health.counter_resets == 1
    assert np.array_equal(blk.counter, 5000 + np.arange(10))


@pytest.mark.parametrize("codec", CODECS)
def test_garbage_between_frames_is_counted_exactly(codec):
    enc, Dec = CODECS[codec]
    c, d, x = frames(20)
    rng = np.random.default_rng(3)
    garbage = [rng.integers(0, 256, rng.integers(1, 40)).astype(np.uint8).tobytes() for _ in c]
    one = [enc(c[i : i + 1], d[i : i + 1], x[i : i + 1]) for i in range(len(c))]
    wire = b"".join(g + f for g, f in zip(garbage, one, strict=True))
    dec = Dec()
    blk = decode_all(dec, [wire[i : i + 13] for i in range(0, len(wire), 13)])
    assert np.array_equal(blk.counter, c)
    assert dec.health.invalid_bytes == sum(map(len, garbage))


@pytest.mark.parametrize("codec", CODECS)
def test_crc_failure_never_decoded(codec):
    enc, Dec = CODECS[codec]
    c, d, x = frames(5)  # the timebase starts once 3 frames agree (docs/protocol.md)
    wire = bytearray(enc(c, d, x))
    first = len(enc(c[:1], d[:1], x[:1]))
    mid = first + len(enc(c[1:2], d[1:2], x[1:2])) // 2  # inside the second frame's channels
    while codec != "binary" and not chr(wire[mid]).isdigit():
        mid += 1
    wire[mid] ^= 0x01  # a digit stays a digit: only the checksum can tell
    dec = Dec()
    blk = decode_all(dec, [bytes(wire)])
    assert list(blk.counter) == [0, 2, 3, 4]
    assert dec.health.crc_errors == 1


# ------------------------------------------------------------------ fuzzing


@pytest.mark.parametrize("codec", CODECS)
@FUZZ
@given(data=st.binary(max_size=3000), cut=st.integers(1, 64))
def test_fuzz_random_bytes(codec, data, cut):
    enc, Dec = CODECS[codec]
    dec = Dec()
    blk = decode_all(dec, [data[i : i + cut] for i in range(0, len(data), cut)])
    for c, dn, row in zip(blk.counter, blk.din, blk.counts, strict=True):
        assert enc([c], [dn], [row]) in data  # only what really was on the wire
    h = dec.health
    assert h.bytes == len(data) and h.invalid_bytes <= len(data)


@pytest.mark.parametrize("codec", CODECS)
@FUZZ
@given(
    seed=st.integers(0, 2**32 - 1),
    flips=st.lists(st.tuples(st.floats(0, 1, exclude_max=True), st.integers(0, 7)), max_size=6),
    cut=st.integers(1, 200),
)
def test_fuzz_bit_flips(codec, seed, flips, cut):
    enc, Dec = CODECS[codec]
    c, d, x = frames(40, seed=seed % 1000, start=seed)
    wire = bytearray(enc(c, d, x))
    if codec == "ascii-v1":
        flips = flips[:1]  # an 8-bit XOR only guarantees single-bit errors (docs/protocol.md)
    for pos, bit in flips:
        wire[int(pos * len(wire))] ^= 1 << bit
    dec = Dec()
    blk = decode_all(dec, [bytes(wire[i : i + cut]) for i in range(0, len(wire), cut)])
    got = as_set(blk)
    assert got <= originals(c, d, x)  # nothing altered got through
    assert len(got) >= 40 - 2 * len(flips)  # a flip costs at most its frame (+ a neighbour)


@pytest.mark.parametrize("codec", CODECS)
@FUZZ
@given(
    seed=st.integers(0, 1000),
    cuts=st.lists(st.tuples(st.floats(0, 1, exclude_max=True), st.integers(1, 40)), max_size=5),
    tail=st.integers(0, 60),
)
def test_fuzz_dropped_bytes_and_truncation(codec, seed, cuts, tail):
    enc, Dec = CODECS[codec]
    c, d, x = frames(40, seed=seed)
    wire = enc(c, d, x)
    for pos, n in cuts:
        i = int(pos * len(wire))
        wire = wire[:i] + wire[i + n :]
    wire = wire[: max(0, len(wire) - tail)]
    dec = Dec()
    blk = decode_all(dec, [wire])
    # An XOR cannot see a dropped pair of equal characters ("...3311..." -> "...11...");
    # the ASCII v1 guarantee covers one dropped byte at a time (docs/protocol.md).
    if codec != "ascii-v1" or all(n == 1 for _, n in cuts[:1]) and len(cuts) <= 1:
        assert as_set(blk) <= originals(c, d, x)
    assert np.all(np.diff(blk.counter) > 0)

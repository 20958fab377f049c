"""ASCII line protocol: the whole 24-bit range, the binary protocol's counters, and v2
(CRC-16/CCITT-FALSE in 4 hex digits) detected next to v1 in one stream."""

from __future__ import annotations

import binascii

import numpy as np
import pytest

from hal.frames import FrameBlock
from hal.protocol_ascii import AsciiDecoder, encode_lines
from hal.protocol_binary import BinaryDecoder, encode_frames

LO, HI = -(1 << 23), (1 << 23) - 1
M32 = 1 << 32


def v1(c, d, x):
    return encode_lines(c, d, x, version=1)


def v2(c, d, x):
    return encode_lines(c, d, x, version=2)


def feed_all(dec, wire, step):
    return FrameBlock.concat([dec.feed(wire[i : i + step], 0.0) for i in range(0, len(wire), step)])


def counter_health(dec):
    h = dec.health.as_dict()
    for k in ("bytes", "invalid_bytes"):
        h.pop(k)
    return h


@pytest.mark.parametrize("enc", [v1, v2])
def test_the_whole_24_bit_range_goes_through(enc):
    x = np.array([[LO, HI, 0, -1, 1, LO], [HI, LO, LO, HI, 0, 0], [0] * 6, [1] * 6])
    c, d = np.arange(4), np.array([0, 65535, 1, 2])
    dec = AsciiDecoder()
    blk = dec.feed(enc(c, d, x))
    assert np.array_equal(blk.counts, x) and np.array_equal(blk.din, d)
    assert dec.health.invalid_bytes == 0 and dec.health.lost_frames == 0


def faulty_stream(rng, seed, n=300):
    """Counters with gaps, duplicates, a restart and a wild one; counts at the extremes."""
    start = M32 - 100 if seed % 2 else int(rng.integers(0, 1 << 30))  # across the wrap
    c = (start + np.arange(n)) % M32
    c[50:] = (c[50:] + 7) % M32  # a gap
    c[90] = c[89]  # a duplicate
    c[120:] = (c[120:] + 5000) % M32  # a jump
    c[160] = (c[160] + 3_000_000_000) % M32  # a wild one
    c[200:] = np.arange(n - 200)  # a restart
    c = np.delete(c, [10, 11, 250])  # lost frames
    x = rng.integers(LO, HI + 1, (c.size, 6))
    x[::7, 0], x[::5, 3] = LO, HI
    d = rng.integers(0, 1 << 16, c.size)
    return c, d, x


@pytest.mark.parametrize("seed", range(6))
def test_ascii_counters_are_the_binary_protocols(seed):
    """docs/protocol.md promises the same: the same frames out, the same counters."""
    rng = np.random.default_rng(seed)
    c, d, x = faulty_stream(rng, seed)
    step = int(rng.integers(1, 400))
    ref = BinaryDecoder()
    want = feed_all(ref, encode_frames(c, d, x), step)
    assert len(want) > 250
    want_resets = ref.take_resets()
    assert len(want_resets) == 1 and ref.health.unconfirmed_frames == 1
    for enc in (v1, v2):
        dec = AsciiDecoder()
        got = feed_all(dec, enc(c, d, x), step)
        assert np.array_equal(got.counter, want.counter)
        assert np.array_equal(got.counts, want.counts) and np.array_equal(got.din, want.din)
        assert counter_health(dec) == counter_health(ref)
        assert dec.health.invalid_bytes == 0
        assert dec.take_resets() == want_resets


def test_a_checked_line_with_values_out_of_range_counts_all_its_bytes():
    """Every byte not in an accepted frame is invalid, as in binary: not 1 a line."""
    good = v2(np.arange(3), [0] * 3, np.zeros((3, 6), int))
    body = b"IMU2,3,8388608,0,0,0,0,0,0"  # one count past the 24-bit range
    bad = b"$" + body + b"*%04X\r\n" % binascii.crc_hqx(body, 0xFFFF)
    dec = AsciiDecoder()
    blk = dec.feed(good + bad + v2([4, 5], [0, 0], np.zeros((2, 6), int)))
    assert list(blk.counter) == [0, 1, 2, 4, 5]
    assert dec.health.invalid_bytes == len(bad) and dec.health.crc_errors == 0


@pytest.mark.parametrize("enc", [v1, v2])
def test_a_line_behind_long_garbage_and_split_across_reads_is_found(enc):
    """Binary finds a frame behind any garbage; so must ASCII (no newline in the garbage)."""
    rng = np.random.default_rng(9)
    junk = rng.integers(33, 127, 700).astype(np.uint8).tobytes().replace(b"$", b"#")
    wire = enc(np.arange(5), [1] * 5, rng.integers(LO, HI, (5, 6)))
    first = wire.index(b"\r\n") + 2
    for step in (1, 50, 4096):
        dec = AsciiDecoder()
        blk = feed_all(dec, wire[:first] + junk + wire[first:], step)
        assert list(blk.counter) == [0, 1, 2, 3, 4], step
        assert dec.health.invalid_bytes == len(junk)


def test_v2_line_format_and_crc():
    line = encode_lines([7], [1], [[1, -2, 3, -4, 5, -6]])  # v2 is the default
    body = b"IMU2,7,1,-2,3,-4,5,-6,1"
    assert line == b"$" + body + b"*%04X\r\n" % binascii.crc_hqx(body, 0xFFFF)
    assert encode_lines([7], [1], [[1, -2, 3, -4, 5, -6]], version=1) == (
        b"$IMU,7,1,-2,3,-4,5,-6,1*7D\r\n"  # the example of docs/protocol.md
    )
    with pytest.raises(ValueError, match="version"):
        encode_lines([7], [1], [[0] * 6], version=3)


def test_v1_and_v2_lines_in_one_stream_each_with_its_own_check():
    rng = np.random.default_rng(2)
    x = rng.integers(LO, HI, (40, 6))
    c, d = np.arange(40), rng.integers(0, 4, 40)
    parts = [(v1 if k % 3 else v2)(c[k : k + 1], d[k : k + 1], x[k : k + 1]) for k in range(40)]
    dec = AsciiDecoder()
    blk = feed_all(dec, b"".join(parts), 17)
    assert np.array_equal(blk.counter, c) and np.array_equal(blk.counts, x)
    # a v1 line carrying a 4-digit check, and a v2 line with 2 digits, are check failures
    line1 = parts[1][:-4] + b"%04X\r\n" % binascii.crc_hqx(parts[1][1:-5], 0xFFFF)
    line2 = parts[0][:-4] + b"\r\n"  # "*XXXX" cut to "*XX"
    dec = AsciiDecoder()
    blk = dec.feed(b"".join(parts[2:5]) + line1 + line2 + b"".join(parts[5:9]))
    assert list(blk.counter) == [2, 3, 4, 5, 6, 7, 8]
    assert dec.health.invalid_bytes == len(line1) + len(line2)
    assert dec.health.crc_errors == 2


def adjacent_swaps(line: bytes):
    body_end = line.index(b"\r")
    for i in range(1, body_end - 1):  # anything after '$', up to the check digits
        if line[i] != line[i + 1]:
            yield line[:i] + line[i + 1 : i + 2] + line[i : i + 1] + line[i + 2 :]


def test_v2_catches_every_transposed_pair_that_v1_misses():
    rng = np.random.default_rng(5)
    c = rng.integers(0, M32, 200)
    d = rng.integers(0, 1 << 16, 200)
    x = rng.integers(LO, HI, (200, 6))
    passed = {1: 0, 2: 0}
    tried = {1: 0, 2: 0}
    for version in (1, 2):
        for k in range(200):
            line = encode_lines(c[k : k + 1], d[k : k + 1], x[k : k + 1], version=version)
            for bad in adjacent_swaps(line):
                dec = AsciiDecoder()
                # the swapped line between good ones (so the track would take its counter)
                good = [
                    encode_lines([c[k] + j], [0], [[0] * 6], version=version)
                    for j in (-3, -2, -1, 1, 2, 3)
                ]
                blk = dec.feed(b"".join(good[:3]) + bad + b"".join(good[3:]))
                tried[version] += 1
                passed[version] += len(blk) - 6
    assert tried[1] > 5000 and tried[2] > 5000
    assert passed[2] == 0  # CRC-16 sees a swap of two characters: a 16-bit burst at most
    assert passed[1] > 0.1 * tried[1]  # the XOR is blind to order (docs/protocol.md)


def test_the_fake_boards_ascii_transport_sends_v2():
    from hal.fake import FakeBoard

    samples = np.zeros((50, 7))
    samples[:, 0] = np.arange(50) / 500
    samples[:, 3] = 9.8  # at rest, level
    samples[:, 4] = np.linspace(-0.1, 0.1, 50)  # a turn, rad/s
    board = FakeBoard(samples)
    wire = board.wire(0, 50, "ascii")
    assert wire.startswith(b"$IMU2,") and wire.count(b"\r\n") == 50
    blk = AsciiDecoder().feed(wire)
    assert np.array_equal(blk.counts, board.counts[:50])

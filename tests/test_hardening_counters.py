"""The sample counter's timebase under wild counters, jumps and board restarts.

A frame whose check passes but whose counter is wild (a CRC-16 collision under heavy
corruption, a weak ASCII XOR) must not move the timebase: a reset or jump is taken only
when CONFIRM_FRAMES consecutive frames agree; otherwise the odd frame is dropped and
counted in ``unconfirmed_frames``. A confirmed board restart is reported
(``take_resets``) and its downtime kept in the widened counter from host times.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hal.can_source import CanDecoder, encode_can
from hal.frames import FrameBlock
from hal.health import CONFIRM_FRAMES, CounterTrack, Health
from hal.protocol_ascii import AsciiDecoder, encode_lines
from hal.protocol_binary import BinaryDecoder, encode_frames

CODECS = {"binary": (encode_frames, BinaryDecoder), "ascii": (encode_lines, AsciiDecoder)}
M32 = 1 << 32


def stream(n, start=0, seed=0):
    rng = np.random.default_rng(seed)
    return (
        (start + np.arange(n, dtype=np.int64)) % M32,
        rng.integers(0, 4, n),
        rng.integers(-(1 << 23), 1 << 23, (n, 6)),
    )


def feed_all(dec, wire, step, t=0.0):
    return FrameBlock.concat([dec.feed(wire[i : i + step], t) for i in range(0, len(wire), step)])


def one(enc, c, d, x, i):
    return enc(c[i : i + 1], d[i : i + 1], x[i : i + 1])


@pytest.mark.parametrize("codec", CODECS)
@pytest.mark.parametrize("wild", [3_000_000_000, 1_000_000_000, 123, (1 << 31) + 5000])
@pytest.mark.parametrize("step", [1, 29, 100, 10**6])
def test_one_wild_counter_is_dropped_and_moves_nothing(codec, wild, step):
    """A frame that passes its check with a wild counter: dropped, counted, no rebase."""
    enc, Dec = CODECS[codec]
    c, d, x = stream(60, start=5000)
    bad = c.copy()
    bad[30] = wild
    dec = Dec()
    blk = feed_all(dec, enc(bad, d, x), step)
    keep = np.arange(60) != 30
    assert np.array_equal(blk.counter, c[keep])  # the timebase never moved
    assert np.array_equal(blk.counts, x[keep])
    h = dec.health
    assert h.lost_frames == 1 and h.counter_gaps == 1  # the one frame it cost
    assert h.counter_resets == 0 and h.unconfirmed_frames == 1


@pytest.mark.parametrize("codec", CODECS)
def test_a_wild_first_frame_does_not_set_the_timebase(codec):
    enc, Dec = CODECS[codec]
    c, d, x = stream(20, start=70_000)
    bad = c.copy()
    bad[0] = 4_000_000_000
    dec = Dec()
    blk = feed_all(dec, enc(bad, d, x), 29)
    assert np.array_equal(blk.counter, c[1:])
    assert dec.health.unconfirmed_frames == 1 and dec.health.lost_frames == 0


@pytest.mark.parametrize("codec", CODECS)
def test_two_disagreeing_wild_frames_in_a_row_are_both_dropped(codec):
    enc, Dec = CODECS[codec]
    c, d, x = stream(40, start=100)
    bad = c.copy()
    bad[10], bad[11] = 9_000_000, 2_000_000_000
    dec = Dec()
    blk = feed_all(dec, enc(bad, d, x), 7)
    keep = ~np.isin(np.arange(40), [10, 11])
    assert np.array_equal(blk.counter, c[keep])
    assert dec.health.unconfirmed_frames == 2 and dec.health.counter_resets == 0


@pytest.mark.parametrize("codec", CODECS)
@pytest.mark.parametrize("step", [1, 29, 10**6])
def test_a_genuine_forward_jump_is_taken_once_confirmed(codec, step):
    enc, Dec = CODECS[codec]
    c, d, x = stream(40, start=100)
    c[20:] += 1000  # the board skipped 1000 samples, then carried on
    dec = Dec()
    blk = feed_all(dec, enc(c, d, x), step)
    assert np.array_equal(blk.counter, c) and np.array_equal(blk.counts, x)
    h = dec.health
    assert h.counter_gaps == 1 and h.lost_frames == 1000 and h.unconfirmed_frames == 0
    assert all(type(v) is int for v in h.as_dict().values())  # status is JSON


def test_gaps_on_the_common_path_are_counted_as_plain_ints():
    c, d, x = stream(50)
    c = np.delete(c, [10, 20, 21])
    dec = BinaryDecoder()
    dec.feed(encode_frames(c[:5], d[:5], x[:5]))
    dec.feed(encode_frames(c[5:], d[5:47], x[5:47]))  # vectorised: gaps of 1 and 2
    h = dec.health
    assert h.counter_gaps == 2 and h.lost_frames == 3
    assert all(type(v) is int for v in h.as_dict().values())  # status is JSON


@pytest.mark.parametrize("codec", CODECS)
@pytest.mark.parametrize("step", [1, 29, 10**6])
def test_a_board_restart_is_confirmed_then_rebased_and_reported(codec, step):
    enc, Dec = CODECS[codec]
    c, d, x = stream(30, start=5000)
    c[20:] = np.arange(10)  # restarted from 0
    dec = Dec()
    blk = feed_all(dec, enc(c, d, x), step)
    # no host times (all 0.0): continues adjacent, as before
    assert np.array_equal(blk.counter, 5000 + np.arange(30))
    assert np.array_equal(blk.counts, x)
    h = dec.health
    assert h.counter_resets == 1 and h.unconfirmed_frames == 0 and h.lost_frames == 0
    resets = dec.track.take_resets()
    assert len(resets) == 1
    r = resets[0]
    assert (r.counter, r.last, r.raw, r.gap) == (5020, 5019, 0, 0)
    assert dec.track.take_resets() == []  # taken once


def test_a_restart_that_took_two_seconds_leaves_a_two_second_gap():
    """Host times known: the new run continues after the downtime, not adjacent."""
    c, d, x = stream(400, start=1_000_000)
    dec = BinaryDecoder(rate_hz=500.0)
    t0 = 100.0
    got = []
    for k in range(0, 200, 10):  # 10 frames a read, 20 ms apart
        got.append(
            dec.feed(encode_frames(c[k : k + 10], d[k : k + 10], x[k : k + 10]), t0 + (k + 9) / 500)
        )
    t1 = t0 + 199 / 500 + 2.0  # the board was down 2 s, then counts from 0 again
    for k in range(0, 200, 10):
        got.append(
            dec.feed(
                encode_frames(np.arange(k, k + 10), d[200 + k : 210 + k], x[200 + k : 210 + k]),
                t1 + (k + 9) / 500,
            )
        )
    blk = FrameBlock.concat(got)
    assert len(blk) == 400 and np.all(np.diff(blk.counter) > 0)
    jump = int(blk.counter[200] - blk.counter[199])
    assert abs(jump - 1000) <= 2  # 2 s at 500 Hz
    assert np.array_equal(np.diff(blk.counter[200:]), np.ones(199))
    h = dec.health
    assert h.counter_resets == 1 and h.reset_gap_frames == jump - 1
    assert h.counter_gaps == 0 and h.lost_frames == 0  # a restart, not a link loss
    (r,) = dec.track.take_resets()
    assert r.counter == blk.counter[200] and r.last == blk.counter[199] and r.raw == 0
    assert r.gap == jump - 1 and r.host_time == pytest.approx(t1 + 9 / 500)


def test_a_forward_jump_of_half_the_counter_range_is_a_reset():
    """A 32-bit counter cannot tell +2**31 from a step back: confirmed, it is a reset,
    and the timebase comes from host time."""
    c, d, x = stream(40, start=10)
    c[20:] = (c[20:] + (1 << 31) + 77) % M32
    dec = BinaryDecoder(rate_hz=500.0)
    a = dec.feed(encode_frames(c[:20], d[:20], x[:20]), 50.0)
    b = dec.feed(encode_frames(c[20:], d[20:], x[20:]), 50.0 + 20 / 500)
    blk = FrameBlock.concat([a, b])
    assert np.array_equal(blk.counter, 10 + np.arange(40))  # 20 samples later = adjacent
    assert dec.health.counter_resets == 1 and dec.health.lost_frames == 0


def test_duplicates_while_a_jump_is_pending_are_still_duplicates():
    c, d, x = stream(30, start=5000)
    c[15:] = np.arange(15)
    order = list(range(16)) + [15] + list(range(16, 30))  # the first new frame twice
    dec = BinaryDecoder()
    blk = dec.feed(encode_frames(c[order], d[order], x[order]))
    assert np.array_equal(blk.counter, 5000 + np.arange(30))
    assert dec.health.duplicates == 1 and dec.health.counter_resets == 1


def test_can_a_wild_counter_is_dropped_and_a_restart_confirmed():
    c = np.arange(100) % 4096
    rng = np.random.default_rng(4)
    d, x = np.zeros(100), rng.integers(-(1 << 15), 1 << 15, (100, 6)) << 8
    c_bad = c.copy()
    c_bad[40] = 3000  # both frames of a sample carry it: a consistent but wild sample
    c_bad[70:] = np.arange(30)  # a restart
    msgs = encode_can(c_bad, d, x)
    dec = CanDecoder()
    blk = FrameBlock.concat(
        [
            dec.feed([m[0] for m in msgs[i : i + 10]], [m[1] for m in msgs[i : i + 10]], i / 1e6)
            for i in range(0, len(msgs), 10)
        ]
    )
    keep = np.arange(100) != 40
    assert np.array_equal(blk.counts, x[keep])
    assert np.array_equal(blk.counter, np.arange(100)[keep])
    h = dec.health
    assert h.unconfirmed_frames == 1 and h.counter_resets == 1 and h.lost_frames == 1


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    wild=st.lists(st.integers(1, 196), max_size=8, unique=True),
    cut=st.integers(1, 300),
)
def test_fuzz_isolated_wild_counters_never_reach_the_timebase(seed, wild, cut):
    """Any isolated wild counter (at least CONFIRM_FRAMES good frames apart): the output is
    the truth without it, and exactly one frame lost for each."""
    wild = sorted(wild)
    wild = [w for k, w in enumerate(wild) if k == 0 or w - wild[k - 1] > CONFIRM_FRAMES]
    rng = np.random.default_rng(seed)
    c, d, x = stream(200, start=int(rng.integers(0, M32)), seed=seed % 97)
    bad = c.copy()
    for w in wild:
        while True:  # a counter far from the truth either way
            v = int(rng.integers(0, M32))
            if min((v - c[w]) % M32, (c[w] - v) % M32) > 300:
                break
        bad[w] = v
    dec = BinaryDecoder()
    blk = feed_all(dec, encode_frames(bad, d, x), cut)
    keep = ~np.isin(np.arange(200), wild)
    assert np.array_equal(blk.counter % M32, c[keep])
    assert np.all(np.diff(blk.counter) >= 1)
    h = dec.health
    assert h.unconfirmed_frames == len(wild) and h.lost_frames == len(wild)
    assert h.counter_resets == 0


def test_the_common_path_holds_nothing_back():
    """Every good frame of a read comes out of that read (no added latency)."""
    c, d, x = stream(100)
    dec = BinaryDecoder()
    first = dec.feed(encode_frames(c[:CONFIRM_FRAMES], d[:CONFIRM_FRAMES], x[:CONFIRM_FRAMES]))
    assert len(first) == CONFIRM_FRAMES  # the start is confirmed within its first frames
    for k in range(CONFIRM_FRAMES, 100):
        assert len(dec.feed(one(encode_frames, c, d, x, k))) == 1


def test_counter_track_alone():
    """The shared track, with raw 12-bit counters as CAN has them."""
    h = Health()
    tr = CounterTrack(h, bits=12, rate_hz=500.0)
    raw = np.arange(4000, 4000 + 300) % 4096
    cnt = np.zeros((300, 6), np.int32)
    din = np.zeros(300, np.uint16)
    blk = tr.accept(raw, 0.0, cnt, din)
    assert np.array_equal(blk.counter, 4000 + np.arange(300))
    assert tr.last == 4299 and h.frames == 0  # frames are the decoder's to count


@pytest.mark.parametrize("kind,enc", [("serial", encode_frames), ("serial-ascii", encode_lines)])
def test_a_board_restart_on_a_pty_is_reported_with_its_downtime(kind, enc):
    """A real pty, paced at 500 Hz: the board stops for 1 s and comes back counting from 0.
    The source reports the restart once, and the widened counter keeps the second."""
    import threading
    import time

    from hal.pty import PtyPair
    from hal.source import open_source

    c, d, x = stream(200, start=777_000)
    c[100:] = np.arange(100)

    def board(pty):
        t = time.monotonic()
        for k in range(0, 200, 10):
            if k == 100:
                t += 1.0  # down for a second
            t += 10 / 500
            time.sleep(max(0.0, t - time.monotonic()))
            pty.write(enc(c[k : k + 10], d[k : k + 10], x[k : k + 10]))

    with PtyPair() as pty:
        src = open_source({"kind": kind, "port": pty.path})
        try:
            th = threading.Thread(target=board, args=(pty,), daemon=True)
            th.start()
            got, deadline = [], time.monotonic() + 10
            while sum(map(len, got)) < 200 and time.monotonic() < deadline:
                got.append(src.read(1000, timeout=0.05))
            th.join(5)
            resets = src.take_resets()
        finally:
            src.close()
    blk = FrameBlock.concat(got)
    assert len(blk) == 200 and np.array_equal(blk.counts, x)
    assert np.all(np.diff(blk.counter) > 0)
    (r,) = resets
    assert r.raw == 0 and r.last == 777_099 and r.counter == blk.counter[100]
    assert abs(r.gap - 500) <= 30  # 1 s at 500 Hz, within the host's read jitter
    h = src.health()
    assert h["counter_resets"] == 1 and h["reset_gap_frames"] == r.gap
    assert h["lost_frames"] == 0 and src.take_resets() == []

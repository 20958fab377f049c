"""Recordings with damage inside: every good record is read, the bad ones are skipped,
counted and named by byte offset (a warning; an error with strict=True); a cut-off tail
is still a cut-off tail."""

from __future__ import annotations

import json
import struct
import warnings
import zlib

import numpy as np
import pytest

from daq.record.recorder import (
    FILE_MAGIC,
    HEADER,
    Recorder,
    Recording,
    RecordingError,
    RecordingWarning,
)
from tests.test_daq_ring import block


def make(path, n_blocks=5):
    rec = Recorder(path, {"survey": "s1", "rate_hz": 500.0}, {"x": 1})
    for k in range(n_blocks):
        rec.frames_block(block(10 * k, 10))
        if k == 2:
            rec.mark("stop", 0.05, "software", rec.frames)
        if k == 3:
            rec.event(kind="gap", t=0.07, detail="3 samples missing")
    rec.close(marks=1)
    return path


def spans(data: bytes):
    """(start, end, type) of every record of an undamaged stream."""
    out, i = [], len(FILE_MAGIC)
    while i < len(data):
        _, rtype, _, length, _ = HEADER.unpack_from(data, i)
        out.append((i, i + HEADER.size + length, rtype))
        i += HEADER.size + length
    return out


def summary(r: Recording):
    return [(x.type, x.data if x.frames is None else int(x.frames.counter[0])) for x in r.records]


def without(want, hit, lost):
    """The records but number ``hit``; marks and events after it ``lost`` frames earlier
    (a skipped frames record: their positions count the frames read)."""
    hit = -1 if hit is None else hit
    return [
        (t, {**v, "position": v["position"] - lost})
        if k > hit and isinstance(v, dict) and "position" in v
        else (t, v)
        for k, (t, v) in enumerate(want)
        if k != hit
    ]


def read(d, **kw):
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        r = Recording(d, **kw)
    return r, [str(x.message) for x in w if issubclass(x.category, RecordingWarning)]


@pytest.fixture(scope="module")
def original(tmp_path_factory):
    d = make(tmp_path_factory.mktemp("rec") / "s1")
    data = (d / "stream.rec").read_bytes()
    return d, data, summary(Recording(d))


@pytest.mark.parametrize("flip", ["byte", "bit"])
def test_any_one_damaged_byte_costs_exactly_its_record(original, tmp_path, flip):
    """At every position of the stream: a byte inverted (or one bit flipped)."""
    src, data, want = original
    d = tmp_path / "s1"
    d.mkdir()
    for name in ("meta.json", "config.json"):
        (d / name).write_bytes((src / name).read_bytes())
    sp = spans(data)
    last_start = sp[-1][0]
    for p in range(len(data)):
        bad = bytearray(data)
        bad[p] ^= 0xFF if flip == "byte" else 1 << (p % 8)
        (d / "stream.rec").write_bytes(bytes(bad))
        r, warned = read(d)
        hit = next((k for k, (a, b, _) in enumerate(sp) if a <= p < b), None)
        lost = 10 if hit is not None and sp[hit][2] == 1 and sp[hit][0] != last_start else 0
        assert summary(r) == without(want, hit, lost), p
        assert r.lost_frames == lost, p
        if hit is None:  # the file header: all read, and said
            assert r.skipped == [(0, 8, 0)] and warned
        elif sp[hit][0] == last_start:  # the last record: a damaged tail, as a cut-off one
            assert r.truncated and r.skipped == [] and not r.complete
        else:
            a, b, _ = sp[hit]
            assert r.skipped == [(a, b - a, 1)], p
            assert r.skipped_records == 1 and r.skipped_bytes == b - a
            assert r.truncated is None and r.complete
            assert any(f"byte {a}" in m and "skipped 1 corrupt record" in m for m in warned)


def test_a_huge_length_does_not_swallow_the_rest(original, tmp_path):
    src, data, want = original
    sp = spans(data)
    a, b, rtype = sp[1]  # a frames record in the middle
    bad = bytearray(data)
    struct.pack_into("<I", bad, a + 4, 0xFFFFFFF0)
    d = tmp_path / "s1"
    d.mkdir()
    for name in ("meta.json", "config.json"):
        (d / name).write_bytes((src / name).read_bytes())
    (d / "stream.rec").write_bytes(bytes(bad))
    r, warned = read(d)
    assert summary(r) == without(want, 1, 10) and r.complete and r.truncated is None
    assert r.skipped == [(a, b - a, 1)]
    with pytest.raises(RecordingError, match=f"byte {a}"):
        Recording(d, strict=True)


def test_garbage_between_records_is_skipped_and_counted(original, tmp_path):
    src, data, want = original
    sp = spans(data)
    rng = np.random.default_rng(1)
    junk1 = b"\xa5R" + rng.integers(0, 256, 300).astype(np.uint8).tobytes()  # a false start
    junk2 = rng.integers(0, 256, 77).astype(np.uint8).tobytes()
    cut1, cut2 = sp[2][0], sp[5][0]
    bad = data[:cut1] + junk1 + data[cut1:cut2] + junk2 + data[cut2:]
    d = tmp_path / "s1"
    d.mkdir()
    for name in ("meta.json", "config.json"):
        (d / name).write_bytes((src / name).read_bytes())
    (d / "stream.rec").write_bytes(bad)
    r, warned = read(d)
    assert summary(r) == want
    assert r.skipped_bytes == len(junk1) + len(junk2)
    assert [s[0] for s in r.skipped] == [cut1, cut2 + len(junk1)]
    assert r.n_frames == 50


def test_strict_raises_on_damage_but_not_on_a_cut_off_tail(original, tmp_path):
    src, data, want = original
    sp = spans(data)
    d = tmp_path / "s1"
    d.mkdir()
    for name in ("meta.json", "config.json"):
        (d / name).write_bytes((src / name).read_bytes())
    bad = bytearray(data)
    bad[sp[2][0] + HEADER.size + 3] ^= 0x40  # inside the mark's JSON
    (d / "stream.rec").write_bytes(bytes(bad))
    with pytest.raises(RecordingError, match=f"skipped 1 corrupt record.*byte {sp[2][0]}"):
        Recording(d, strict=True)
    (d / "stream.rec").write_bytes(data[:-5])  # power loss in the end record
    r, warned = read(d, strict=True)
    assert r.truncated and r.n_frames == 50 and r.skipped == []
    assert any("last whole record" in m for m in warned)


def test_a_type_flipped_between_mark_and_event_is_caught(original, tmp_path):
    """The CRC covers the payload only: a record must also make sense for its type."""
    src, data, want = original
    sp = spans(data)
    a, b, rtype = next(s for s in sp if s[2] == 2)  # the mark
    d = tmp_path / "s1"
    d.mkdir()
    for name in ("meta.json", "config.json"):
        (d / name).write_bytes((src / name).read_bytes())
    bad = bytearray(data)
    bad[a + 2] = 3  # MARK -> EVENT
    (d / "stream.rec").write_bytes(bytes(bad))
    r, _ = read(d)
    assert [x.type for x in r.records].count(2) == 0 and r.skipped_records == 1
    assert all(x.data.get("source") is None for x in r.records if x.type == 3)


def test_frames_record_payload_must_match_its_counts(tmp_path):
    """A frames record whose length disagrees with its n and nch is corrupt, even with
    a CRC that checks (a writer bug, or a collision): skipped, never a numpy error."""
    d = make(tmp_path / "s1")
    data = (d / "stream.rec").read_bytes()
    sp = spans(data)
    a, b, _ = sp[1]
    payload = bytearray(data[a + HEADER.size : b])
    struct.pack_into("<I", payload, 0, 11)  # n = 11 but the arrays hold 10
    rec = HEADER.pack(b"\xa5R", 1, 0, len(payload), zlib.crc32(payload)) + payload
    (d / "stream.rec").write_bytes(data[:a] + rec + data[b:])
    r, warned = read(d)
    assert r.n_frames == 40 and r.skipped_records == 1 and warned


def test_a_lost_frames_record_keeps_later_marks_at_their_frame_and_replay_runs(tmp_path):
    """Positions after the damage count the frames really read: replay hands every mark
    over where it belongs among them, instead of stopping on a mismatch."""
    from daq.config import DaemonConfig
    from daq.post.playback import replay_messages
    from daq.record.recorder import EVENT, MARK

    cfg = DaemonConfig()
    snap = {
        "daemon": cfg.model_dump(mode="json"),
        "calibration": cfg.calibration_config().model_dump(mode="json"),
    }
    d = tmp_path / "s1"
    rec = Recorder(d, {"survey": "s1", "rate_hz": 500.0}, snap)
    for k in range(6):
        rec.frames_block(block(10 * k, 10))
        if k == 3:
            rec.mark("go", 0.07, "software", rec.frames)
            rec.event(kind="relevel", t=0.079)
    rec.close()
    data = (d / "stream.rec").read_bytes()
    a, b, _ = spans(data)[1]  # frames 10..19
    bad = bytearray(data)
    bad[a + 40] ^= 0x10
    (d / "stream.rec").write_bytes(bytes(bad))
    r, warned = read(d)
    m = next(x for x in r.records if x.type == MARK)
    e = next(x for x in r.records if x.type == EVENT)
    assert m.data["position"] == 30 and e.data["position"] == 30  # 40 recorded, 10 lost
    assert r.lost_frames == 10 and any("10 frames" in w for w in warned)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RecordingWarning)
        msgs = list(replay_messages(d))  # no ReplayMismatch: the mark fits its frames
    events = [json.loads(x) for t, x in msgs if t == "event"]
    assert any(ev["kind"] == "go" for ev in events)
    assert any(ev["kind"] == "gap" and "10 samples" in ev["detail"] for ev in events)

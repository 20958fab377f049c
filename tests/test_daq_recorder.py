"""Recordings: append-only records that read back exactly; a cut-off file reads up to its
last whole record, with a warning."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from daq.record.recorder import MARK, Recorder, Recording, RecordingWarning
from tests.test_daq_ring import block


def make(tmp_path, n_blocks=5):
    rec = Recorder(tmp_path / "s1", {"survey": "s1", "rate_hz": 500.0}, {"x": 1})
    for k in range(n_blocks):
        rec.frames_block(block(10 * k, 10))
        if k == 2:
            rec.mark("stop", 0.05, "software", rec.frames)
    return rec


def test_frames_and_marks_read_back_exactly_with_their_stream_position(tmp_path):
    rec = make(tmp_path)
    rec.close(marks=1)
    r = Recording(tmp_path / "s1")
    assert r.complete and r.truncated is None
    assert [x.name for x in r.records] == ["frames"] * 3 + ["mark"] + ["frames"] * 2 + ["end"]
    allf = np.concatenate([b.counter for b in r.frames()])
    assert np.array_equal(allf, np.arange(50))
    b = list(r.frames())[1]
    ref = block(10, 10)
    assert np.array_equal(b.counts, ref.counts) and np.array_equal(b.host_time, ref.host_time)
    assert np.array_equal(b.din, ref.din)
    m = next(x for x in r.records if x.type == MARK)
    assert m.data == {"kind": "stop", "t": 0.05, "source": "software", "position": 30}
    assert r.meta["complete"] and r.meta["frames"] == 50
    assert json.loads((tmp_path / "s1" / "config.json").read_text()) == {"x": 1}


def test_it_is_on_disk_within_the_fsync_interval_without_a_close(tmp_path):
    rec = make(tmp_path)
    syncs = rec.syncs
    rec.tick(now=rec._last_sync + 1.0)  # a second later
    size = os.path.getsize(tmp_path / "s1" / "stream.rec")
    assert size == rec.bytes  # flushed at once
    import time

    t_end = time.monotonic() + 2.0
    while rec.syncs == syncs and time.monotonic() < t_end:
        time.sleep(0.01)
    assert rec.syncs == syncs + 1  # and fsynced by the helper thread
    with pytest.warns(RecordingWarning, match="no end record"):
        r = Recording(tmp_path / "s1")
    assert r.n_frames == 50


def test_a_cut_off_recording_reads_up_to_its_last_whole_record(tmp_path):
    rec = make(tmp_path)
    rec.close()
    p = tmp_path / "s1" / "stream.rec"
    data = p.read_bytes()
    end_size = 12 + len(json.dumps({"frames": 50}))
    frame_rec = 12 + 8 + 10 * (8 + 8 + 24 + 2)
    for cut, frames in [
        (1, 50),
        (end_size - 1, 50),
        (end_size, 50),
        (end_size + 1, 40),
        (end_size + frame_rec, 40),
        (end_size + frame_rec + 5, 30),
    ]:
        p.write_bytes(data[: len(data) - cut])
        with pytest.warns(RecordingWarning, match="last whole record|no end record"):
            r = Recording(tmp_path / "s1")
        assert not r.complete
        assert bool(r.truncated) == (cut not in (end_size, end_size + frame_rec))
        assert r.n_frames == frames, cut
        assert all(len(b) == 10 for b in r.frames())


def test_a_known_point_record_without_its_fields_is_a_clear_replay_error(tmp_path):
    from daq.cli import main
    from daq.config import DaemonConfig
    from daq.post.playback import ReplayMismatch, replay_messages

    cfg = DaemonConfig()
    snap = {
        "daemon": cfg.model_dump(mode="json"),
        "calibration": cfg.calibration_config().model_dump(mode="json"),
    }
    rec = Recorder(tmp_path / "s1", {"survey": "s1", "rate_hz": 500.0}, snap)
    rec.frames_block(block(0, 10))
    rec.event(kind="known-point", name="BM1", r=[1.0, 2.0, 3.0])  # no sigma
    rec.close()
    with pytest.raises(ReplayMismatch, match="known-point record at position 10"):
        list(replay_messages(tmp_path / "s1"))
    assert main(["replay", str(tmp_path / "s1")]) == 2  # `insd replay` says so and exits 2


def test_a_recording_noting_the_kernels_of_an_older_insd_replays(tmp_path):
    # insd 0.1 noted "kernels" (compiled or plain) in meta.json; the loops now give the
    # same results either way, so the note is ignored
    from daq.config import DaemonConfig
    from daq.post.playback import replay_recording

    cfg = DaemonConfig()
    snap = {
        "daemon": cfg.model_dump(mode="json"),
        "calibration": cfg.calibration_config().model_dump(mode="json"),
    }
    rec = Recorder(tmp_path / "s1", {"survey": "s1", "rate_hz": 500.0, "kernels": "plain"}, snap)
    rec.frames_block(block(0, 600))
    rec.close()
    pos = replay_recording(tmp_path / "s1")
    assert [m["counter"] for m in pos] == list(range(0, 600, 10))

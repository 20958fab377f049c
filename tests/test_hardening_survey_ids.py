"""Survey ids unique whatever the clock does; one daemon per recording directory.

Real processes: several recorders starting surveys in the same second in one root, and
a second process trying to take the recording directory's lock."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from daq.record.recorder import (
    Recorder,
    RecordingLock,
    RecordingLocked,
    create_survey_dir,
    survey_id,
)

T = 1_700_000_000.0  # a fixed clock: every survey "starts in the same second"
HERE = str(Path(__file__).resolve().parents[1])


def child(code: str, *args) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(code), *map(str, args)],
        cwd=HERE,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def test_a_restart_in_the_same_second_or_a_clock_set_back_gets_a_new_directory(tmp_path):
    sid = survey_id(now=T)
    first = Recorder(tmp_path / sid, {"survey": sid}, {})
    first.close()
    again = Recorder(tmp_path / sid, {"survey": sid}, {})  # the same second, or the clock
    again.close()  # set back to it: no FileExistsError
    assert first.dir.name == sid and again.dir.name == f"{sid}-01"
    assert json.loads((again.dir / "meta.json").read_text())["survey"] == again.survey
    assert (first.dir / "stream.rec").stat().st_size > 8  # the first one untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == [sid, f"{sid}-01"]


def test_unique_false_keeps_refusing_an_existing_directory(tmp_path):
    Recorder(tmp_path / "s", {}, {}).close()
    with pytest.raises(FileExistsError):
        Recorder(tmp_path / "s", {}, {}, unique=False)


def test_processes_starting_surveys_in_the_same_second_all_get_their_own(tmp_path):
    code = """
        import sys
        from daq.record.recorder import Recorder, survey_id
        root, n = sys.argv[1], int(sys.argv[2])
        sys.stdin.readline()  # all start together
        for _ in range(n):
            sid = survey_id(now=1_700_000_000.0, lap=None)
            rec = Recorder(root + "/" + sid, {"survey": sid}, {})
            rec.close()
            print(rec.dir.name, flush=True)
    """
    procs = [child(code, tmp_path, 6) for _ in range(4)]
    for p in procs:
        p.stdin.write("go\n")
        p.stdin.flush()
    names = []
    for p in procs:
        out, err = p.communicate(timeout=60)
        assert p.returncode == 0, err
        names += out.split()
    assert len(names) == 24 and len(set(names)) == 24
    assert sorted(names) == sorted(p.name for p in tmp_path.iterdir())
    base = survey_id(now=T)
    assert sorted(names) == [base] + [f"{base}-{k:02d}" for k in range(1, 24)]
    for name in names:  # each directory is one recorder's, whole
        assert json.loads((tmp_path / name / "meta.json").read_text())["survey"] == name


def test_create_survey_dir_is_sortable_and_human_readable(tmp_path):
    a = create_survey_dir(tmp_path, survey_id(now=T))
    b = create_survey_dir(tmp_path, survey_id(now=T))
    c = create_survey_dir(tmp_path, survey_id(now=T + 1))
    assert a.name == "20231114T221320Z" and b.name == "20231114T221320Z-01"
    assert sorted([c.name, b.name, a.name]) == [a.name, b.name, c.name]
    assert all(p.is_dir() for p in (a, b, c))


LOCKER = """
    import sys, time
    from daq.record.recorder import RecordingLock
    lock = RecordingLock(sys.argv[1])
    lock.acquire()
    print("locked", flush=True)
    sys.stdin.readline()
    lock.release()
    print("released", flush=True)
    sys.stdin.readline()
"""


def test_a_second_daemon_is_kept_off_the_recording_directory(tmp_path):
    root = tmp_path / "recordings"
    holder = child(LOCKER, root)
    try:
        assert holder.stdout.readline().strip() == "locked"
        mine = RecordingLock(root)
        with pytest.raises(RecordingLocked) as e:
            mine.acquire()
        msg = str(e.value)
        assert str(root) in msg and f"pid {holder.pid}" in msg
        assert not mine.held
        holder.stdin.write("\n")
        holder.stdin.flush()
        assert holder.stdout.readline().strip() == "released"
        with RecordingLock(root) as lock:  # free again: this one takes it
            assert lock.held
            assert (root / RecordingLock.NAME).read_text().strip() == str(os.getpid())
            other = child(
                """
                import sys
                from daq.record.recorder import RecordingLock, RecordingLocked
                try:
                    RecordingLock(sys.argv[1]).acquire()
                except RecordingLocked as e:
                    print(e)
                    sys.exit(3)
            """,
                root,
            )
            out, _ = other.communicate(timeout=30)
            assert other.returncode == 3 and f"pid {os.getpid()}" in out
        assert not lock.held
    finally:
        holder.kill()
        holder.wait()


def test_a_killed_holder_leaves_no_stale_lock(tmp_path):
    holder = child(LOCKER, tmp_path)
    assert holder.stdout.readline().strip() == "locked"
    with pytest.raises(RecordingLocked):
        RecordingLock(tmp_path).acquire()
    os.kill(holder.pid, signal.SIGKILL)
    holder.wait()
    deadline = time.monotonic() + 5
    lock = RecordingLock(tmp_path)
    while True:
        try:
            lock.acquire()
            break
        except RecordingLocked:
            assert time.monotonic() < deadline
            time.sleep(0.05)
    lock.release()


def test_the_lock_file_is_no_survey(tmp_path):
    from daq.post.playback import find_recordings

    with RecordingLock(tmp_path):
        Recorder(tmp_path / survey_id(now=T), {}, {}).close()
        assert [p.name for p in find_recordings(tmp_path)] == [survey_id(now=T)]

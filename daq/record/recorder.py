"""Recording of a survey: one directory, an append-only record stream and snapshots.

Layout of ``<root>/<survey id>/``::

    stream.rec    append-only records, in the order the navigator saw them
    config.json   the daemon config and the full calibration, as used
    meta.json     survey id, start (UTC and monotonic), rate, channels, first seq;
                  rewritten (atomically) at the end with the totals

``stream.rec`` starts with the 8 bytes ``INSDREC1``; then records, each a 12-byte
header ``<2s B B I I``: magic ``b"\\xa5R"``, type, 0, payload length, CRC-32 of the
payload; then the payload:

- ``FRAMES`` (1): ``<I I`` n, nch, then counter int64[n], host_time float64[n]
  (CLOCK_MONOTONIC, s), counts int32[n*nch], din uint16[n] (little-endian). The
  frames exactly as the navigator consumed them.
- ``MARK`` (2): JSON ``{kind, t, source, position}``: a software mark handed to the
  navigator after ``position`` frames of this survey (board-input marks are in the
  frames' ``din`` and are re-derived). Replay hands it over at the same point.
- ``EVENT`` (3): JSON incidents (gap, overflow, device state, relevel).
- ``END`` (4): JSON totals, written by a clean close.
- ``GNSS`` (5): JSON of one fix as it reached the daemon (``hal.gnss.fix.GnssFix``: its
  UTC, position, sigmas, quality, device and host arrival time; NaN as null) and its
  ``position``: handed to the pipeline after that many frames, so replay places it on
  the same sample and decides the same (``daq.daemon.gnss``). Readers before it skip
  these records as damage (with a warning) and replay the rest.

Writes are buffered, flushed at least every ``fsync_interval`` s and fsynced right
after by a helper thread (so a slow card never stalls the navigator loop). A write,
flush or fsync that fails (a full card: ENOSPC, an I/O error) stops the recording, never
the caller: :attr:`Recorder.error` says why, what was written before stays readable (a
tail cut mid-record reads as a cut-off recording), and every later call does nothing.
A recording cut off mid-record (power loss) reads up to its last whole record;
:class:`Recording` says so in ``truncated`` and warns. A damaged record in the middle
(a flipped byte, a length gone huge, garbage) costs only itself: the reader scans on to
the next record magic whose header makes sense and whose CRC checks, and reports what it
skipped (``skipped``: byte offset, bytes, records) in a :class:`RecordingWarning`, or
raises :class:`RecordingError` when asked to be ``strict``. The CRC covers the payload
only, so a record must also fit its type (a frames record its n and nch, a mark a mark's
fields) to be good.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import shutil
import struct
import threading
import time
import warnings
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hal.frames import FrameBlock

FILE_MAGIC = b"INSDREC1"
REC_MAGIC = b"\xa5R"
HEADER = struct.Struct("<2sBBII")
FRAMES, MARK, EVENT, END, GNSS = 1, 2, 3, 4, 5
TYPE_NAMES = {FRAMES: "frames", MARK: "mark", EVENT: "event", END: "end", GNSS: "gnss"}


class RecordingWarning(UserWarning):
    """A recording that ends in a partial record, or has damaged records skipped."""


class RecordingError(ValueError):
    """A recording with damaged records, read with ``strict=True``; or whose snapshot
    (``meta.json``, ``config.json``) cannot be read."""


def survey_id(now: float | None = None, lap: int | None = None) -> str:
    """``YYYYmmddTHHMMSSZ`` (UTC) plus ``-lapN`` for fake-board laps: the *base* of a
    survey id; :func:`create_survey_dir` makes it unique in its recording directory."""
    s = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime(now if now is not None else time.time()))
    return f"{s}-lap{lap}" if lap is not None else s


def create_survey_dir(root: str | Path, base: str) -> Path:
    """Create and return ``root/base``, or, when that exists (a restart within the same
    second, a second daemon, a clock set back on a board without RTC), the first free
    ``root/base-01``, ``-02``, ...: unique whatever the clock does, still sorting by
    time and then by start. Each ``mkdir`` is atomic, so two processes never share one."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    k = 0
    while True:
        d = root / (base if k == 0 else f"{base}-{k:02d}")
        try:
            d.mkdir()
            return d
        except FileExistsError:
            k += 1


class RecordingLocked(RuntimeError):
    """The recording directory is held by another process (another insd)."""


class RecordingLock:
    """Keeps a second daemon off a recording directory: an exclusive, non-blocking
    ``flock`` on ``<root>/.insd.lock``, which holds the holder's pid.

    The kernel drops the lock when its holder dies (even by SIGKILL), so it is never
    stale; the file stays (removing it would let two processes lock two files)."""

    NAME = ".insd.lock"

    def __init__(self, root: str | Path):
        self.root = Path(root)
        self.path = self.root / self.NAME
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def acquire(self) -> RecordingLock:
        """Take the lock or raise :class:`RecordingLocked` naming the directory and,
        when it wrote it, the holder's pid."""
        if self._fd is not None:
            return self
        self.root.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            try:
                holder = os.read(fd, 64).decode(errors="replace").strip()
            finally:
                os.close(fd)
            if e.errno not in (errno.EAGAIN, errno.EACCES):
                raise
            who = f"pid {holder}" if holder.isdigit() else "pid unknown"
            raise RecordingLocked(
                f"recording directory {self.root} is in use by another insd ({who}); "
                "stop that one or give this one another [recording] directory"
            ) from None
        try:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
        except OSError as e:  # a full disk: the lock holds, its holder's pid unsaid
            if e.errno not in (errno.ENOSPC, errno.EDQUOT):
                os.close(fd)
                raise
        self._fd = fd
        return self

    def release(self) -> None:
        fd, self._fd = self._fd, None
        if fd is not None:
            try:
                os.ftruncate(fd, 0)  # a pid left behind would name a process gone
            finally:
                os.close(fd)  # drops the flock

    def __enter__(self) -> RecordingLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def free_mb(path: str | Path) -> float | None:
    """Space free for this user on the filesystem of ``path`` (or of its nearest existing
    parent), MB; None when it cannot be told."""
    p = Path(path)
    while not p.exists() and p != p.parent:
        p = p.parent
    try:
        st = os.statvfs(p)
    except OSError:
        return None
    return st.f_bavail * st.f_frsize / 1e6


def _why(e: OSError) -> str:
    return os.strerror(e.errno) if e.errno else str(e)


def _atomic_json(path: Path, obj) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    with open(tmp, "w") as f:
        json.dump(obj, f, indent=2, sort_keys=True)
        f.write("\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


class Recorder:
    """Writes one survey's directory (see the module docstring).

    With ``unique`` (the default) an existing ``directory`` is never reused: the survey
    goes to the first free ``<directory>-NN`` (:func:`create_survey_dir`), ``survey`` is
    its name, and ``meta["survey"]``, if it named the directory, follows it."""

    def __init__(
        self,
        directory: str | Path,
        meta: dict,
        config: dict,
        fsync_interval: float = 1.0,
        unique: bool = True,
    ):
        asked = Path(directory)
        if unique:
            self.dir = create_survey_dir(asked.parent, asked.name)
        else:
            self.dir = asked
            self.dir.mkdir(parents=True, exist_ok=False)
        self.survey = self.dir.name
        self.meta = dict(meta)
        if self.meta.get("survey") == asked.name:
            self.meta["survey"] = self.survey
        self.error = ""  # why the recording stopped: '' while it records
        self.fsync_interval = fsync_interval
        self.frames = 0
        self.records = 0
        self.bytes = len(FILE_MAGIC)
        self.syncs = 0
        self.closed = False
        self._f = None
        try:
            _atomic_json(self.dir / "config.json", config)
            _atomic_json(self.dir / "meta.json", self.meta)
            self._f = open(self.dir / "stream.rec", "ab", buffering=1 << 16)  # noqa: SIM115
            self._f.write(FILE_MAGIC)
            self._sync()
        except OSError:  # a full card: no recording, and nothing half made left behind
            if self._f is not None:
                self._close_quietly()
            shutil.rmtree(self.dir, ignore_errors=True)
            raise
        # fsync can take tens of ms on an SD card: a helper thread does it, so the
        # navigator loop only pays for the flush (a write of about a second of frames)
        self._want_sync = threading.Event()
        self._syncer = threading.Thread(target=self._sync_loop, name="fsync", daemon=True)
        self._syncer.start()

    def _sync_loop(self) -> None:
        while True:
            self._want_sync.wait()
            self._want_sync.clear()
            if self.closed:
                return
            try:
                os.fsync(self._fd)
                self.syncs += 1
            except OSError as e:
                self.error = self.error or f"fsync: {_why(e)}"
                return

    def _fail(self, e: OSError, what: str) -> None:
        """Stop recording after a failed ``what``: the reason kept, the file let go."""
        self.error = f"{what}: {_why(e)}"
        self.closed = True
        self._want_sync.set()
        self._close_quietly()

    def _close_quietly(self) -> None:
        try:
            self._f.close()  # its flush may fail again: what reached the disk stays
        except OSError:
            pass

    def _write(self, rtype: int, payload: bytes) -> None:
        if self.closed:
            return
        try:
            self._f.write(HEADER.pack(REC_MAGIC, rtype, 0, len(payload), zlib.crc32(payload)))
            self._f.write(payload)
        except OSError as e:
            self._fail(e, "write")
            return
        self.records += 1
        self.bytes += HEADER.size + len(payload)

    def frames_block(self, blk: FrameBlock) -> None:
        n = len(blk)
        if n == 0 or self.closed:
            return
        payload = b"".join(
            (
                struct.pack("<II", n, blk.nch),
                np.ascontiguousarray(blk.counter, "<i8").tobytes(),
                np.ascontiguousarray(blk.host_time, "<f8").tobytes(),
                np.ascontiguousarray(blk.counts, "<i4").tobytes(),
                np.ascontiguousarray(blk.din, "<u2").tobytes(),
            )
        )
        self._write(FRAMES, payload)
        self.frames += n

    def mark(self, kind: str, t: float, source: str, position: int) -> None:
        self._json(MARK, {"kind": kind, "t": t, "source": source, "position": position})

    def event(self, **fields) -> None:
        self._json(EVENT, {"position": self.frames, **fields})

    def gnss(self, fix: dict) -> None:
        """A GNSS fix (``GnssFix.to_json()``) at this stream position."""
        self._json(GNSS, {**fix, "position": self.frames})

    def _json(self, rtype: int, obj: dict) -> None:
        self._write(rtype, json.dumps(obj, sort_keys=True).encode())

    def tick(self, now: float | None = None) -> None:
        """Flush, and have it fsynced, if ``fsync_interval`` has passed (call often)."""
        now = time.monotonic() if now is None else now
        if now - self._last_sync >= self.fsync_interval and not self.closed:
            try:
                self._f.flush()
            except OSError as e:
                self._fail(e, "flush")
                return
            self._last_sync = now
            self._want_sync.set()

    def _sync(self, now: float | None = None) -> None:
        self._f.flush()
        self._fd = self._f.fileno()
        os.fsync(self._fd)
        self._last_sync = time.monotonic() if now is None else now
        self.syncs += 1

    def close(self, stopped: str = "", **totals) -> None:
        """End the recording: its END record and the totals in meta.json; ``stopped``:
        why it ends before its survey does (then not ``complete``). Nothing raises: a
        close that fails leaves the records written so far (``error`` says why)."""
        if self.closed:
            return
        self._json(END, {"frames": self.frames, **totals})
        if self.closed:  # the END record did not fit
            return
        try:
            self._sync()
        except OSError as e:
            self._fail(e, "fsync")
            return
        self.closed = True
        self._want_sync.set()
        self._syncer.join(1.0)
        self._close_quietly()
        self.meta.update(
            {"ended_utc": time.time(), "frames": self.frames, "complete": not stopped, **totals}
        )
        if stopped:
            self.meta["stopped"] = stopped
        try:
            _atomic_json(self.dir / "meta.json", self.meta)
        except OSError as e:  # the first meta.json stays, without the totals
            self.error = f"meta.json: {_why(e)}"


@dataclass
class Record:
    type: int
    frames: FrameBlock | None = None
    data: dict = field(default_factory=dict)

    @property
    def name(self) -> str:
        return TYPE_NAMES.get(self.type, str(self.type))


MARK_KEYS = frozenset({"kind", "t", "source", "position"})
GNSS_KEYS = frozenset({"utc", "lat", "lon", "position"})
_FRAME_BYTES = 8 + 8 + 2  # counter, host_time, din per frame (+ 4 per channel)


def _decode(rtype: int, payload: bytes) -> Record:
    """The record of a payload whose CRC checked; ``ValueError`` if it makes no sense for
    its type (the CRC covers the payload only: a damaged header can still pass it)."""
    if rtype == FRAMES:
        if len(payload) < 8:
            raise ValueError("frames record shorter than its counts")
        n, nch = struct.unpack_from("<II", payload)
        if not 1 <= nch <= 64 or len(payload) != 8 + n * (_FRAME_BYTES + 4 * nch):
            raise ValueError(f"frames record of {len(payload)} bytes for n={n}, nch={nch}")
        o = 8
        counter = np.frombuffer(payload, "<i8", n, o).astype(np.int64)
        o += 8 * n
        host = np.frombuffer(payload, "<f8", n, o).astype(np.float64)
        o += 8 * n
        counts = np.frombuffer(payload, "<i4", n * nch, o).astype(np.int32).reshape(n, nch)
        o += 4 * n * nch
        din = np.frombuffer(payload, "<u2", n, o).astype(np.uint16)
        return Record(FRAMES, FrameBlock(counter, host, counts, din))
    if rtype not in TYPE_NAMES:
        raise ValueError(f"unknown record type {rtype}")
    data = json.loads(payload)  # JSONDecodeError / UnicodeDecodeError are ValueErrors
    if not isinstance(data, dict):
        raise ValueError("record payload is not a JSON object")
    if (rtype == MARK) != (data.keys() == MARK_KEYS):  # a type byte flipped MARK <-> EVENT
        raise ValueError("record fields do not match its type")
    if rtype in (GNSS, EVENT) and (rtype == GNSS) != (GNSS_KEYS <= data.keys()):
        raise ValueError("record fields do not match its type")
    return Record(rtype, data=data)


def _record_at(data: bytes, i: int):
    """``(record, end)`` for a whole, good record at byte ``i``; else a string: why not,
    and whether it runs past the end of the file (``"cut off ..."``)."""
    n = len(data)
    if i + HEADER.size > n:
        return f"cut off in a record header at byte {i} of {n}"
    magic, rtype, zero, length, crc = HEADER.unpack_from(data, i)
    if magic != REC_MAGIC or zero != 0 or rtype not in TYPE_NAMES:
        return f"bad record magic at byte {i}"
    j = i + HEADER.size
    if j + length > n:
        return f"cut off in a record at byte {i} ({n - j} of {length} bytes)"
    payload = data[j : j + length]
    if zlib.crc32(payload) != crc:
        return f"bad record checksum at byte {i}"
    try:
        return _decode(rtype, payload), j + length
    except ValueError as e:
        return f"bad record at byte {i} ({e})"


def _next_record(data: bytes, start: int) -> int | None:
    """Byte offset of the first good record at or after ``start`` (the resync)."""
    k = data.find(REC_MAGIC, start)
    while k >= 0:
        if isinstance(_record_at(data, k), tuple):
            return k
        k = data.find(REC_MAGIC, k + 1)
    return None


def _headers_in(data: bytes, a: int, b: int) -> int:
    """Record headers that start in ``data[a:b]`` (how many records a damage cost)."""
    count, k = 0, data.find(REC_MAGIC, a, b)
    while k >= 0:
        if k + 4 <= len(data) and data[k + 2] in TYPE_NAMES and data[k + 3] == 0:
            count += 1
        k = data.find(REC_MAGIC, k + 1, b)
    return count


@dataclass
class Scan:
    """What :func:`scan_records` found: the good ``records`` in order; ``truncated``,
    why the tail was not a whole record (power loss; None if it was); ``skipped``,
    each damaged stretch in the middle as ``(byte offset, bytes, records)``."""

    records: list[Record]
    truncated: str | None
    skipped: list[tuple[int, int, int]]
    lost_frames: int = 0  # frames in skipped records (known from a later position)

    def damage(self) -> str:
        """One line naming what was skipped, by byte offset ('' if nothing)."""
        if not self.skipped:
            return ""
        recs = sum(r for _, _, r in self.skipped)
        where = ", ".join(f"byte {o} ({b} bytes)" for o, b, _ in self.skipped[:10])
        more = f" and {len(self.skipped) - 10} more" if len(self.skipped) > 10 else ""
        head = " (the file header)" if self.skipped[0][0] == 0 else ""
        lost = f", {self.lost_frames} frames with them" if self.lost_frames else ""
        return (
            f"skipped {recs} corrupt record{'s' if recs != 1 else ''}{head}, "
            f"{sum(b for _, b, _ in self.skipped)} bytes, at {where}{more}{lost}"
        )


def _reposition(records: list[Record], damaged: set[int]) -> int:
    """Shift the stream positions of marks and events after damage onto the frames
    really read, so replay hands them over at the same frame as live; returns the
    frames the damage cost. ``damaged``: indices of the records right after a skip.

    A mark's or event's ``position`` counts the frames written before it, so at the
    first one after a skip, recorded minus read is what the skip cost; a mismatch
    without damage is left alone (replay reports it)."""
    read = shift = 0
    pending = False
    for k, r in enumerate(records):
        pending |= k in damaged
        if r.type == FRAMES:
            read += len(r.frames)
            continue
        pos = r.data.get("position") if r.type in (MARK, EVENT, GNSS) else r.data.get("frames")
        if not isinstance(pos, int) or isinstance(pos, bool):
            continue
        if pending:
            shift = max(shift, pos - read)
            pending = False
        if shift and r.type in (MARK, EVENT, GNSS):
            r.data["position"] = pos - shift
    return shift


def scan_records(path: str | Path) -> Scan:
    """Read a ``stream.rec``, skipping damaged stretches to the next good record (a
    record magic, a sane header, a CRC that checks and a payload that fits its type).
    Damage with no good record after it is a cut-off tail (``truncated``), as a power
    loss leaves. A file that is no recording at all raises ``ValueError``."""
    data = Path(path).read_bytes()
    n, m = len(data), len(FILE_MAGIC)
    skipped: list[tuple[int, int, int]] = []
    if data[:m] != FILE_MAGIC:
        if n < m and FILE_MAGIC.startswith(data):
            return Scan([], "empty recording (cut off in the file header)", [])
        near = n >= m and sum(a != b for a, b in zip(data[:m], FILE_MAGIC, strict=True)) <= 2
        if not (near and (n == m or isinstance(_record_at(data, m), tuple))):
            raise ValueError(f"{path}: not an insd recording")
        skipped.append((0, m, 0))  # a damaged file header in front of good records
    out: list[Record] = []
    damaged: set[int] = set()
    truncated = None
    i = m
    while i < n:
        got = _record_at(data, i)
        if isinstance(got, tuple):
            out.append(got[0])
            i = got[1]
            continue
        k = _next_record(data, i + 1)
        if k is None:  # nothing good behind it: the tail, cut off or damaged
            truncated = got
            break
        skipped.append((i, k - i, max(1, _headers_in(data, i, k))))
        damaged.add(len(out))
        i = k
    lost = _reposition(out, damaged) if damaged else 0
    return Scan(out, truncated, skipped, lost)


def read_records(path: str | Path, strict: bool = False) -> tuple[list[Record], str | None]:
    """All good records of a ``stream.rec`` and, if it was cut off, why. Damaged records
    in the middle are skipped with a :class:`RecordingWarning` naming their byte
    offsets, or raise :class:`RecordingError` with ``strict``."""
    scan = scan_records(path)
    if scan.skipped:
        msg = f"{path}: {scan.damage()}"
        if strict:
            raise RecordingError(msg)
        warnings.warn(msg + "; reading the rest", RecordingWarning, stacklevel=2)
    return scan.records, scan.truncated


def _json_object(path: Path) -> dict:
    """A snapshot file's JSON object; RecordingError naming the file if it is none."""
    try:
        obj = json.loads(path.read_bytes())
    except FileNotFoundError:
        raise RecordingError(f"{path}: missing") from None
    except OSError as e:
        raise RecordingError(f"{path}: {e.strerror or e}") from None
    except ValueError as e:  # not JSON, not UTF-8
        raise RecordingError(f"{path}: not JSON ({e})") from None
    if not isinstance(obj, dict):
        raise RecordingError(f"{path}: not a JSON object")
    return obj


class Recording:
    """A survey directory opened for reading: ``meta``, ``config``, ``records``.

    Damaged records are skipped (``skipped``: ``(byte offset, bytes, records)`` each;
    ``skipped_records``, ``skipped_bytes``, ``lost_frames``; later marks and events keep
    their frame: their ``position`` counts the frames read) with a warning, or raise
    :class:`RecordingError` when ``strict``. A cut-off tail (power loss) is not damage:
    ``truncated`` says why and it warns, strict or not."""

    def __init__(self, directory: str | Path, warn: bool = True, strict: bool = False):
        self.dir = Path(directory)
        if not (self.dir / "stream.rec").exists():
            raise FileNotFoundError(f"{self.dir}: no stream.rec (not a recording directory)")
        self.meta = _json_object(self.dir / "meta.json")
        self.config = _json_object(self.dir / "config.json")
        scan = scan_records(self.dir / "stream.rec")
        self.records, self.truncated, self.skipped = scan.records, scan.truncated, scan.skipped
        self.skipped_records = sum(r for _, _, r in self.skipped)
        self.skipped_bytes = sum(b for _, b, _ in self.skipped)
        self.lost_frames = scan.lost_frames  # frames in skipped records, when known
        if self.skipped and strict:
            raise RecordingError(f"{self.dir}: {scan.damage()}")
        self.complete = any(r.type == END for r in self.records)
        if warn and self.skipped:
            warnings.warn(
                f"{self.dir}: {scan.damage()}; replaying every good record",
                RecordingWarning,
                stacklevel=2,
            )
        if warn and self.truncated:
            warnings.warn(
                f"{self.dir}: {self.truncated}; replaying up to the last whole record",
                RecordingWarning,
                stacklevel=2,
            )
        elif warn and not self.complete:
            warnings.warn(
                f"{self.dir}: no end record (the daemon did not close it); "
                "replaying every whole record",
                RecordingWarning,
                stacklevel=2,
            )

    def frames(self) -> Iterator[FrameBlock]:
        for r in self.records:
            if r.type == FRAMES:
                yield r.frames

    @property
    def n_frames(self) -> int:
        return sum(len(r.frames) for r in self.records if r.type == FRAMES)
